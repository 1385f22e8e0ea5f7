"""The regressors of :mod:`identification.regressor` as CasADi SX expressions and ``casadi.Function`` objects.

The PyPI ``pin`` wheel has no ``pinocchio.casadi``, so the recursion is written here in CasADi: the same forward
pass (spatial velocities and accelerations in each joint frame, gravity as a base acceleration ``-g``) and the same
backward accumulation of body regressors over the joint placements of :func:`identification.regressor.chain_of`.
Conventions, parameter order and friction columns are those of :mod:`identification.regressor` and
:mod:`identification.parameters`:

* :func:`torque_regressor_function` ``(q, qd, qdd) -> Y`` (``n x 10n [+ n * len(friction)]``; 6x60 for six joints),
  equal to ``pinocchio.computeJointTorqueRegressor`` for the inertial part;
* :func:`observation_matrix_function` ``(q, qd, qdd) -> H`` (``6n x 10n``; 36x60), the stacked joint wrenches of
  the paper's Eq. (11), upper block-triangular (structurally zero below the diagonal).

Inputs are column vectors ``q`` [rad], ``qd`` [rad/s], ``qdd`` [rad/s^2]; outputs are in the units of the
numeric versions (torque rows in Nm per unit parameter). The functions can be called on numbers (``DM``), on SX or
on MX symbols, and mapped over samples with ``Function.map``.

Placement entries with ``|x| < 1e-14`` (e.g. ``cos(90 deg) = 6e-17``) are set to exact zeros so that the SX graph
stays sparse; this changes results by ~1e-17 relative, far below the 1e-10 agreement the tests hold.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from identification.parameters import N_INERTIAL, check_friction_kinds
from identification.regressor import DEFAULT_COULOMB_EPS, Chain, chain_of

if TYPE_CHECKING:
    from identification.robot import RobotModel

_ZERO_TOL = 1e-14


def _clean(x: np.ndarray) -> np.ndarray:
    x = np.array(x, dtype=float)
    x[np.abs(x) < _ZERO_TOL] = 0.0
    return x


def _as_chain(robot_or_chain: RobotModel | Chain) -> Chain:
    return robot_or_chain if isinstance(robot_or_chain, Chain) else chain_of(robot_or_chain)


def _skew(v) -> ca.SX:
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]),
        ca.horzcat(v[2], 0, -v[0]),
        ca.horzcat(-v[1], v[0], 0),
    )


def _inertia_map(w) -> ca.SX:
    """``L(w) @ [Ixx, Ixy, Iyy, Ixz, Iyz, Izz] = I w`` (3x6)."""
    return ca.vertcat(
        ca.horzcat(w[0], w[1], 0, w[2], 0, 0),
        ca.horzcat(0, w[0], w[1], 0, w[2], 0),
        ca.horzcat(0, 0, 0, w[0], w[1], w[2]),
    )


def body_regressor_sx(v, w, a, alpha) -> ca.SX:
    """Body regressor ``K`` (6x10) of :func:`identification.regressor.body_regressor`, in SX.

    ``v`` [m/s], ``w`` [rad/s], ``a`` [m/s^2], ``alpha`` [rad/s^2]: spatial velocity and acceleration of the body
    frame, expressed in it. ``K @ rho`` is the body wrench ``[f; n]`` [N; Nm] at the frame origin.
    """
    a_eff = a + ca.cross(w, v)
    sw = _skew(w)
    top = ca.horzcat(a_eff, _skew(alpha) + sw @ sw, ca.SX.zeros(3, 6))
    bottom = ca.horzcat(ca.SX.zeros(3, 1), -_skew(a_eff), _inertia_map(alpha) + sw @ _inertia_map(w))
    return ca.vertcat(top, bottom)


def _wrench_blocks(chain: Chain, q, qd, qdd) -> list[ca.SX]:
    """``W[i]`` (6 x 10 (n - i)) in SX: wrench at joint ``i`` of bodies ``i..n``, per body parameter block."""
    n = chain.n
    rot0 = [_clean(r) for r in chain.rot]
    pos = [_clean(p) for p in chain.pos]
    axes = [_clean(s) for s in chain.axis]
    w = ca.SX.zeros(3, 1)
    v = ca.SX.zeros(3, 1)
    alpha = ca.SX.zeros(3, 1)
    a = ca.SX(_clean(-chain.gravity))
    rots: list[ca.SX] = []
    ks: list[ca.SX] = []
    for i in range(n):
        s = axes[i]
        sk = np.array([[0, -s[2], s[1]], [s[2], 0, -s[0]], [-s[1], s[0], 0]])
        rq = ca.SX(np.eye(3)) + ca.sin(q[i]) * ca.SX(sk) + (1 - ca.cos(q[i])) * ca.SX(sk @ sk)
        r = ca.SX(rot0[i]) @ rq  # child frame orientation in the parent frame
        rt = r.T
        p = ca.SX(pos[i])
        sqd = qd[i] * ca.SX(s)
        w_new = rt @ w + sqd
        v_new = rt @ (v + ca.cross(w, p))
        alpha_new = rt @ alpha + qdd[i] * ca.SX(s) + ca.cross(w_new, sqd)
        a_new = rt @ (a + ca.cross(alpha, p)) + ca.cross(v_new, sqd)
        w, v, alpha, a = w_new, v_new, alpha_new, a_new
        rots.append(r)
        ks.append(body_regressor_sx(v, w, a, alpha))
    blocks: list[ca.SX] = [ca.SX()] * n
    blocks[n - 1] = ks[n - 1]
    for i in range(n - 2, -1, -1):
        child = blocks[i + 1]
        r = rots[i + 1]
        p = _skew(ca.SX(pos[i + 1]))
        f = r @ child[0:3, :]
        m = r @ child[3:6, :] + p @ f
        blocks[i] = ca.horzcat(ks[i], ca.vertcat(f, m))
    return blocks


def _check_symbols(q, qd, qdd, n: int) -> None:
    for name, x in (("q", q), ("qd", qd), ("qdd", qdd)):
        if x.shape != (n, 1):
            raise ValueError(f"{name} must be an SX column of shape ({n}, 1), got {x.shape}")


def observation_matrix_sx(robot_or_chain: RobotModel | Chain, q: ca.SX, qd: ca.SX, qdd: ca.SX) -> ca.SX:
    """Observation matrix (6n x 10n) of the paper's Eq. (11) as an SX expression of the SX columns ``q, qd, qdd``."""
    chain = _as_chain(robot_or_chain)
    n = chain.n
    _check_symbols(q, qd, qdd, n)
    out = ca.SX(6 * n, N_INERTIAL * n)
    for i, blk in enumerate(_wrench_blocks(chain, q, qd, qdd)):
        out[6 * i : 6 * i + 6, N_INERTIAL * i :] = blk
    return out


def friction_columns_sx(qd: ca.SX, qdd: ca.SX, kinds: Sequence[str] = ("fv", "fc"),
                        coulomb_eps: float = DEFAULT_COULOMB_EPS) -> ca.SX:
    """Friction/drive columns (n x n len(kinds)), as :func:`identification.regressor.friction_columns`.

    ``fv``: qd [rad/s]; ``fc``: tanh(qd / eps) (sign(qd) if eps = 0); ``fo``: 1; ``ia``: qdd [rad/s^2].
    """
    kinds = check_friction_kinds(kinds)
    n = qd.shape[0]
    out = ca.SX(n, n * len(kinds))
    for j in range(n):
        cols = {
            "fv": qd[j],
            "fc": ca.sign(qd[j]) if coulomb_eps == 0 else ca.tanh(qd[j] / coulomb_eps),
            "fo": ca.SX(1.0),
            "ia": qdd[j],
        }
        for c, kind in enumerate(kinds):
            out[j, j * len(kinds) + c] = cols[kind]
    return out


def torque_regressor_sx(robot_or_chain: RobotModel | Chain, q: ca.SX, qd: ca.SX, qdd: ca.SX,
                        friction: Sequence[str] = (), coulomb_eps: float = DEFAULT_COULOMB_EPS) -> ca.SX:
    """Joint-torque regressor (n x 10n [+ n len(friction)]) as an SX expression: ``Y @ theta = tau`` [Nm]."""
    chain = _as_chain(robot_or_chain)
    n = chain.n
    _check_symbols(q, qd, qdd, n)
    y = ca.SX(n, N_INERTIAL * n)
    for i, blk in enumerate(_wrench_blocks(chain, q, qd, qdd)):
        y[i, N_INERTIAL * i :] = ca.SX(_clean(chain.axis[i])).T @ blk[3:6, :]
    if friction:
        y = ca.horzcat(y, friction_columns_sx(qd, qdd, friction, coulomb_eps))
    return y


def _symbols(n: int) -> tuple[ca.SX, ca.SX, ca.SX]:
    return ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)


def torque_regressor_function(robot: RobotModel | Chain, friction: Sequence[str] = (),
                              coulomb_eps: float = DEFAULT_COULOMB_EPS, columns: Sequence[int] | None = None,
                              name: str = "torque_regressor") -> ca.Function:
    """``casadi.Function`` ``(q, qd, qdd) -> Y`` with ``Y`` (n x p) the joint-torque regressor.

    ``columns`` (optional) keeps only those parameter columns, e.g. ``BaseParameters.base_idx`` for the base
    regressor ``(n x r)``.
    """
    chain = _as_chain(robot)
    q, qd, qdd = _symbols(chain.n)
    y = torque_regressor_sx(chain, q, qd, qdd, friction, coulomb_eps)
    if columns is not None:
        y = y[:, [int(c) for c in columns]]
    return ca.Function(name, [q, qd, qdd], [y], ["q", "qd", "qdd"], ["Y"])


def observation_matrix_function(robot: RobotModel | Chain, name: str = "observation_matrix") -> ca.Function:
    """``casadi.Function`` ``(q, qd, qdd) -> H`` with ``H`` (6n x 10n) the stacked joint-wrench matrix."""
    chain = _as_chain(robot)
    q, qd, qdd = _symbols(chain.n)
    return ca.Function(name, [q, qd, qdd], [observation_matrix_sx(chain, q, qd, qdd)], ["q", "qd", "qdd"], ["H"])


def evaluate(fun: ca.Function, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Evaluate a ``(q, qd, qdd) -> matrix`` function on a batch ``(N, n)``: returns ``(N, rows, cols)``.

    Uses ``Function.map`` (one call for the batch), so the result layout matches the numeric batched regressors.
    """
    q, qd, qdd = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, qd, qdd))
    n_s = q.shape[0]
    rows, cols = fun.size_out(0)
    out = np.asarray(fun.map(n_s)(q.T, qd.T, qdd.T))  # (rows, cols * N), sample blocks side by side
    return out.reshape(rows, n_s, cols).transpose(1, 0, 2)
