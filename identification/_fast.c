
/* torquebench regressor kernel. Samples are processed TB_W at a time in SIMD lanes (GCC/Clang vector extensions). */
#include <string.h>

#define MAXJ 32
#ifndef TB_W
#if defined(__AVX__)
#define TB_W 4
#else
#define TB_W 2
#endif
#endif
typedef double vd __attribute__((vector_size(8 * TB_W)));

typedef struct { double A[9], B[9], C[9]; } joint_t; /* R(q) = A + cos(q) B + sin(q) C */

typedef struct {
    vd R[9];          /* parent <- child rotation, row-major */
    vd w[3], al[3];   /* angular velocity [rad/s], spatial angular acceleration [rad/s^2] */
    vd ae[3];         /* classical linear acceleration of the origin incl. gravity [m/s^2] */
    vd F[9];          /* force rows of K, columns mc: [al]x + [w]x^2 (row-major 3x3) */
    vd Mi[18];        /* moment rows of K, inertia columns: L(al) + [w]x L(w) (row-major 3x6) */
} body_t;

static inline void cross3(const vd *a, const vd *b, vd *o) {
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}

static inline void rtmul(const vd *R, const vd *x, vd *o) { /* o = R^T x */
    o[0] = R[0] * x[0] + R[3] * x[1] + R[6] * x[2];
    o[1] = R[1] * x[0] + R[4] * x[1] + R[7] * x[2];
    o[2] = R[2] * x[0] + R[5] * x[1] + R[8] * x[2];
}

static void prepare(int n, const double *rot, const double *axis, joint_t *J) {
    for (int k = 0; k < n; ++k) {
        const double *R0 = rot + 9 * k, *s = axis + 3 * k;
        double S[9] = {0, -s[2], s[1], s[2], 0, -s[0], -s[1], s[0], 0};
        for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c) {
                double a = 0, x = 0;
                for (int m = 0; m < 3; ++m) {
                    a += R0[3 * r + m] * s[m] * s[c];
                    x += R0[3 * r + m] * S[3 * m + c];
                }
                J[k].A[3 * r + c] = a;
                J[k].B[3 * r + c] = R0[3 * r + c] - a;
                J[k].C[3 * r + c] = x;
            }
    }
}

/* Forward pass for TB_W samples: rotations, motion and the non-trivial entries of each body regressor K. */
static void forward(int n, const joint_t *J, const double *pos, const double *axis, const double *grav,
                    const vd *cq, const vd *sq, const vd *qd, const vd *qdd, body_t *B) {
    vd z = {0};
    vd w[3] = {z, z, z}, v[3] = {z, z, z}, al[3] = {z, z, z};
    vd a[3] = {z - grav[0], z - grav[1], z - grav[2]};
    for (int k = 0; k < n; ++k) {
        const double *s = axis + 3 * k, *p = pos + 3 * k;
        body_t *b = &B[k];
        vd *R = b->R;
        for (int m = 0; m < 9; ++m) R[m] = J[k].A[m] + cq[k] * J[k].B[m] + sq[k] * J[k].C[m];
        vd t[3], u[3], sqd[3] = {qd[k] * s[0], qd[k] * s[1], qd[k] * s[2]};
        vd wn[3], vn[3], aln[3], an[3];
        rtmul(R, w, wn);
        wn[0] += sqd[0]; wn[1] += sqd[1]; wn[2] += sqd[2];
        cross3(w, (const vd[3]){z + p[0], z + p[1], z + p[2]}, t);
        t[0] += v[0]; t[1] += v[1]; t[2] += v[2];
        rtmul(R, t, vn);
        rtmul(R, al, aln);
        cross3(wn, sqd, u);
        aln[0] += qdd[k] * s[0] + u[0]; aln[1] += qdd[k] * s[1] + u[1]; aln[2] += qdd[k] * s[2] + u[2];
        cross3(al, (const vd[3]){z + p[0], z + p[1], z + p[2]}, t);
        t[0] += a[0]; t[1] += a[1]; t[2] += a[2];
        rtmul(R, t, an);
        cross3(vn, sqd, u);
        an[0] += u[0]; an[1] += u[1]; an[2] += u[2];
        for (int m = 0; m < 3; ++m) { w[m] = wn[m]; v[m] = vn[m]; al[m] = aln[m]; a[m] = an[m]; }
        cross3(w, v, t);
        for (int m = 0; m < 3; ++m) { b->w[m] = w[m]; b->al[m] = al[m]; b->ae[m] = a[m] + t[m]; }
        vd xx = w[0] * w[0], yy = w[1] * w[1], zz = w[2] * w[2];
        vd xy = w[0] * w[1], xz = w[0] * w[2], yz = w[1] * w[2];
        vd *F = b->F, *M = b->Mi;
        F[0] = -(yy + zz);   F[1] = xy - al[2];    F[2] = xz + al[1];
        F[3] = xy + al[2];   F[4] = -(xx + zz);    F[5] = yz - al[0];
        F[6] = xz - al[1];   F[7] = yz + al[0];    F[8] = -(xx + yy);
        M[0] = al[0];        M[1] = al[1] - xz;    M[2] = -yz;         M[3] = al[2] + xy;  M[4] = yy - zz; M[5] = yz;
        M[6] = xz;           M[7] = al[0] + yz;    M[8] = al[1];       M[9] = zz - xx;     M[10] = al[2] - xy;
        M[11] = -xz;
        M[12] = -xy;         M[13] = xx - yy;      M[14] = xy;         M[15] = al[0] - yz; M[16] = al[1] + xz;
        M[17] = al[2];
    }
}

/* y[0..9] = (l, g)^T K: a motion vector (linear l, angular g) contracted with the 6x10 body regressor. */
static inline void contract(const body_t *b, const vd *l, const vd *g, vd *y) {
    const vd *ae = b->ae, *F = b->F, *M = b->Mi;
    y[0] = l[0] * ae[0] + l[1] * ae[1] + l[2] * ae[2];
    y[1] = l[0] * F[0] + l[1] * F[3] + l[2] * F[6] + (ae[1] * g[2] - ae[2] * g[1]);
    y[2] = l[0] * F[1] + l[1] * F[4] + l[2] * F[7] + (ae[2] * g[0] - ae[0] * g[2]);
    y[3] = l[0] * F[2] + l[1] * F[5] + l[2] * F[8] + (ae[0] * g[1] - ae[1] * g[0]);
    for (int c = 0; c < 6; ++c) y[4 + c] = g[0] * M[c] + g[1] * M[6 + c] + g[2] * M[12 + c];
}

/* Gather TB_W samples starting at k (the last one repeated past N); returns how many are real. */
static int gather(int n, long N, long k, const double *cq, const double *sq, const double *qd, const double *qdd,
                  vd *vc, vd *vs, vd *vqd, vd *vqdd, long *idx) {
    int m = (N - k) < TB_W ? (int)(N - k) : TB_W;
    for (int l = 0; l < TB_W; ++l) idx[l] = k + (l < m ? l : m - 1);
    for (int j = 0; j < n; ++j)
        for (int l = 0; l < TB_W; ++l) {
            long o = idx[l] * n + j;
            vc[j][l] = cq[o]; vs[j][l] = sq[o]; vqd[j][l] = qd[o]; vqdd[j][l] = qdd[o];
        }
    return m;
}

/* Joint-torque regressor Y (N x n x ld); columns 0..10n-1 written, zeros below the block diagonal.
   cq, sq: cos and sin of q (N x n); qd [rad/s], qdd [rad/s^2] (N x n). */
int tb_torque_regressor(int n, long N, const double *rot, const double *pos, const double *axis,
                        const double *grav, const double *cq, const double *sq, const double *qd,
                        const double *qdd, double *Y, long ld) {
    if (n < 1 || n > MAXJ) return 1;
    joint_t J[MAXJ];
    body_t B[MAXJ];
    vd vc[MAXJ], vs[MAXJ], vqd[MAXJ], vqdd[MAXJ], y[10];
    long idx[TB_W];
    prepare(n, rot, axis, J);
    for (long k = 0; k < N; k += TB_W) {
        int m = gather(n, N, k, cq, sq, qd, qdd, vc, vs, vqd, vqdd, idx);
        forward(n, J, pos, axis, grav, vc, vs, vqd, vqdd, B);
        for (int i = 0; i < n; ++i) {
            vd z = {0};
            vd l[3] = {z, z, z}, g[3] = {z + axis[3 * i], z + axis[3 * i + 1], z + axis[3 * i + 2]};
            for (int lane = 0; lane < m; ++lane) memset(Y + (idx[lane] * n + i) * ld, 0, sizeof(double) * 10 * i);
            for (int j = i; j < n; ++j) {
                if (j > i) { /* carry the axis of joint i into frame j */
                    const double *p = pos + 3 * j;
                    vd t[3] = {l[0] + (g[1] * p[2] - g[2] * p[1]), l[1] + (g[2] * p[0] - g[0] * p[2]),
                               l[2] + (g[0] * p[1] - g[1] * p[0])};
                    vd gn[3];
                    rtmul(B[j].R, t, l);
                    rtmul(B[j].R, g, gn);
                    g[0] = gn[0]; g[1] = gn[1]; g[2] = gn[2];
                }
                contract(&B[j], l, g, y);
                for (int lane = 0; lane < m; ++lane) {
                    double *row = Y + (idx[lane] * n + i) * ld + 10 * j;
                    for (int c = 0; c < 10; ++c) row[c] = y[c][lane];
                }
            }
        }
    }
    return 0;
}

/* Stacked observation matrix O (N x 6n x 10n): block (i, j) = X*_{i<-j} K_j for j >= i, zero below. */
int tb_observation_matrix(int n, long N, const double *rot, const double *pos, const double *axis,
                          const double *grav, const double *cq, const double *sq, const double *qd,
                          const double *qdd, double *O) {
    if (n < 1 || n > MAXJ) return 1;
    joint_t J[MAXJ];
    body_t B[MAXJ];
    vd vc[MAXJ], vs[MAXJ], vqd[MAXJ], vqdd[MAXJ];
    long idx[TB_W];
    const long ld = 10L * n, size = 6L * n * ld;
    prepare(n, rot, axis, J);
    for (long k = 0; k < N; k += TB_W) {
        int m = gather(n, N, k, cq, sq, qd, qdd, vc, vs, vqd, vqdd, idx);
        forward(n, J, pos, axis, grav, vc, vs, vqd, vqdd, B);
        for (int lane = 0; lane < m; ++lane)
            for (int i = 1; i < n; ++i)
                for (int r = 0; r < 6; ++r) memset(O + idx[lane] * size + (6 * i + r) * ld, 0, sizeof(double) * 10 * i);
        for (int j = 0; j < n; ++j) {
            const body_t *b = &B[j];
            vd z = {0};
            /* K_j = [[ae, F, 0], [0, -[ae]x, Mi]]: force part columns 0..3 (KF), moment part columns 1..9 (KM) */
            vd KF[3][4], KM[3][9];
            for (int r = 0; r < 3; ++r) {
                KF[r][0] = b->ae[r];
                for (int c = 0; c < 3; ++c) KF[r][1 + c] = b->F[3 * r + c];
                for (int c = 0; c < 6; ++c) KM[r][3 + c] = b->Mi[6 * r + c];
            }
            const vd *e = b->ae;
            KM[0][0] = z;     KM[0][1] = e[2];  KM[0][2] = -e[1];
            KM[1][0] = -e[2]; KM[1][1] = z;     KM[1][2] = e[0];
            KM[2][0] = e[1];  KM[2][1] = -e[0]; KM[2][2] = z;
            vd X[6][10];
            for (int r = 0; r < 3; ++r) {
                for (int c = 0; c < 4; ++c) X[r][c] = KF[r][c];
                for (int c = 4; c < 10; ++c) X[r][c] = z;
                X[3 + r][0] = z;
                for (int c = 0; c < 9; ++c) X[3 + r][1 + c] = KM[r][c];
            }
            vd R[9] = {z + 1, z, z, z, z + 1, z, z, z, z + 1}, p[3] = {z, z, z};
            for (int i = j; i >= 0; --i) {
                if (i < j) { /* composite transform (R, p) of frame j in frame i, then X*_{i<-j} K_j */
                    const vd *Ri = B[i + 1].R;
                    const double *pi = pos + 3 * (i + 1);
                    vd Rn[9], pn[3];
                    for (int r = 0; r < 3; ++r) {
                        for (int c = 0; c < 3; ++c)
                            Rn[3 * r + c] = Ri[3 * r] * R[c] + Ri[3 * r + 1] * R[3 + c] + Ri[3 * r + 2] * R[6 + c];
                        pn[r] = Ri[3 * r] * p[0] + Ri[3 * r + 1] * p[1] + Ri[3 * r + 2] * p[2] + pi[r];
                    }
                    memcpy(R, Rn, sizeof R);
                    memcpy(p, pn, sizeof p);
                    for (int r = 0; r < 3; ++r) {
                        for (int c = 0; c < 4; ++c)
                            X[r][c] = R[3 * r] * KF[0][c] + R[3 * r + 1] * KF[1][c] + R[3 * r + 2] * KF[2][c];
                        for (int c = 0; c < 9; ++c)
                            X[3 + r][1 + c] = R[3 * r] * KM[0][c] + R[3 * r + 1] * KM[1][c] + R[3 * r + 2] * KM[2][c];
                        X[3 + r][0] = z;
                    }
                    for (int c = 0; c < 4; ++c) { /* moment += p x force */
                        X[3][c] += p[1] * X[2][c] - p[2] * X[1][c];
                        X[4][c] += p[2] * X[0][c] - p[0] * X[2][c];
                        X[5][c] += p[0] * X[1][c] - p[1] * X[0][c];
                    }
                }
                for (int lane = 0; lane < m; ++lane) {
                    double *dst = O + idx[lane] * size + 6 * i * ld + 10 * j;
                    for (int r = 0; r < 6; ++r)
                        for (int c = 0; c < 10; ++c) dst[r * ld + c] = X[r][c][lane];
                }
            }
        }
    }
    return 0;
}
