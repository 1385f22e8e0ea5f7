"""Compiled fast path of :mod:`identification.regressor` (a small C kernel, built with the system C compiler).

The kernel evaluates the same quantities as the numpy reference in :mod:`identification.regressor` (Pinocchio's
conventions; see there), looping over the ``N`` samples ``TB_W`` at a time in SIMD lanes (GCC/Clang vector
extensions; 4 lanes with AVX, else 2):

* forward pass: joint rotations ``R0_i exp([s_i] q_i) = A_i + cos(q_i) B_i + sin(q_i) C_i`` (cos and sin come from
  numpy's vectorised ufuncs), body velocities ``(v, w)`` [m/s, rad/s] and spatial accelerations ``(a, alpha)``
  [m/s^2, rad/s^2] in each body frame, gravity entering as a base acceleration;
* torque rows by *projecting joint axes forward*: ``Y_ij = (X_{j<-i} S_i)^T K_j`` for ``j >= i`` (the motion
  vector of joint axis ``i`` carried into frame ``j`` and contracted with body ``j``'s 6x10 regressor), using the
  zero pattern of ``K_j`` in closed form;
* the stacked 36x60 observation matrix blocks ``X*_{i<-j} K_j`` with the composite transform ``(R, p)`` of frame
  ``j`` in frame ``i`` accumulated backward.

Nothing is approximated: the results equal Pinocchio's to rounding (~1e-15 relative). The kernel is generic (any
serial revolute chain of up to :data:`MAX_JOINTS` joints; the chain's constants are arguments), so it is compiled
once per machine: at first use the C source is written to a cache folder (``<repo>/.cache/``, or the folder in the
environment variable ``TORQUEBENCH_CACHE``) and compiled with ``$CC``, ``cc`` or ``gcc`` (``-O3 -march=native``,
retried without ``-march=native``) into a shared library, then loaded through :mod:`ctypes`. Where no compiler
exists, the build fails, or ``TORQUEBENCH_NO_C=1`` is set, :func:`kernel` returns ``None`` (with a
``RuntimeWarning`` saying why) and callers use numpy.

Cache record. A cached library is named ``tb_regressor_<build>_<content><suffix>``, which records two SHA-256
hashes: ``<build>`` (32 hex digits) of everything that determines the build -- the kernel source, the compiler's
resolved path and its full ``--version`` output, the flags, the machine, platform and CPU fingerprint -- and
``<content>`` (64 hex digits) of the library file's bytes. A cached file is loaded only when its build hash equals
the one recomputed now *and* its bytes hash to its content hash; any other file of this build (stale, truncated,
edited, renamed) is deleted and the kernel rebuilt. The record is part of the name, so the library and its record
are replaced together by one atomic rename. This guards against stale, corrupted or swapped cache files; it does
not protect against someone who may write the cache folder and recompute the hashes (keep the folder private).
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
CFLAGS = ("-O3", "-fPIC", "-shared", "-std=c99", "-fno-fast-math", "-ffp-contract=fast")
#: tried first: this CPU's vector units (the cache key holds a CPU fingerprint, so a moved cache is never reused
#: on another CPU); without them where the compiler rejects it
NATIVE_FLAGS = ("-march=native",)

C_SOURCE = r"""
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
    """The compiler's resolved path and its full ``--version`` output (part of the build hash)."""
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        out = ""
    return f"{os.path.realpath(cc)}\n{out.strip()}"


def _cpu_fingerprint() -> str:
    """Model name and feature flags of this CPU (Linux), else what :mod:`platform` knows."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor()
    keep = [ln for ln in text.splitlines() if ln.split(":")[0].strip() in ("model name", "flags", "Features")]
    return "\n".join(sorted(set(keep)))


def _build_hash(ident: list[str], flags: tuple[str, ...]) -> str:
    """Build hash (32 hex digits) of the kernel source, compiler identity, platform, CPU and ``flags``."""
    return hashlib.sha256("\0".join([*ident, *flags]).encode()).hexdigest()[:32]


def _file_sha256(path: Path) -> str:
    """SHA-256 (64 hex digits) of the bytes of ``path``."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _library_path(folder: Path, build: str, content: str, suffix: str) -> Path:
    """Cache file of a library: its name records the build hash and the content hash (module docstring)."""
    return folder / f"tb_regressor_{build}_{content}{suffix}"


def _cached_library(folder: Path, build: str, suffix: str) -> Path | None:
    """A cached library of build ``build`` whose bytes match its recorded content hash, else ``None``.

    Files of this build that fail the check are deleted (best effort) so that the rebuild replaces them.
    """
    prefix = f"tb_regressor_{build}_"
    for path in sorted(folder.glob(f"{prefix}*{suffix}")):
        content = path.name[len(prefix):len(path.name) - len(suffix)]
        try:
            if len(content) == 64 and path.is_file() and _file_sha256(path) == content:
                return path
        except OSError:
            pass
        try:
            path.unlink()
        except OSError:
            pass
    return None


def _compile(cc: str, flags: tuple[str, ...], folder: Path, build: str, suffix: str) -> Path:
    """Compile the kernel with ``flags`` into ``folder``; returns the cache file (named by its record)."""
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        src = Path(tmp) / "tb_regressor.c"
        src.write_text(C_SOURCE)
        out = Path(tmp) / f"tb_regressor{suffix}"
        proc = subprocess.run([cc, *flags, str(src), "-o", str(out)], capture_output=True, text=True, timeout=300)
        if proc.returncode != 0:
            raise RuntimeError(f"C compiler failed ({cc} {' '.join(flags)}): {proc.stderr.strip()[:2000]}")
        lib_path = _library_path(folder, build, _file_sha256(out), suffix)
        os.replace(out, lib_path)  # atomic: concurrent builders never see a half-written library
    return lib_path


def _build() -> ctypes.CDLL:
    """Compile (unless cached) and load the kernel; raises ``RuntimeError``/``OSError`` when that is impossible."""
    cc = _compiler()
    if cc is None:
        raise RuntimeError("no C compiler found ($CC, cc, gcc)")
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    suffix = ".dll" if sys.platform == "win32" else ".so"
    ident = [C_SOURCE, _compiler_id(cc), platform.machine(), sys.platform, _cpu_fingerprint()]
    errors = []
    for flags in (NATIVE_FLAGS + CFLAGS, CFLAGS):
        build = _build_hash(ident, flags)
        cached = _cached_library(folder, build, suffix)
        if cached is not None:
            lib_path = cached
            break
        try:
            lib_path = _compile(cc, flags, folder, build, suffix)
            break
        except (RuntimeError, OSError, subprocess.SubprocessError) as exc:
            errors.append(str(exc))
    else:
        raise RuntimeError("; ".join(errors))
    lib = ctypes.CDLL(str(lib_path))
    common = [ctypes.c_int, ctypes.c_long, _DP, _DP, _DP, _DP, _DP, _DP, _DP, _DP]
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


def _inputs(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple[np.ndarray, ...]:
    """cos q, sin q (numpy's vectorised ufuncs, cheaper than per-sample libm calls), qd, qdd: contiguous float64."""
    q = np.asarray(q, dtype=np.float64)
    return (np.ascontiguousarray(np.cos(q)), np.ascontiguousarray(np.sin(q)),
            np.ascontiguousarray(qd, dtype=np.float64), np.ascontiguousarray(qdd, dtype=np.float64))


def _run(lib: ctypes.CDLL, name: str, chain, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, shape_of, *extra
         ) -> np.ndarray:
    """Call kernel ``name`` on a batch; ``shape_of(n_samples, n)`` gives the output shape."""
    n = chain.n
    if n > MAX_JOINTS:
        raise ValueError(f"compiled regressor supports up to {MAX_JOINTS} joints, got {n}")
    rot, pos, axis, grav = _chain_arrays(chain)
    cq, sq, qd, qdd = _inputs(q, qd, qdd)
    out = np.empty(shape_of(cq.shape[0], n))
    rc = getattr(lib, name)(n, cq.shape[0], _ptr(rot), _ptr(pos), _ptr(axis), _ptr(grav), _ptr(cq), _ptr(sq),
                            _ptr(qd), _ptr(qdd), _ptr(out), *extra)
    if rc != 0:
        raise RuntimeError(f"{name} failed with code {rc}")
    return out


def torque_regressor(lib: ctypes.CDLL, chain, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                     extra_cols: int = 0) -> np.ndarray:
    """Torque regressor (N, n, 10n + extra_cols) [columns in the units of the parameters]; extra columns uninitialised.

    ``q`` [rad], ``qd`` [rad/s], ``qdd`` [rad/s^2]: C-contiguous float64 (N, n).
    """
    ld = 10 * chain.n + extra_cols
    return _run(lib, "tb_torque_regressor", chain, q, qd, qdd, lambda n_s, n: (n_s, n, ld), ld)


def observation_matrix(lib: ctypes.CDLL, chain, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Stacked observation matrix (N, 6n, 10n): wrench rows ``[f; n]`` [N, Nm] per unit parameter."""
    return _run(lib, "tb_observation_matrix", chain, q, qd, qdd, lambda n_s, n: (n_s, 6 * n, 10 * n))
