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
once per machine: at first use the C source (``identification/_fast.c``, shipped as package data and read with
:mod:`importlib.resources`) is copied to a cache folder (``<repo>/.cache/``, or the folder in the environment
variable ``TORQUEBENCH_CACHE``) and compiled with ``$CC``, ``cc`` or ``gcc`` (``-O3 -march=native``, retried
without ``-march=native``) into a shared library, then loaded through :mod:`ctypes`. Where no compiler exists, the
source file is missing, the build fails, or ``TORQUEBENCH_NO_C=1`` is set, :func:`kernel` returns ``None`` (with a
``RuntimeWarning`` saying why) and callers use numpy.

Cache record. A cached library is named ``tb_regressor_<build>_<content><suffix>``, which records two SHA-256
hashes: ``<build>`` (32 hex digits) of everything that determines the build -- the bytes of ``_fast.c``, the compiler's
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
import importlib.resources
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

#: the kernel's C source, shipped beside this module as package data (``pyproject.toml``)
SOURCE_NAME = "_fast.c"


def c_source() -> str:
    """Text of the kernel's C source (:data:`SOURCE_NAME`); its bytes are part of the build hash.

    Raises ``RuntimeError`` naming the file when it is missing or not ASCII (a broken install), so that
    :func:`kernel` falls back to numpy with a warning instead of failing at import.
    """
    res = importlib.resources.files(__package__ or "identification").joinpath(SOURCE_NAME)
    try:
        return res.read_bytes().decode("ascii")
    except (OSError, UnicodeDecodeError) as exc:
        raise RuntimeError(f"kernel source {res} unreadable: {exc}") from exc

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


def _compile(cc: str, flags: tuple[str, ...], folder: Path, build: str, suffix: str, source: str) -> Path:
    """Compile ``source`` (the kernel text the build hash was computed over) with ``flags`` into ``folder``;
    returns the cache file (named by its record)."""
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        src = Path(tmp) / "tb_regressor.c"
        src.write_bytes(source.encode("ascii"))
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
    source = c_source()
    ident = [source, _compiler_id(cc), platform.machine(), sys.platform, _cpu_fingerprint()]
    errors = []
    for flags in (NATIVE_FLAGS + CFLAGS, CFLAGS):
        build = _build_hash(ident, flags)
        cached = _cached_library(folder, build, suffix)
        if cached is not None:
            lib_path = cached
            break
        try:
            lib_path = _compile(cc, flags, folder, build, suffix, source)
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
