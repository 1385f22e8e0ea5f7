"""Batched, vectorised regressors of a serial revolute arm (numpy).

Conventions (Pinocchio's): every joint frame ``i`` is the body frame of body ``i``; spatial velocities and
accelerations are expressed in that frame; wrenches are ``[f; n]`` (force [N] first, moment [Nm] second) at the
joint frame origin; gravity enters as a base acceleration ``+g`` along base ``z``. Parameters follow
:mod:`identification.parameters`.

* :func:`body_regressor` ``K_j`` (6x10): wrench of body ``j`` alone, ``f_j = K_j(v_j, a_j) rho_j`` (paper Eq. 9).
* :func:`observation_matrix` (``6n x 10n``, 36x60 for six joints): the stacked joint wrenches of the paper's Eq. (11),
  block ``(i, j) = X*_{i<-j} K_j`` for ``j >= i`` and zero below the diagonal (upper block-triangular): the wrench
  transmitted by joint ``i`` depends on bodies ``i..n`` only.
* :func:`torque_regressor` (``n x 10n``): block row ``i`` of the observation matrix projected on joint axis ``i``;
  equal to ``pinocchio.computeJointTorqueRegressor``. Friction/drive columns are appended on request.

Everything is evaluated for ``N`` samples at once. :func:`torque_regressor` and :func:`observation_matrix` run a
compiled C kernel (:mod:`identification._fast`, built with the system C compiler at first use and cached) that
loops over the samples in SIMD lanes; it computes torque rows by carrying each joint axis forward into the body
frames, ``Y_ij = (X_{j<-i} S_i)^T K_j``, instead of propagating full wrenches back. Where no C compiler exists
(or ``TORQUEBENCH_NO_C=1``) numpy runs instead, with array operations over the sample axis and no Python loop over
samples: the same axis-forward formulas with the sample axis last for the torque regressor (~10x slower than the
kernel), the wrench-propagation reference below for the observation matrix (~5-10x slower). All give the same
numbers to rounding (~1e-15 relative) and equal Pinocchio's; ``tests/test_regressor_fastpath.py`` holds them to
1e-12 (the private ``_torque_regressor_numpy`` and ``_observation_matrix_numpy`` are the references).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from identification import _fast
from identification.friction import DEFAULT_COULOMB_EPS  # noqa: F401 (re-exported; the one definition)
from identification.kinematics import check_serial_revolute, joint_axis
from identification.parameters import N_INERTIAL, check_friction_kinds


@dataclass(frozen=True)
class Chain:
    """Constant kinematic data of a serial revolute chain: per joint placement ``(R0, p)`` and unit axis."""

    rot: np.ndarray  # (n, 3, 3) placement rotation of joint i in its parent frame
    pos: np.ndarray  # (n, 3) placement translation [m]
    axis: np.ndarray  # (n, 3) unit joint axis in the joint frame
    gravity: np.ndarray  # (3,) gravity vector in the base frame [m/s^2]

    @property
    def n(self) -> int:
        return self.rot.shape[0]


def chain_of(robot) -> Chain:
    """:class:`Chain` of a ``RobotModel`` or a ``pinocchio.Model`` (serial, revolute joints only)."""
    model: pin.Model = getattr(robot, "model", robot)
    check_serial_revolute(model, getattr(model, "name", "model"))
    n = model.njoints - 1
    rot = np.stack([np.asarray(model.jointPlacements[j].rotation) for j in range(1, n + 1)])
    pos = np.stack([np.asarray(model.jointPlacements[j].translation) for j in range(1, n + 1)])
    axis = np.stack([joint_axis(model, j) for j in range(1, n + 1)])
    return Chain(rot=rot, pos=pos, axis=axis, gravity=np.asarray(model.gravity.linear, dtype=float).copy())


def _as_batch(q, qd, qdd, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    out = []
    for name, x in (("q", q), ("qd", qd), ("qdd", qdd)):
        x = np.asarray(x, dtype=float)
        if x.ndim == 1:
            x = x[None, :]
        if x.ndim != 2 or x.shape[1] != n:
            raise ValueError(f"{name} must have shape (N, {n}) or ({n},), got {np.shape(x)}")
        out.append(x)
    if not (out[0].shape == out[1].shape == out[2].shape):
        raise ValueError(f"q, qd, qdd must have equal shapes, got {[o.shape for o in out]}")
    return out[0], out[1], out[2]


def _skew(v: np.ndarray) -> np.ndarray:
    """(N, 3) -> (N, 3, 3) cross-product matrices."""
    z = np.zeros(v.shape[0])
    return np.stack(
        [np.stack([z, -v[:, 2], v[:, 1]], -1), np.stack([v[:, 2], z, -v[:, 0]], -1),
         np.stack([-v[:, 1], v[:, 0], z], -1)],
        axis=1,
    )


def _inertia_map(w: np.ndarray) -> np.ndarray:
    """(N, 3) -> (N, 3, 6): ``L(w) @ [Ixx, Ixy, Iyy, Ixz, Iyz, Izz] = I w``."""
    z = np.zeros(w.shape[0])
    x, y, zz = w[:, 0], w[:, 1], w[:, 2]
    return np.stack(
        [np.stack([x, y, z, zz, z, z], -1), np.stack([z, x, y, z, zz, z], -1), np.stack([z, z, z, x, y, zz], -1)],
        axis=1,
    )


def body_regressor(v: np.ndarray, w: np.ndarray, a: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Body regressor ``K`` (N, 6, 10) from spatial velocity ``(v, w)`` and spatial acceleration ``(a, alpha)``.

    Same as ``pinocchio.bodyRegressor``: ``K @ rho = I (a, alpha) + (v, w) x* I (v, w)``.
    """
    n_s = v.shape[0]
    k = np.zeros((n_s, 6, N_INERTIAL))
    a_eff = a + np.cross(w, v)  # classical linear acceleration of the frame origin (incl. gravity offset)
    sw = _skew(w)
    k[:, 0:3, 0] = a_eff
    k[:, 0:3, 1:4] = _skew(alpha) + sw @ sw
    k[:, 3:6, 1:4] = -_skew(a_eff)
    k[:, 3:6, 4:10] = _inertia_map(alpha) + sw @ _inertia_map(w)
    return k


def _forward(chain: Chain, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray):
    """Per-joint rotations (parent <- child) and body regressors for a batch."""
    n_s = q.shape[0]
    w = np.zeros((n_s, 3))
    v = np.zeros((n_s, 3))
    alpha = np.zeros((n_s, 3))
    a = np.broadcast_to(-chain.gravity, (n_s, 3)).copy()
    rots, ks = [], []
    for i in range(chain.n):
        s = chain.axis[i]
        sk = np.array([[0, -s[2], s[1]], [s[2], 0, -s[0]], [-s[1], s[0], 0]])
        c, sn = np.cos(q[:, i]), np.sin(q[:, i])
        rq = np.eye(3) + sn[:, None, None] * sk + (1.0 - c)[:, None, None] * (sk @ sk)
        r = chain.rot[i] @ rq  # (N, 3, 3): child frame orientation in the parent frame
        p = chain.pos[i]
        rt = np.swapaxes(r, 1, 2)
        sqd = qd[:, i, None] * s
        w_new = np.einsum("nij,nj->ni", rt, w) + sqd
        v_new = np.einsum("nij,nj->ni", rt, v + np.cross(w, p))
        alpha_new = np.einsum("nij,nj->ni", rt, alpha) + qdd[:, i, None] * s + np.cross(w_new, sqd)
        a_new = np.einsum("nij,nj->ni", rt, a + np.cross(alpha, p)) + np.cross(v_new, sqd)
        w, v, alpha, a = w_new, v_new, alpha_new, a_new
        rots.append(r)
        ks.append(body_regressor(v, w, a, alpha))
    return rots, ks


def _wrench_blocks(chain: Chain, q, qd, qdd) -> list[np.ndarray]:
    """``W[i]`` (N, 6, 10 (n - i)): wrench at joint i of bodies i..n, per body parameter block."""
    rots, ks = _forward(chain, q, qd, qdd)
    n = chain.n
    blocks: list[np.ndarray] = [None] * n  # type: ignore[list-item]
    blocks[n - 1] = ks[n - 1]
    for i in range(n - 2, -1, -1):
        child = blocks[i + 1]
        r = rots[i + 1]
        p = chain.pos[i + 1]
        f = r @ child[:, 0:3, :]
        m = r @ child[:, 3:6, :] + np.cross(p, f, axisa=0, axisb=1, axisc=1)
        blocks[i] = np.concatenate([ks[i], np.concatenate([f, m], axis=1)], axis=2)
    return blocks


def observation_matrix(robot, q, qd, qdd) -> np.ndarray:
    """Stacked joint-wrench observation matrix (N, 6n, 10n) of the paper's Eq. (11): 36x60 for six joints.

    Row block ``i`` is the wrench ``[f; n]`` transmitted by joint ``i``, in joint frame ``i``.
    """
    chain = chain_of(robot)
    q, qd, qdd = _as_batch(q, qd, qdd, chain.n)
    lib = _fast.kernel() if chain.n <= _fast.MAX_JOINTS else None
    if lib is not None:
        return _fast.observation_matrix(lib, chain, q, qd, qdd)
    return _observation_matrix_numpy(chain, q, qd, qdd)


def _observation_matrix_numpy(chain: Chain, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Numpy reference of :func:`observation_matrix` (used where the compiled kernel is unavailable)."""
    n = chain.n
    out = np.zeros((q.shape[0], 6 * n, N_INERTIAL * n))
    for i, blk in enumerate(_wrench_blocks(chain, q, qd, qdd)):
        out[:, 6 * i : 6 * i + 6, N_INERTIAL * i :] = blk
    return out


def friction_columns(qd, qdd, kinds: Sequence[str] = ("fv", "fc"), coulomb_eps: float = DEFAULT_COULOMB_EPS
                     ) -> np.ndarray:
    """Per-joint friction/drive columns (N, n, n * len(kinds)), block diagonal, order of ``FRICTION_ORDER``.

    ``fv``: qd [rad/s]; ``fc``: tanh(qd / eps) (sign(qd) if eps = 0); ``fo``: 1 (torque offset);
    ``ia``: qdd [rad/s^2] (reflected rotor inertia).
    """
    kinds = check_friction_kinds(kinds)
    qd = np.atleast_2d(np.asarray(qd, dtype=float))
    qdd = np.atleast_2d(np.asarray(qdd, dtype=float))
    n_s, n = qd.shape
    cols = {
        "fv": qd,
        "fc": np.sign(qd) if coulomb_eps == 0 else np.tanh(qd / coulomb_eps),
        "fo": np.ones_like(qd),
        "ia": qdd,
    }
    out = np.zeros((n_s, n, n * len(kinds)))
    for j in range(n):
        for c, kind in enumerate(kinds):
            out[:, j, j * len(kinds) + c] = cols[kind][:, j]
    return out


def torque_regressor(robot, q, qd, qdd, friction: Sequence[str] = (),
                     coulomb_eps: float = DEFAULT_COULOMB_EPS) -> np.ndarray:
    """Joint-torque regressor (N, n, 10n [+ n * len(friction)]): ``Y @ theta = tau`` [Nm].

    Equal to ``pinocchio.computeJointTorqueRegressor`` for the inertial part.
    """
    chain = chain_of(robot)
    q, qd, qdd = _as_batch(q, qd, qdd, chain.n)
    n = chain.n
    kinds = check_friction_kinds(friction) if friction else ()
    lib = _fast.kernel() if n <= _fast.MAX_JOINTS else None
    if lib is None:
        y = _torque_regressor_numpy_fast(chain, q, qd, qdd, extra_cols=n * len(kinds))
    else:
        y = _fast.torque_regressor(lib, chain, q, qd, qdd, extra_cols=n * len(kinds))
    if kinds:
        y[:, :, N_INERTIAL * n :] = friction_columns(qd, qdd, kinds, coulomb_eps)
    return y


def _torque_regressor_numpy(chain: Chain, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Numpy reference of the inertial part of :func:`torque_regressor` (N, n, 10n)."""
    n = chain.n
    y = np.zeros((q.shape[0], n, N_INERTIAL * n))
    for i, blk in enumerate(_wrench_blocks(chain, q, qd, qdd)):
        y[:, i, N_INERTIAL * i :] = np.einsum("k,nkp->np", chain.axis[i], blk[:, 3:6, :])
    return y


def project_on_axes(robot, obs: np.ndarray) -> np.ndarray:
    """Project an observation matrix (N, 6n, p) on the joint axes: (N, n, p) torque rows."""
    chain = chain_of(robot)
    n = chain.n
    blocks = obs.reshape(obs.shape[0], n, 6, obs.shape[2])[:, :, 3:6, :]
    return np.einsum("ik,nikp->nip", chain.axis, blocks)


def stack(y: np.ndarray) -> np.ndarray:
    """(N, n, p) -> (N n, p): samples stacked, joints interleaved (sample 0 joints 1..n, sample 1, ...)."""
    return y.reshape(-1, y.shape[-1])


# --- numpy fallback of the torque regressor: sample axis last, joint axes carried forward ---------------------------
_CHUNK = 1024  # samples per block: keeps the (.., chunk) work arrays in cache


def _skew3(v: np.ndarray) -> np.ndarray:
    """(3,) -> (3, 3) cross-product matrix, ``_skew3(a) @ b = a x b``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over axis 0 of (3, ...) arrays (broadcasting the rest)."""
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _rt(r: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``R^T x`` for R (3, 3, m) and x (3, m) or (3, k, m)."""
    if x.ndim == 2:
        return r[0] * x[0] + r[1] * x[1] + r[2] * x[2]
    return r[0][:, None] * x[0] + r[1][:, None] * x[1] + r[2][:, None] * x[2]


def _forward_t(chain: Chain, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple[list, list]:
    """Forward pass, sample axis last, for one block of m samples (inputs (m, n)).

    Returns per body the rotation parent <- child (3, 3, m) and ``(ae, F, Mi)``: classical acceleration of the
    origin incl. gravity (3, m) [m/s^2], and the non-trivial blocks of the body regressor ``K``:
    ``F = [al]x + [w]x^2`` (3, 3, m) (force rows, first-moment columns) and ``Mi = L(al) + [w]x L(w)`` (3, 6, m)
    (moment rows, inertia columns).
    """
    n, m = chain.n, q.shape[0]
    c, s, qd, qdd = np.cos(q).T, np.sin(q).T, qd.T, qdd.T
    w = np.zeros((3, m))
    v = np.zeros((3, m))
    al = np.zeros((3, m))
    a = np.repeat(-chain.gravity[:, None], m, axis=1)
    rots, bodies = [], []
    for k in range(n):
        ax, r0, p = chain.axis[k], chain.rot[k], chain.pos[k]
        ra = r0 @ np.outer(ax, ax)  # R(q) = ra + cos(q) (r0 - ra) + sin(q) r0 [ax]x
        r = ra[:, :, None] + (r0 - ra)[:, :, None] * c[k] + (r0 @ _skew3(ax))[:, :, None] * s[k]
        sqd = ax[:, None] * qd[k]
        p_x = _skew3(p)
        w_new = _rt(r, w) + sqd
        v_new = _rt(r, v - p_x @ w)  # w x p = -[p]x w
        al_new = _rt(r, al) + ax[:, None] * qdd[k] + _cross(w_new, sqd)
        a_new = _rt(r, a - p_x @ al) + _cross(v_new, sqd)
        w, v, al, a = w_new, v_new, al_new, a_new
        ae = a + _cross(w, v)  # classical acceleration of the origin (incl. gravity)
        xx, yy, zz, xy, xz, yz = w[0] * w[0], w[1] * w[1], w[2] * w[2], w[0] * w[1], w[0] * w[2], w[1] * w[2]
        f = np.stack([-(yy + zz), xy - al[2], xz + al[1],  # [al]x + [w]x^2, row-major
                      xy + al[2], -(xx + zz), yz - al[0],
                      xz - al[1], yz + al[0], -(xx + yy)]).reshape(3, 3, m)
        mi = np.stack([al[0], al[1] - xz, -yz, al[2] + xy, yy - zz, yz,  # L(al) + [w]x L(w), row-major 3x6
                       xz, al[0] + yz, al[1], zz - xx, al[2] - xy, -xz,
                       -xy, xx - yy, xy, al[0] - yz, al[1] + xz, al[2]]).reshape(3, 6, m)
        rots.append(r)
        bodies.append((ae, f, mi))
    return rots, bodies


def _torque_block(chain: Chain, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Inertial torque regressor, transposed: (n, 10n, m) for one block of m samples (inputs (m, n))."""
    n, m = chain.n, q.shape[0]
    rots, bodies = _forward_t(chain, q, qd, qdd)
    yt = np.zeros((n, N_INERTIAL * n, m))
    lin = np.zeros((3, 0, m))
    ang = np.zeros((3, 0, m))
    for j in range(n):
        if j:  # carry the axes of joints 0..j-1 from frame j-1 into frame j
            t = lin - np.tensordot(_skew3(chain.pos[j]), ang, axes=(1, 0))  # lin + ang x p
            lin, ang = _rt(rots[j], t), _rt(rots[j], ang)
        lin = np.concatenate([lin, np.zeros((3, 1, m))], axis=1)
        ang = np.concatenate([ang, np.broadcast_to(chain.axis[j][:, None, None], (3, 1, m))], axis=1)
        ae, f, mi = bodies[j]
        col = N_INERTIAL * j
        yt[: j + 1, col] = (lin * ae[:, None]).sum(0)
        yt[: j + 1, col + 1 : col + 4] = ((f[:, :, None] * lin[:, None]).sum(0)
                                          + _cross(ae[:, None], ang)).transpose(1, 0, 2)
        yt[: j + 1, col + 4 : col + 10] = (mi[:, :, None] * ang[:, None]).sum(0).transpose(1, 0, 2)
    return yt


def _torque_regressor_numpy_fast(chain: Chain, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                                 extra_cols: int = 0) -> np.ndarray:
    """Fallback of :func:`torque_regressor` without a compiler: (N, n, 10n + extra_cols), extra columns zero.

    Same formulas as the compiled kernel (``Y_ij = (X_{j<-i} S_i)^T K_j``), in numpy with the sample axis last,
    in blocks of :data:`_CHUNK` samples.
    """
    n = chain.n
    y = np.zeros((q.shape[0], n, N_INERTIAL * n + extra_cols))
    for k0 in range(0, q.shape[0], _CHUNK):
        sl = slice(k0, k0 + _CHUNK)
        y[sl, :, : N_INERTIAL * n] = _torque_block(chain, q[sl], qd[sl], qdd[sl]).transpose(2, 0, 1)
    return y

