"""Command line and figures of the excitation design (``python -m benchmark excitation``): the optimisation itself
lives in :mod:`identification.excitation`, which knows nothing of plotting or argument parsing."""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from identification.excitation import (
    CRITERIA,
    DEFAULT_PERIOD_S,
    SCALINGS,
    ExcitationResult,
    FourierTrajectory,
    optimise_excitation,
)
from identification.robot import RobotModel


def plot_result(res: ExcitationResult, path: str | os.PathLike | None = None, robot: RobotModel | None = None):
    """The optimised trajectory with its condition number in the title."""
    return plot_trajectory(res.trajectory, title=(
        f"{res.robot}: {res.trajectory.harmonics} harmonics, criterion {res.criterion}, "
        f"cond(W_b) = {res.cond:.3g} (random feasible median "
        f"{np.median(res.random_conds) if res.random_conds else float('nan'):.3g})"), path=path, robot=robot)


def plot_trajectory(traj: FourierTrajectory, title: str = "", path: str | os.PathLike | None = None,
                    robot: RobotModel | None = None,
                    n_points: int = 1000):
    """Matplotlib (Agg) figure of q [rad], qd [rad/s], qdd [rad/s^2] over one period; saved if ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.linspace(0.0, traj.period_s, n_points)
    sig = traj.sample(t)
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    labels = ("q [rad]", "qd [rad/s]", "qdd [rad/s^2]")
    lims = (None, None, None) if robot is None else (None, robot.qd_max, robot.qdd_max)
    for ax, x, lab, lim in zip(axes, sig, labels, lims):
        for j in range(traj.n):
            (line,) = ax.plot(t, x[:, j], label=f"joint {j + 1}")
            if lim is not None:
                ax.axhline(lim[j], color=line.get_color(), ls=":", lw=0.8)
                ax.axhline(-lim[j], color=line.get_color(), ls=":", lw=0.8)
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].legend(ncol=min(traj.n, 6), fontsize=8, loc="upper right")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=120)
    return fig


def format_table(res: ExcitationResult) -> str:
    """Per-start results beside the random feasible trajectories of the same size."""
    lines = [f"{'start':>5} {'initial cond':>13} {'optimised':>10} {'iters':>6} {'time [s]':>9}  {'status':<26}"
             f"| {'random feasible cond':>20}"]
    rows = max(len(res.starts), len(res.random_conds))
    for i in range(rows):
        left = " " * 74
        if i < len(res.starts):
            s = res.starts[i]
            left = (f"{s.start:>5} {s.initial_cond:>13.3g} {s.cond:>10.4g} {s.iterations:>6} {s.time_s:>9.1f}  "
                    f"{s.status[:26]:<26}")
        right = f"{res.random_conds[i]:>20.4g}" if i < len(res.random_conds) else ""
        lines.append(f"{left}| {right}")
    lim = res.limits_dense
    lines += [
        f"best: cond(W_b) = {res.cond:.4g} on the {res.n_grid}-point grid, {res.cond_dense:.4g} on the "
        f"{lim['n_points']}-point grid, unit-column cond {res.cond_unit:.4g}, -logdet {res.logdet:.4g}; "
        f"random feasible median {np.median(res.random_conds) if res.random_conds else float('nan'):.4g}",
        f"limits on the {lim['n_points']}-point grid (1.0 = at the limit): position {lim['position']:.4f}, "
        f"velocity {lim['velocity']:.4f}, acceleration {lim['acceleration']:.4f} -> "
        f"{'all within limits' if lim['ok'] else 'LIMIT VIOLATED'}",
    ]
    return "\n".join(lines)


def cli_main(argv: Sequence[str] | None = None) -> int:
    """``python -m benchmark excitation [options]``: optimise, print per-start progress and the table, save."""
    from benchmark.logs import configure_logging

    configure_logging()
    p = argparse.ArgumentParser(prog="python -m benchmark excitation", description=__doc__.split("\n")[0])
    p.add_argument("--robot", default="cura6", help="'cura6' or a URDF path")
    p.add_argument("--harmonics", type=int, default=5)
    p.add_argument("--period", type=float, default=DEFAULT_PERIOD_S, help="period T [s] (base frequency 1/T)")
    p.add_argument("--grid", type=int, default=None, help="grid points per period (default 40 x harmonics)")
    p.add_argument("--starts", type=int, default=3)
    p.add_argument("--random", type=int, default=None, help="random feasible trajectories to compare (default starts)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--criterion", choices=CRITERIA, default="cond")
    p.add_argument("--scaling", choices=SCALINGS, default="none")
    p.add_argument("--friction", default="", help="friction columns, e.g. fv,fc")
    p.add_argument("--rest", action="store_true", help="start and end at rest")
    p.add_argument("--max-iter", type=int, default=300)
    p.add_argument("--time-limit", type=float, default=60.0, help="IPOPT wall-time limit per start [s]")
    p.add_argument("--out", default="reports/out/excitation.json", help="JSON result (a .png figure beside it)")
    args = p.parse_args(list(argv) if argv is not None else None)
    if args.robot == "cura6":
        from identification.cura6 import cura6

        robot = cura6()
    else:
        from identification.urdf import from_urdf

        robot = from_urdf(args.robot)
    friction = tuple(k for k in args.friction.split(",") if k)
    res = optimise_excitation(robot, args.harmonics, args.period, args.grid, args.starts, args.seed,
                              args.criterion, args.scaling, friction, args.rest, args.max_iter, args.time_limit,
                              args.random)
    print(format_table(res))
    out = res.save(args.out)
    fig_path = out.with_suffix(".png")
    plot_result(res, fig_path, robot=robot)
    print(f"saved {out} and {fig_path}")
    return 0 if res.limits_dense["ok"] else 1
