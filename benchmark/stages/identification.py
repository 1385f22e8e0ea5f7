"""Excitation design and the identification stage (the dataset plugin supplies its identification runs)."""

from __future__ import annotations

import numpy as np

from benchmark import metrics as metrics_mod
from benchmark.data.store import config_hash
from identification.identify import relative_error_pct

#: the identification variants every identification stage reports: (label, method, friction)
VARIANTS = (("OLS + viscous/Coulomb", "ols", "viscous_coulomb"), ("WLS + viscous/Coulomb", "wls", "viscous_coulomb"),
            ("LMI + viscous/Coulomb", "lmi", "viscous_coulomb"), ("LMI + cubic", "lmi", "cubic"),
            ("LMI + Stribeck", "lmi", "stribeck"))


def identify_variant(robot, run, method: str, friction: str, test_sets: dict) -> tuple[dict, dict]:
    """Identify on the prepared run ``run`` and validate on ``test_sets`` (``{split: [Prepared]}``).

    Returns ``(entry, validation)``: the model's summary (residuals, condition number, masses, per-split errors) and
    its pooled validation errors (RMSE, relative RMSE per joint, relative Frobenius error)."""
    from identification.identify import identify

    model = identify(robot, run.q, run.qd, run.qdd, run.tau, method=method, friction=friction)
    entry = {"method": method, "friction": friction, "train_rms": model.residual_rms.tolist(),
             "cond": float(model.info.get("cond_base_regressor", np.nan)), "splits": {}}
    if model.theta is not None:
        entry["min_pseudo_inertia_eig"] = model.min_pseudo_inertia_eigs().tolist()
        entry["masses_kg"] = model.standard_params()[::10][: robot.n].tolist()
    all_err, all_tau = [], []
    for name, preps in test_sets.items():
        pred = np.concatenate([model.predict(p.q, p.qd, p.qdd) for p in preps])
        tau = np.concatenate([p.tau for p in preps])
        m = metrics_mod.compute(pred, tau)
        entry["splits"][name] = {"pct_max": m.pct_max, "pct_rms": m.pct_rms, "mae": m.mae,
                                 "rel_pct": relative_error_pct(pred, tau)}
        all_err.append(pred - tau)
        all_tau.append(tau)
    err, tau = np.concatenate(all_err), np.concatenate(all_tau)
    rmse = np.sqrt(np.mean(err**2, axis=0))
    validation = {"rmse": rmse.tolist(), "rel_rmse_pct": (100 * rmse / np.sqrt(np.mean(tau**2, axis=0))).tolist(),
                  "rel_pct": relative_error_pct(err + tau, tau)}
    return entry, validation


def format_identification(models: dict, n_joints: int) -> list[str]:
    """Text lines of the identification table (any joint count)."""
    lines = [f"{'model':<24} {'split':<22} " + " ".join(f"{'J' + str(j + 1) + ' %max':>9}" for j in range(n_joints))
             + f" {'rel %':>7}"]
    for label, e in models.items():
        for name, s in e["splits"].items():
            lines.append(f"{label:<24} {name:<22} " + " ".join(f"{x:9.1f}" for x in s["pct_max"])
                         + f" {s['rel_pct']:7.1f}")
    lines.append("")
    for label, e in models.items():
        extra = ""
        if "masses_kg" in e:
            extra = (f"; link masses [kg] {' '.join(f'{x:.2f}' for x in e['masses_kg'])}; "
                     f"min pseudo-inertia eig {min(e['min_pseudo_inertia_eig']):.2e}")
        lines.append(f"{label}: cond(W_b) {e['cond']:.3g}, train residual RMS [Nm] "
                     + " ".join(f"{x:.2f}" for x in e["train_rms"]) + extra)
    return lines


def excitation_stage(runner) -> dict:
    """Optimise a Fourier excitation for the nominal model (CasADi + IPOPT); cached by its settings and code."""
    from benchmark.cache import load_checked, save_checked
    from identification.excitation import ExcitationResult, optimise_excitation

    ex = runner.cfg["excitation"]
    robot = runner.robot
    key = {"ex": ex, "robot": robot.name, "code": runner.code_version(("identification",))}
    path = runner.out / "excitation" / f"excitation-{config_hash(key)}.json"
    res = None
    if runner.resume:
        d = load_checked(path, key, runner.log)
        if d is not None:
            res = ExcitationResult.from_dict(d)
            runner.log(f"excitation: cached {path.name}")
    if res is None:
        res = optimise_excitation(robot, harmonics=ex["harmonics"], period_s=ex["period_s"], n_grid=ex["n_grid"],
                                  starts=ex["starts"], seed=ex["seed"], criterion=ex["criterion"],
                                  max_iter=ex["max_iter"], time_limit_s=ex["time_limit_s"],
                                  n_random=ex["n_random"], rest=True, progress=runner.log)
        save_checked(path, key, res.to_dict())
    runner.excitation = res
    t = np.linspace(0.0, res.period_s, 400)
    q, qd, qdd = res.sample(t)
    d = res.to_dict()
    return {"t": t.tolist(), "q": q.tolist(), "qd": qd.tolist(), "qdd": qdd.tolist(), "cond": float(d["cond"]),
            "cond_random": [float(c) for c in d.get("random_conds", [])], "cond_dense": float(d["cond_dense"]),
            "limits_dense": d.get("limits_dense"), "harmonics": ex["harmonics"],
            "criterion": ex["criterion"], "file": str(path.relative_to(runner.out))}


def identification_stage(runner) -> dict:
    """The dataset plugin's identification on its identification runs, validated on its validation runs."""
    return runner.dataset.identification(runner)
