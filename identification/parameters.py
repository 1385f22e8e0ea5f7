"""The one parameter order of torquebench, and converters.

Standard inertial parameters, per body ``j`` (Pinocchio's order, inertia about the *body frame origin*,
expressed in the body frame)::

    [m, mcx, mcy, mcz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]
     kg  kg m (first moments)  kg m^2 (second moments about the joint frame origin)

A robot with ``n`` bodies has ``10 n`` inertial parameters, body 1 first. Friction and drive parameters are
appended *after* all inertial parameters, per joint, in the order given by :data:`FRICTION_ORDER`
(``fv`` viscous [Nm s/rad], ``fc`` Coulomb [Nm], ``fo`` offset [Nm], ``ia`` reflected rotor inertia
[kg m^2]); only the kinds asked for are present, e.g. ``("fv", "fc")`` gives ``[fv1, fc1, fv2, fc2, ...]``.

These column kinds are the layout of :func:`identification.regressor.torque_regressor` ``(friction=...)``. The
friction *models* (``"viscous_coulomb"``, ``"cubic"``, ...) and how a kind tuple maps onto them are named in one
place, :data:`identification.friction.FRICTION_MODELS` / :func:`identification.friction.friction_model`; there the
rotor inertias ``ia`` come after all friction columns (``[theta_rb | theta_f | theta_ia]``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

INERTIAL_NAMES: tuple[str, ...] = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
N_INERTIAL = len(INERTIAL_NAMES)
FRICTION_ORDER: tuple[str, ...] = ("fv", "fc", "fo", "ia")


def check_friction_kinds(kinds: Sequence[str]) -> tuple[str, ...]:
    """Validate friction column kinds against :data:`FRICTION_ORDER`; return them in canonical order."""
    unknown = [k for k in kinds if k not in FRICTION_ORDER]
    if unknown:
        raise ValueError(f"unknown friction/drive column kind(s) {unknown}; expected a subset of {FRICTION_ORDER}")
    return tuple(k for k in FRICTION_ORDER if k in kinds)


def parameter_names(n_bodies: int, friction: Sequence[str] = ()) -> list[str]:
    """Names of the full parameter vector, e.g. ``['m1', 'mcx1', ..., 'Izz6', 'fv1', 'fc1', ...]``."""
    names = [f"{p}{j + 1}" for j in range(n_bodies) for p in INERTIAL_NAMES]
    kinds = check_friction_kinds(friction)
    names += [f"{k}{j + 1}" for j in range(n_bodies) for k in kinds]
    return names


def inertia_to_params(inertia: pin.Inertia) -> np.ndarray:
    """Pinocchio ``Inertia`` -> 10-vector in the documented order (inertia about the frame origin)."""
    m = inertia.mass
    c = np.asarray(inertia.lever)
    i_o = np.asarray(inertia.inertia) + m * (c @ c * np.eye(3) - np.outer(c, c))
    return np.array([m, *(m * c), i_o[0, 0], i_o[0, 1], i_o[1, 1], i_o[0, 2], i_o[1, 2], i_o[2, 2]])


def params_to_inertia(p: np.ndarray) -> pin.Inertia:
    """10-vector -> Pinocchio ``Inertia``. Raises for a non-positive mass (no centre of mass exists)."""
    p = np.asarray(p, dtype=float)
    if p.shape != (N_INERTIAL,):
        raise ValueError(f"expected a 10-vector of inertial parameters, got shape {p.shape}")
    m = p[0]
    if not m > 0:
        raise ValueError(f"mass must be > 0 to build an Inertia, got {m}")
    c = p[1:4] / m
    i_o = inertia_matrix(p)
    i_c = i_o - m * (c @ c * np.eye(3) - np.outer(c, c))
    return pin.Inertia(m, c, i_c)


def inertia_matrix(p: np.ndarray) -> np.ndarray:
    """3x3 rotational inertia about the frame origin [kg m^2] from a 10-vector."""
    _, _, _, _, ixx, ixy, iyy, ixz, iyz, izz = np.asarray(p, dtype=float)
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def pseudo_inertia(p: np.ndarray) -> np.ndarray:
    """4x4 pseudo-inertia ``J = [[Sigma, h], [h^T, m]]`` with ``Sigma = tr(I)/2 * 1 - I`` (Wensing et al. 2017).

    ``J`` is positive semidefinite exactly when the parameters are physically realisable by a mass density.
    """
    p = np.asarray(p, dtype=float)
    i_o = inertia_matrix(p)
    sigma = 0.5 * np.trace(i_o) * np.eye(3) - i_o
    j = np.zeros((4, 4))
    j[:3, :3] = sigma
    j[:3, 3] = p[1:4]
    j[3, :3] = p[1:4]
    j[3, 3] = p[0]
    return j


def pseudo_inertia_to_params(j: np.ndarray) -> np.ndarray:
    """Inverse of :func:`pseudo_inertia`."""
    sigma = j[:3, :3]
    i_o = np.trace(sigma) * np.eye(3) - sigma
    h = j[:3, 3]
    return np.array([j[3, 3], *h, i_o[0, 0], i_o[0, 1], i_o[1, 1], i_o[0, 2], i_o[1, 2], i_o[2, 2]])


def model_params(model: pin.Model) -> np.ndarray:
    """All inertial parameters of a Pinocchio model (bodies 1..n, universe excluded), shape ``(10 n,)``."""
    return np.concatenate([inertia_to_params(model.inertias[j]) for j in range(1, model.njoints)])


def set_model_params(model: pin.Model, theta: np.ndarray) -> pin.Model:
    """Return a copy of ``model`` whose body inertias are the 10n-vector ``theta``."""
    n = model.njoints - 1
    theta = np.asarray(theta, dtype=float)
    if theta.shape[0] < N_INERTIAL * n:
        raise ValueError(f"expected at least {N_INERTIAL * n} inertial parameters, got {theta.shape[0]}")
    out = model.copy()
    for j in range(n):
        out.inertias[j + 1] = params_to_inertia(theta[N_INERTIAL * j : N_INERTIAL * (j + 1)])
    return out


def min_pseudo_inertia_eigs(theta: np.ndarray, n_bodies: int) -> np.ndarray:
    """Smallest eigenvalue of each body's pseudo-inertia (>= 0 means physically consistent)."""
    return np.array(
        [np.linalg.eigvalsh(pseudo_inertia(theta[N_INERTIAL * j : N_INERTIAL * (j + 1)]))[0] for j in range(n_bodies)]
    )


def perturbed_model(model: pin.Model, rng: np.random.Generator, mass_dev: float, com_dev: float,
                    inertia_dev: float) -> pin.Model:
    """A copy of ``model`` with physically consistent link inertias off the given ones, drawn from ``rng`` link by
    link (mass, then COM, then inertia): mass x (1 + U(+-mass_dev)), centre of mass + U(+-com_dev) [m] per axis,
    rotational inertia about the COM x (1 + U(+-inertia_dev)) (a positive scaling of a PSD matrix). The one
    definition of a "true" arm off its nominal model (the CURA6 twin's, the identification sweep's)."""
    out = model.copy()
    for j in range(1, out.njoints):
        ine = out.inertias[j]
        m = ine.mass * (1.0 + rng.uniform(-mass_dev, mass_dev))
        c = np.asarray(ine.lever) + rng.uniform(-com_dev, com_dev, 3)
        i_c = np.asarray(ine.inertia) * (1.0 + rng.uniform(-inertia_dev, inertia_dev))
        out.inertias[j] = pin.Inertia(m, c, i_c)
    return out
