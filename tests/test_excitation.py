"""Fourier excitation trajectories: derivatives, periodicity, rest, limits between grid points, IPOPT optimisation."""

from __future__ import annotations

import json
import math

import matplotlib.figure
import numpy as np
import pytest

from benchmark.excitation_cli import cli_main, plot_result
from identification.base import base_parameters
from identification.cura6 import cura6
from identification.excitation import (
    ExcitationResult,
    FourierTrajectory,
    _criterion_function,
    condition_number,
    grid_margin,
    limit_check,
    optimise_excitation,
    random_feasible_trajectory,
    stacked_base_regressor,
)

H, N_GRID = 2, 60  # a small problem for the tests (the full size is 5 harmonics, 200 points)


@pytest.fixture(scope="module")
def robot():
    return cura6()


@pytest.fixture(scope="module")
def base(robot):
    return base_parameters(robot)


@pytest.fixture(scope="module")
def result(robot, base) -> ExcitationResult:
    """One small optimisation shared by the tests below: start and end at rest, cond criterion."""
    return optimise_excitation(robot, harmonics=H, n_grid=N_GRID, starts=2, seed=3, criterion="cond", rest=True,
                               max_iter=40, n_random=8, base=base)


def random_traj(rng, n=6, h=4, period=7.0):
    return FourierTrajectory(rng.normal(size=n), rng.normal(size=(n, h)), rng.normal(size=(n, h)), period)


def test_derivatives_match_finite_differences(rng):
    traj = random_traj(rng)
    t = rng.uniform(0, 20, 50)
    dt = 1e-5
    qp, qdp, _ = traj.sample(t + dt)
    qm, qdm, _ = traj.sample(t - dt)
    _, qd, qdd = traj.sample(t)
    np.testing.assert_allclose((qp - qm) / (2 * dt), qd, rtol=0, atol=1e-6 * np.abs(qd).max())
    np.testing.assert_allclose((qdp - qdm) / (2 * dt), qdd, rtol=0, atol=1e-6 * np.abs(qdd).max())


def test_periodic_and_vector_round_trip(rng):
    traj = random_traj(rng)
    t = rng.uniform(0, 7, 30)
    for x, y in zip(traj.sample(t), traj.sample(t + 3 * traj.period_s)):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-9)
    back = FourierTrajectory.from_vector(traj.to_vector(), traj.n, traj.harmonics, traj.period_s)
    for x, y in zip(traj.sample(t), back.sample(t)):
        np.testing.assert_array_equal(x, y)
    # the position offset is the mean position over a period
    q = traj.sample(traj.grid(400))[0]
    np.testing.assert_allclose(q.mean(axis=0), traj.q0, atol=1e-12)


@pytest.mark.parametrize("rest", [False, True])
def test_random_feasible_trajectory_within_limits_on_dense_grid(robot, rest):
    rng = np.random.default_rng(7)
    for _ in range(5):
        traj = random_feasible_trajectory(robot, H, n_grid=N_GRID, rng=rng, rest=rest)
        dense = limit_check(robot, traj, 10 * N_GRID)
        assert dense["ok"], dense
        # scaled to touch a limit on the grid (shrunk by the between-grid margin)
        coarse = limit_check(robot, traj, N_GRID)
        use = max(coarse["position"], coarse["velocity"], coarse["acceleration"])
        assert use == pytest.approx(1 - grid_margin(H, N_GRID), abs=1e-9)
        _, qd0, qdd0 = traj.sample(np.array([0.0, traj.period_s]))
        if rest:
            np.testing.assert_allclose(qd0, 0, atol=1e-12)
            np.testing.assert_allclose(qdd0, 0, atol=1e-12)
        else:
            assert np.abs(qd0).max() > 1e-3


def test_grid_margin_bounds_the_overshoot_between_grid_points(rng):
    """Bernstein bound: max over t <= max over the grid + eps * max|f - c| (here c = 0 for the velocity)."""
    eps = grid_margin(H, N_GRID)
    for _ in range(20):
        traj = random_traj(rng, h=H, period=10.0)
        qd_grid = np.abs(traj.sample(traj.grid(N_GRID))[1]).max(axis=0)
        qd_true = np.abs(traj.sample(traj.grid(100 * N_GRID))[1]).max(axis=0)
        assert np.all(qd_true <= qd_grid / (1 - eps) + 1e-12)
    with pytest.raises(ValueError, match="too coarse"):
        grid_margin(5, 10)


def test_cond_surrogate_bounds_log_cond(rng):
    r = 8
    for _ in range(5):
        w = rng.normal(size=(40, r)) @ np.diag(np.logspace(0, 2, r))
        m = w.T @ w
        log_cond = math.log(condition_number(w))
        f = float(_criterion_function(r, "cond", "none", rows=40)(m))
        assert log_cond - 1e-9 <= f <= log_cond + math.log(r) / 8 + 1e-9
        g = float(_criterion_function(r, "logdet", "none", rows=40)(m))
        assert g == pytest.approx(-np.linalg.slogdet(m / 40)[1] / r, rel=1e-9)


def test_optimised_trajectory_within_limits_at_rest_and_better_than_random(robot, base, result):
    lim = limit_check(robot, result.trajectory, 10 * N_GRID)
    assert lim["ok"], lim
    assert result.limits_dense == lim
    _, qd, qdd = result.sample(np.array([0.0, result.period_s]))
    np.testing.assert_allclose(qd, 0, atol=1e-7)
    np.testing.assert_allclose(qdd, 0, atol=1e-6)
    # cond recomputed independently from the numeric regressor on the grid
    w = stacked_base_regressor(robot, result.trajectory, base, n_points=N_GRID)
    assert w.shape == (6 * N_GRID, base.rank)
    assert condition_number(w) == pytest.approx(result.cond, rel=1e-9)
    assert len(result.random_conds) == 8
    assert result.cond < min(result.random_conds)
    assert all(s.cond < s.initial_cond for s in result.starts)
    assert result.cond == min(s.cond for s in result.starts if s.feasible)


def test_logdet_criterion_improves_information(robot, base):
    res = optimise_excitation(robot, harmonics=H, n_grid=N_GRID, starts=1, seed=5, criterion="logdet",
                              max_iter=25, n_random=5, base=base)
    assert limit_check(robot, res.trajectory, 10 * N_GRID)["ok"]
    rng = np.random.default_rng(11)
    rand = []
    for _ in range(5):
        w = stacked_base_regressor(robot, random_feasible_trajectory(robot, H, n_grid=N_GRID, rng=rng), base,
                                   n_points=N_GRID)
        rand.append(-np.linalg.slogdet(w.T @ w / w.shape[0])[1] / w.shape[1])
    assert res.logdet < min(rand)


def test_json_round_trip_and_plot(result, robot, tmp_path):
    path = result.save(tmp_path / "sub" / "exc.json")
    assert [p.name for p in path.parent.iterdir()] == ["exc.json"]  # no temp file left behind
    loaded = ExcitationResult.load(path)
    assert loaded.cond == result.cond and loaded.starts == result.starts
    np.testing.assert_array_equal(loaded.trajectory.to_vector(), result.trajectory.to_vector())
    assert json.loads(path.read_text())["criterion"] == "cond"
    fig = plot_result(result, tmp_path / "exc.png", robot=robot)
    assert isinstance(fig, matplotlib.figure.Figure) and len(fig.axes) == 3
    assert f"{result.cond:.3g}" in fig._suptitle.get_text()
    assert (tmp_path / "exc.png").stat().st_size > 1000


def test_cli_runs_and_prints_table(tmp_path, capsys):
    out = tmp_path / "cli.json"
    rc = cli_main(["--harmonics", "1", "--grid", "40", "--starts", "1", "--random", "2", "--max-iter", "10",
                   "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "start 1/1" in text and "random feasible cond" in text and "all within limits" in text
    assert out.is_file() and out.with_suffix(".png").is_file()


def test_bad_arguments_raise(robot):
    with pytest.raises(ValueError, match="criterion"):
        optimise_excitation(robot, criterion="e-optimal")
    with pytest.raises(ValueError, match="scaling"):
        condition_number(np.eye(3), scaling="max")
