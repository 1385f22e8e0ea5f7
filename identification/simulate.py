"""Simulated identification runs: a "true" arm perturbed off a nominal one, and its measured torque.

Used by the prior-weight sweep (:mod:`benchmark.tools.prior_sweep`), the example folder
(:mod:`benchmark.example_folder`) and the tests. SIMULATED data only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from identification.regressor import DEFAULT_COULOMB_EPS

SWEEP_NOISE = (0.5, 0.5, 0.4, 0.1, 0.1, 0.1)  # Nm per joint: torque noise of the sweep (UR10e at rest)
SWEEP_FRICTION = ((2.0, 2.0, 1.5, 0.5, 0.5, 0.3), (3.0, 3.0, 2.0, 1.0, 1.0, 0.5),
                  (0.2, -0.3, 0.1, 0.05, -0.05, 0.02))  # fv [Nm s/rad], fc [Nm], fo [Nm] per joint


def perturbed_robot(robot, seed: int = 0, mass_dev: float = 0.15, com_dev: float = 0.02,
                    inertia_dev: float = 0.25):
    """A physically consistent "true" arm off ``robot``'s nominal inertias: masses x (1 + U(+-mass_dev)), COM
    + U(+-com_dev) [m] per axis, inertias about the COM x (1 + U(+-inertia_dev)) (the CURA6 twin's deviations)."""

    from identification.parameters import perturbed_model

    model = perturbed_model(robot.model, np.random.default_rng([seed, 7]), mass_dev, com_dev, inertia_dev)
    return replace(robot, model=model, name=f"{robot.name}_true")


def simulate_run(truth, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, noise: Sequence[float] = SWEEP_NOISE,
                 friction: Sequence[Sequence[float]] = SWEEP_FRICTION, seed: int = 0,
                 coulomb_eps: float = DEFAULT_COULOMB_EPS) -> np.ndarray:
    """Measured torque (N, n) [Nm] of ``truth`` on a trajectory: rigid body + viscous/Coulomb/offset friction
    (``friction`` = (fv, fc, fo) per joint) + Gaussian noise of std ``noise`` [Nm] per joint."""
    fv, fc, fo = (np.asarray(x, dtype=float) for x in friction)
    tau = truth.rnea(q, qd, qdd) + fv * qd + fc * np.tanh(qd / coulomb_eps) + fo
    return tau + np.asarray(noise, dtype=float) * np.random.default_rng(seed).standard_normal(tau.shape)

