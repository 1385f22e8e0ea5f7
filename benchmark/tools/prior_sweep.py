"""The prior-weight sweep behind :data:`identification.lmi.DEFAULT_REGULARIZATION` (a tool, not the library).

``python -m benchmark.tools.prior_sweep`` prints the held-out error of the LMI identification of simulated CURA6
runs against the prior weight ``lambda`` for seed 0 (about 2 s on 2 cores); ``docs/identification.md`` holds the
measured tables (seeds 0-4) and what they say.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from identification.cura6 import cura6
from identification.excitation import random_feasible_trajectory
from identification.identify import identify
from identification.model import relative_error_pct
from identification.parameters import N_INERTIAL
from identification.regressor import DEFAULT_COULOMB_EPS
from identification.simulate import SWEEP_FRICTION, perturbed_robot, simulate_run

SWEEP_LAMBDAS = (0.0, 1e-2, 1e-1, 1.0, 10.0, 100.0, 1e3, 1e4, 1e5)


def prior_weight_sweep(lambdas: Sequence[float] = SWEEP_LAMBDAS, *, fill: float = 1.0, periods: float = 2.0,
                       rate_hz: float = 100.0, n_test: int = 3, seed: int = 0, bounds=None,
                       friction: str = "viscous_coulomb") -> list[dict]:
    """Held-out error of the LMI identification of CURA6 against its prior weight ``lambda`` (``regularization``).

    A simulated run: the truth is :func:`perturbed_robot` of the nominal :func:`identification.cura6.cura6`, torque
    by :func:`simulate_run` (noise :data:`SWEEP_NOISE`). Training: ``periods`` periods of a random feasible 5-harmonic
    Fourier trajectory (10 s period, ``rate_hz``) scaled to ``fill`` of the largest amplitude the limits allow
    (``fill < 1``: weak excitation). Held out: ``n_test`` other random trajectories at full amplitude, one period
    each. The prior is the nominal CURA6 (never the truth). Per ``lambda``: train and held-out relative error
    :func:`relative_error_pct` [%], held-out RMSE per joint [Nm], the noise floor (the same error of the noise-free
    truth) [%], the largest link-mass error [%] and COM error [m] against the truth, and the solve time [s].

    The measured table (seeds 0-4) and the choice of :data:`identification.lmi.DEFAULT_REGULARIZATION` it
    supports are in ``docs/identification.md``; ``python -m benchmark.tools.prior_sweep`` prints seed 0.
    """
    nominal = cura6()
    truth = perturbed_robot(nominal, seed)
    rng = np.random.default_rng([seed, 11])

    def run(fill_: float, n_periods: float, k: int) -> tuple[np.ndarray, ...]:
        traj = random_feasible_trajectory(nominal, harmonics=5, rng=rng, fill=fill_)
        t = np.arange(int(n_periods * traj.period_s * rate_hz)) / rate_hz
        q, qd, qdd = traj.sample(t)
        return q, qd, qdd, simulate_run(truth, q, qd, qdd, seed=seed * 100 + k)

    train = run(fill, periods, 0)
    tests = [run(1.0, 1.0, k + 1) for k in range(n_test)]
    q_t, qd_t, qdd_t, tau_t = (np.concatenate([t[i] for t in tests]) for i in range(4))
    fv, fc, fo = (np.asarray(x, dtype=float) for x in SWEEP_FRICTION)
    clean = truth.rnea(q_t, qd_t, qdd_t) + fv * qd_t + fc * np.tanh(qd_t / DEFAULT_COULOMB_EPS) + fo
    floor = relative_error_pct(clean, tau_t)
    m_true = truth.params()[::N_INERTIAL]
    c_true = np.array([np.asarray(truth.model.inertias[j].lever) for j in range(1, truth.n + 1)])
    out = []
    for lam in lambdas:
        t0 = time.perf_counter()
        model = identify(nominal, *train, method="lmi", friction=friction, regularization=float(lam), bounds=bounds)
        elapsed = time.perf_counter() - t0
        theta = model.standard_params()
        m = theta[::N_INERTIAL]
        c = theta.reshape(-1, N_INERTIAL)[:, 1:4] / m[:, None]
        pred = model.predict(q_t, qd_t, qdd_t)
        out.append(dict(regularization=float(lam), train_rel_err_pct=model.relative_error(*train),
                        test_rel_err_pct=relative_error_pct(pred, tau_t), noise_floor_pct=floor,
                        test_rmse=np.sqrt(np.mean((pred - tau_t) ** 2, axis=0)).tolist(),
                        max_mass_err_pct=float(100 * np.max(np.abs(m / m_true - 1))),
                        max_com_err_m=float(np.max(np.linalg.norm(c - c_true, axis=1))), fit_s=elapsed))
    return out


def format_sweep(rows: Sequence[dict]) -> str:
    """The rows of :func:`prior_weight_sweep` as a text table."""
    lines = [f"{'lambda':>8} {'train %':>8} {'test %':>8} {'floor %':>8} {'mass err %':>10} {'COM err m':>9}"]
    for r in rows:
        lines.append(f"{r['regularization']:8.0e} {r['train_rel_err_pct']:8.3f} {r['test_rel_err_pct']:8.3f} "
                     f"{r['noise_floor_pct']:8.3f} {r['max_mass_err_pct']:10.1f} {r['max_com_err_m']:9.3f}")
    return "\n".join(lines)


if __name__ == "__main__":  # python -m benchmark.tools.prior_sweep
    for fill_ in (1.0, 0.3):
        print(f"fill = {fill_} (training excitation amplitude; held out at full amplitude)")
        print(format_sweep(prior_weight_sweep(fill=fill_)))

