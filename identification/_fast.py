"""Compiled fast path of :mod:`identification.regressor` (a small C kernel, built with the system C compiler).

The kernel evaluates, per sample and with a plain loop over the ``N`` samples, the same quantities as the numpy
reference in :mod:`identification.regressor` (Pinocchio's conventions; see there):

* forward pass: joint rotations ``R0_i exp([s_i] q_i)``, body velocities ``(v, w)`` [m/s, rad/s] and spatial
  accelerations ``(a, alpha)`` [m/s^2, rad/s^2] in each body frame, gravity entering as a base acceleration;
* torque rows by *projecting joint axes forward*: ``Y_ij = (X_{j<-i} S_i)^T K_j`` for ``j >= i`` (the motion
  vector of joint axis ``i`` carried into frame ``j`` and contracted with body ``j``'s 6x10 regressor), using the
  zero pattern of ``K_j`` in closed form;
* the stacked 36x60 observation matrix blocks ``X*_{i<-j} K_j`` with the composite transform ``(R, p)`` of frame
  ``j`` in frame ``i`` accumulated backward.

Nothing is approximated: the results equal Pinocchio's to rounding (~1e-15 relative). The kernel is generic (any
serial revolute chain of up to :data:`MAX_JOINTS` joints; the chain's constants are arguments), so it is compiled
once per machine: at first use the C source is written to a cache folder (``<repo>/.cache/``, or the folder in the
environment variable ``TORQUEBENCH_CACHE``) and compiled with ``$CC``, ``cc`` or ``gcc`` into a shared library named
by a hash of source, flags and compiler, then loaded through :mod:`ctypes`. Where no compiler exists, the build
fails, or ``TORQUEBENCH_NO_C=1`` is set, :func:`kernel` returns ``None`` and callers use the numpy reference.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

MAX_JOINTS = 32
CFLAGS = ("-O3", "-fPIC", "-shared", "-std=c99", "-fno-fast-math", "-ffp-contract=off")

C_SOURCE = r"""
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#define MAXJ 32

static inline void cross3(const double *a, const double *b, double *o) {
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}

/* o = R^T x (R row-major 3x3) */
static inline void rtmul(const double *R, const double *x, double *o) {
    o[0] = R[0] * x[0] + R[3] * x[1] + R[6] * x[2];
    o[1] = R[1] * x[0] + R[4] * x[1] + R[7] * x[2];
    o[2] = R[2] * x[0] + R[5] * x[1] + R[8] * x[2];
}

/* o = R x */
static inline void rmul(const double *R, const double *x, double *o) {
    o[0] = R[0] * x[0] + R[1] * x[1] + R[2] * x[2];
    o[1] = R[3] * x[0] + R[4] * x[1] + R[5] * x[2];
    o[2] = R[6] * x[0] + R[7] * x[1] + R[8] * x[2];
}

/* Copy m doubles from a cache-resident buffer to the output with non-temporal (streaming) stores where possible:
   the output is written once and not read back soon, so this avoids reading its cache lines first. */
static void put(double *dst, const double *src, long m) {
#if defined(__SSE2__)
    long i = 0;
    if (((uintptr_t)dst & 15) != 0) { dst[0] = src[0]; i = 1; }
    for (; i + 2 <= m; i += 2) _mm_stream_pd(dst + i, _mm_loadu_pd(src + i));
    for (; i < m; ++i) dst[i] = src[i];
#else
    memcpy(dst, src, sizeof(double) * m);
#endif
}

typedef struct { double R[9], w[3], v[3], al[3], ae[3]; } body_t;

/* Forward pass for one sample: per body rotation parent<-child and motion in the body frame.
   ae = a + w x v (classical linear acceleration of the frame origin, gravity included). */
static void forward(int n, const double *rot, const double *pos, const double *axis, const double *grav,
                    const double *q, const double *qd, const double *qdd, body_t *B) {
    double w[3] = {0, 0, 0}, v[3] = {0, 0, 0}, al[3] = {0, 0, 0};
    double a[3] = {-grav[0], -grav[1], -grav[2]};
    for (int k = 0; k < n; ++k) {
        const double *s = axis + 3 * k, *R0 = rot + 9 * k, *p = pos + 3 * k;
        double c = cos(q[k]), sn = sin(q[k]), oc = 1.0 - c;
        double Rq[9];
        Rq[0] = c + oc * s[0] * s[0];        Rq[1] = oc * s[0] * s[1] - sn * s[2]; Rq[2] = oc * s[0] * s[2] + sn * s[1];
        Rq[3] = oc * s[1] * s[0] + sn * s[2]; Rq[4] = c + oc * s[1] * s[1];        Rq[5] = oc * s[1] * s[2] - sn * s[0];
        Rq[6] = oc * s[2] * s[0] - sn * s[1]; Rq[7] = oc * s[2] * s[1] + sn * s[0]; Rq[8] = c + oc * s[2] * s[2];
        double *R = B[k].R;
        for (int r = 0; r < 3; ++r)
            for (int cc = 0; cc < 3; ++cc)
                R[3 * r + cc] = R0[3 * r] * Rq[cc] + R0[3 * r + 1] * Rq[3 + cc] + R0[3 * r + 2] * Rq[6 + cc];
        double t[3], u[3], sq[3] = {s[0] * qd[k], s[1] * qd[k], s[2] * qd[k]};
        double wn[3], vn[3], aln[3], an[3];
        rtmul(R, w, wn); wn[0] += sq[0]; wn[1] += sq[1]; wn[2] += sq[2];
        cross3(w, p, t); t[0] += v[0]; t[1] += v[1]; t[2] += v[2]; rtmul(R, t, vn);
        rtmul(R, al, aln); cross3(wn, sq, u);
        aln[0] += s[0] * qdd[k] + u[0]; aln[1] += s[1] * qdd[k] + u[1]; aln[2] += s[2] * qdd[k] + u[2];
        cross3(al, p, t); t[0] += a[0]; t[1] += a[1]; t[2] += a[2]; rtmul(R, t, an); cross3(vn, sq, u);
        an[0] += u[0]; an[1] += u[1]; an[2] += u[2];
        memcpy(w, wn, sizeof w); memcpy(v, vn, sizeof v); memcpy(al, aln, sizeof al); memcpy(a, an, sizeof a);
        memcpy(B[k].w, w, sizeof w); memcpy(B[k].v, v, sizeof v); memcpy(B[k].al, al, sizeof al);
        cross3(w, v, t);
        B[k].ae[0] = a[0] + t[0]; B[k].ae[1] = a[1] + t[1]; B[k].ae[2] = a[2] + t[2];
    }
}

/* y[0..9] = (l, g)^T K(body): contraction of a motion vector (linear l, angular g) with the 6x10 body regressor. */
static inline void contract(const body_t *b, const double *l, const double *g, double *y) {
    const double *w = b->w, *al = b->al, *ae = b->ae;
    double t[3], u[3], h[3];
    y[0] = l[0] * ae[0] + l[1] * ae[1] + l[2] * ae[2];
    /* l x alpha + w x (w x l) + ae x g */
    cross3(w, l, t); cross3(w, t, u);
    y[1] = l[1] * al[2] - l[2] * al[1] + u[0] + ae[1] * g[2] - ae[2] * g[1];
    y[2] = l[2] * al[0] - l[0] * al[2] + u[1] + ae[2] * g[0] - ae[0] * g[2];
    y[3] = l[0] * al[1] - l[1] * al[0] + u[2] + ae[0] * g[1] - ae[1] * g[0];
    /* g^T I alpha + h^T I w, h = g x w; I params [xx, xy, yy, xz, yz, zz] */
    cross3(g, w, h);
    y[4] = g[0] * al[0] + h[0] * w[0];
    y[5] = g[0] * al[1] + g[1] * al[0] + h[0] * w[1] + h[1] * w[0];
    y[6] = g[1] * al[1] + h[1] * w[1];
    y[7] = g[0] * al[2] + g[2] * al[0] + h[0] * w[2] + h[2] * w[0];
    y[8] = g[1] * al[2] + g[2] * al[1] + h[1] * w[2] + h[2] * w[1];
    y[9] = g[2] * al[2] + h[2] * w[2];
}

/* Joint-torque regressor: Y (N x n x ld), columns 0..10n-1 written (zeros below the block diagonal). */
int tb_torque_regressor(int n, long N, const double *rot, const double *pos, const double *axis,
                        const double *grav, const double *q, const double *qd, const double *qdd,
                        double *Y, long ld) {
    if (n < 1 || n > MAXJ) return 1;
    body_t B[MAXJ];
    for (long k = 0; k < N; ++k) {
        forward(n, rot, pos, axis, grav, q + k * n, qd + k * n, qdd + k * n, B);
        double *Yk = Y + k * n * ld;
        for (int i = 0; i < n; ++i) {
            double *row = Yk + i * ld;
            memset(row, 0, sizeof(double) * 10 * i);
            double l[3] = {0, 0, 0}, g[3] = {axis[3 * i], axis[3 * i + 1], axis[3 * i + 2]};
            contract(&B[i], l, g, row + 10 * i);
            for (int j = i + 1; j < n; ++j) {
                const double *p = pos + 3 * j;
                double t[3], ln[3], gn[3];
                cross3(g, p, t); t[0] += l[0]; t[1] += l[1]; t[2] += l[2];
                rtmul(B[j].R, t, ln); rtmul(B[j].R, g, gn);
                memcpy(l, ln, sizeof l); memcpy(g, gn, sizeof g);
                contract(&B[j], l, g, row + 10 * j);
            }
        }
    }
    return 0;
}

/* Stacked observation matrix: O (N x 6n x 10n), block (i, j) = X*_{i<-j} K_j for j >= i, zero below. */
int tb_observation_matrix(int n, long N, const double *rot, const double *pos, const double *axis,
                          const double *grav, const double *q, const double *qd, const double *qdd, double *O) {
    if (n < 1 || n > MAXJ) return 1;
    body_t B[MAXJ];
    const long ld = 10L * n, size = 6L * n * ld;
    double *Ok = (double *)calloc((size_t)size, sizeof(double)); /* one sample, cache resident */
    if (!Ok) return 2;
    for (long k = 0; k < N; ++k) {
        forward(n, rot, pos, axis, grav, q + k * n, qd + k * n, qdd + k * n, B);
        for (int j = 0; j < n; ++j) {
            const body_t *b = &B[j];
            const double *w = b->w, *al = b->al, *ae = b->ae;
            /* K_j: force rows F (3x4 non-zero: cols 0..3), moment rows M (3x9 non-zero: cols 1..9) */
            double F[3][4], M[3][9];
            double ww = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
            for (int r = 0; r < 3; ++r) {
                F[r][0] = ae[r];
                for (int c = 0; c < 3; ++c) F[r][1 + c] = w[r] * w[c] - (r == c ? ww : 0.0);
            }
            F[0][2] -= al[2]; F[0][3] += al[1]; F[1][1] += al[2]; F[1][3] -= al[0]; F[2][1] -= al[1]; F[2][2] += al[0];
            M[0][0] = 0; M[0][1] = ae[2]; M[0][2] = -ae[1];
            M[1][0] = -ae[2]; M[1][1] = 0; M[1][2] = ae[0];
            M[2][0] = ae[1]; M[2][1] = -ae[0]; M[2][2] = 0;
            /* L(alpha) + [w] L(w); L(x) rows: [x0 x1 0 x2 0 0], [0 x0 x1 0 x2 0], [0 0 0 x0 x1 x2] */
            double La[3][6] = {{al[0], al[1], 0, al[2], 0, 0}, {0, al[0], al[1], 0, al[2], 0}, {0, 0, 0, al[0], al[1], al[2]}};
            double Lw[3][6] = {{w[0], w[1], 0, w[2], 0, 0}, {0, w[0], w[1], 0, w[2], 0}, {0, 0, 0, w[0], w[1], w[2]}};
            for (int c = 0; c < 6; ++c) {
                M[0][3 + c] = La[0][c] + (w[1] * Lw[2][c] - w[2] * Lw[1][c]);
                M[1][3 + c] = La[1][c] + (w[2] * Lw[0][c] - w[0] * Lw[2][c]);
                M[2][3 + c] = La[2][c] + (w[0] * Lw[1][c] - w[1] * Lw[0][c]);
            }
            /* diagonal block */
            double *D = Ok + 6 * j * ld + 10 * j;
            for (int r = 0; r < 3; ++r) {
                double *fr = D + r * ld, *mr = D + (3 + r) * ld;
                fr[0] = F[r][0]; fr[1] = F[r][1]; fr[2] = F[r][2]; fr[3] = F[r][3];
                for (int c = 4; c < 10; ++c) fr[c] = 0.0;
                mr[0] = 0.0;
                for (int c = 0; c < 9; ++c) mr[1 + c] = M[r][c];
            }
            /* off-diagonal blocks i < j: composite (R, p) of frame j in frame i */
            double R[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, p[3] = {0, 0, 0};
            for (int i = j - 1; i >= 0; --i) {
                const double *Ri = B[i + 1].R, *pi = pos + 3 * (i + 1);
                double Rn[9], pn[3];
                for (int r = 0; r < 3; ++r)
                    for (int c = 0; c < 3; ++c)
                        Rn[3 * r + c] = Ri[3 * r] * R[c] + Ri[3 * r + 1] * R[3 + c] + Ri[3 * r + 2] * R[6 + c];
                rmul(Ri, p, pn); pn[0] += pi[0]; pn[1] += pi[1]; pn[2] += pi[2];
                memcpy(R, Rn, sizeof R); memcpy(p, pn, sizeof p);
                double RF[3][4], RM[3][9];
                for (int r = 0; r < 3; ++r) {
                    for (int c = 0; c < 4; ++c) RF[r][c] = R[3 * r] * F[0][c] + R[3 * r + 1] * F[1][c] + R[3 * r + 2] * F[2][c];
                    for (int c = 0; c < 9; ++c) RM[r][c] = R[3 * r] * M[0][c] + R[3 * r + 1] * M[1][c] + R[3 * r + 2] * M[2][c];
                }
                double *X = Ok + 6 * i * ld + 10 * j;
                for (int r = 0; r < 3; ++r) {
                    double *fr = X + r * ld;
                    fr[0] = RF[r][0]; fr[1] = RF[r][1]; fr[2] = RF[r][2]; fr[3] = RF[r][3];
                    for (int c = 4; c < 10; ++c) fr[c] = 0.0;
                }
                /* moment = R M + p x (R F) */
                for (int c = 0; c < 10; ++c) {
                    double f0 = c < 4 ? RF[0][c] : 0.0, f1 = c < 4 ? RF[1][c] : 0.0, f2 = c < 4 ? RF[2][c] : 0.0;
                    double m0 = c > 0 ? RM[0][c - 1] : 0.0, m1 = c > 0 ? RM[1][c - 1] : 0.0, m2 = c > 0 ? RM[2][c - 1] : 0.0;
                    X[3 * ld + c] = m0 + (p[1] * f2 - p[2] * f1);
                    X[4 * ld + c] = m1 + (p[2] * f0 - p[0] * f2);
                    X[5 * ld + c] = m2 + (p[0] * f1 - p[1] * f0);
                }
            }
        }
        put(O + k * size, Ok, size); /* the lower blocks of Ok stay zero from calloc */
    }
#if defined(__SSE2__)
    _mm_sfence();
#endif
    free(Ok);
    return 0;
}
"""

_DP = ctypes.POINTER(ctypes.c_double)
_lib: ctypes.CDLL | None = None
_tried = False
_error: str | None = None


def cache_dir() -> Path:
    """Folder of compiled artefacts: ``$TORQUEBENCH_CACHE`` or ``<repo>/.cache``."""
    env = os.environ.get("TORQUEBENCH_CACHE")
    return Path(env) if env else Path(__file__).resolve().parents[1] / ".cache"


def _compiler() -> str | None:
    cc = os.environ.get("CC")
    if cc and shutil.which(cc):
        return shutil.which(cc)
    return shutil.which("cc") or shutil.which("gcc")


def _compiler_id(cc: str) -> str:
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        out = ""
    return out.splitlines()[0] if out else cc


def _build() -> ctypes.CDLL:
    cc = _compiler()
    if cc is None:
        raise RuntimeError("no C compiler found ($CC, cc, gcc)")
    key = hashlib.sha256(
        "\0".join([C_SOURCE, *CFLAGS, _compiler_id(cc), platform.machine(), sys.platform]).encode()
    ).hexdigest()[:16]
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    suffix = ".dll" if sys.platform == "win32" else ".so"
    lib_path = folder / f"tb_regressor_{key}{suffix}"
    if not lib_path.exists():
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            src = Path(tmp) / "tb_regressor.c"
            src.write_text(C_SOURCE)
            out = Path(tmp) / f"tb_regressor{suffix}"
            proc = subprocess.run([cc, *CFLAGS, str(src), "-o", str(out), "-lm"], capture_output=True, text=True,
                                  timeout=300)
            if proc.returncode != 0:
                raise RuntimeError(f"C compiler failed ({cc}): {proc.stderr.strip()[:2000]}")
            os.replace(out, lib_path)  # atomic: concurrent builders never see a half-written library
    lib = ctypes.CDLL(str(lib_path))
    common = [ctypes.c_int, ctypes.c_long, _DP, _DP, _DP, _DP, _DP, _DP, _DP]
    lib.tb_torque_regressor.argtypes = [*common, _DP, ctypes.c_long]
    lib.tb_torque_regressor.restype = ctypes.c_int
    lib.tb_observation_matrix.argtypes = [*common, _DP]
    lib.tb_observation_matrix.restype = ctypes.c_int
    return lib


def kernel() -> ctypes.CDLL | None:
    """The loaded C kernel, building it at first call; ``None`` when disabled or unavailable (a warning says why)."""
    global _lib, _tried, _error
    if os.environ.get("TORQUEBENCH_NO_C", "") not in ("", "0"):
        return None
    if not _tried:
        _tried = True
        try:
            _lib = _build()
        except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
            _error = str(exc)
            warnings.warn(f"identification: compiled regressor unavailable, using numpy ({exc})", RuntimeWarning,
                          stacklevel=3)
    return _lib


def unavailable_reason() -> str | None:
    """Why :func:`kernel` returned ``None`` (``None`` if it did not, or was not called yet)."""
    if os.environ.get("TORQUEBENCH_NO_C", "") not in ("", "0"):
        return "disabled by TORQUEBENCH_NO_C"
    return _error


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(_DP)


def _chain_arrays(chain) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    arrs = tuple(np.ascontiguousarray(x, dtype=np.float64) for x in (chain.rot, chain.pos, chain.axis, chain.gravity))
    return arrs  # type: ignore[return-value]


def torque_regressor(lib: ctypes.CDLL, chain, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                     extra_cols: int = 0) -> np.ndarray:
    """Torque regressor (N, n, 10n + extra_cols) [columns in the units of the parameters]; extra columns uninitialised.

    ``q`` [rad], ``qd`` [rad/s], ``qdd`` [rad/s^2]: C-contiguous float64 (N, n).
    """
    n = chain.n
    if n > MAX_JOINTS:
        raise ValueError(f"compiled regressor supports up to {MAX_JOINTS} joints, got {n}")
    rot, pos, axis, grav = _chain_arrays(chain)
    q, qd, qdd = (np.ascontiguousarray(x, dtype=np.float64) for x in (q, qd, qdd))
    n_s = q.shape[0]
    ld = 10 * n + extra_cols
    y = np.empty((n_s, n, ld))
    rc = lib.tb_torque_regressor(n, n_s, _ptr(rot), _ptr(pos), _ptr(axis), _ptr(grav), _ptr(q), _ptr(qd),
                                 _ptr(qdd), _ptr(y), ld)
    if rc != 0:
        raise RuntimeError(f"tb_torque_regressor failed with code {rc}")
    return y


def observation_matrix(lib: ctypes.CDLL, chain, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Stacked observation matrix (N, 6n, 10n): wrench rows ``[f; n]`` [N, Nm] per unit parameter."""
    n = chain.n
    if n > MAX_JOINTS:
        raise ValueError(f"compiled regressor supports up to {MAX_JOINTS} joints, got {n}")
    rot, pos, axis, grav = _chain_arrays(chain)
    q, qd, qdd = (np.ascontiguousarray(x, dtype=np.float64) for x in (q, qd, qdd))
    n_s = q.shape[0]
    out = np.empty((n_s, 6 * n, 10 * n))
    rc = lib.tb_observation_matrix(n, n_s, _ptr(rot), _ptr(pos), _ptr(axis), _ptr(grav), _ptr(q), _ptr(qd),
                                   _ptr(qdd), _ptr(out))
    if rc != 0:
        raise RuntimeError(f"tb_observation_matrix failed with code {rc}")
    return out
