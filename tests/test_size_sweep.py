"""The training-size sweep: nested subsets, the same validation and test clips at every size, sizes refused up
front, the twin's extra clips leave every other clip byte-identical, and the crossover rule on known curves."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from benchmark import config, size_sweep
from benchmark.data.splits import SETS, in_set, paper_splits
from benchmark.data.twin import make_twin, small_config
from benchmark.errors import ConfigError


class _Meta:
    def __init__(self, name: str) -> None:
        self.name = name


class _Clip:
    def __init__(self, name: str) -> None:
        self.meta = _Meta(name)


class _Split:
    def __init__(self, n_own: int, n_extra: int) -> None:
        self.name = "s"
        self.train = [_Clip(f"own{i}") for i in range(n_own)]
        self.extra_train = [_Clip(f"extra{i}") for i in range(n_extra)]


def test_spread_order_is_a_permutation_whose_prefixes_spread():
    for n in (1, 2, 5, 12, 31):
        order = size_sweep.spread_order(n)
        assert sorted(order) == list(range(n))
        assert order[0] == (n - 1) // 2  # the middle clip first
    order = size_sweep.spread_order(12)
    assert set(order[:3]) == {5, 0, 11}  # then the two ends: the range is spanned from three clips on


def test_training_clips_are_nested_and_the_own_size_is_the_split_itself():
    sp = _Split(12, 20)
    sizes = [1, 2, 3, 6, 12, 20, 32]
    sets = [[c.meta.name for c in size_sweep.training_clips(sp, n)] for n in sizes]
    for small, big in zip(sets, sets[1:]):
        assert set(small) < set(big)
    for n, names in zip(sizes, sets):
        assert len(names) == n
    assert sets[4] == [c.meta.name for c in sp.train]  # the main tables' training clips, in their order
    assert all(n.startswith("own") for n in sets[4]) and sets[5][12:] == [f"extra{i}" for i in range(8)]
    with pytest.raises(ValueError, match="33 training clips asked for"):
        size_sweep.training_clips(sp, 33)


def test_resolve_sizes_counts_fractions_and_refusals():
    assert size_sweep.resolve_sizes([0.25, 0.5, 12], 12) == [3, 6, 12]
    with pytest.raises(ConfigError, match="size_sweep.sizes.*below the smallest trainable size"):
        size_sweep.resolve_sizes([0.01, 2], 12, where="split x")
    with pytest.raises(ConfigError, match="size_sweep.sizes.*strictly increasing"):
        size_sweep.resolve_sizes([0.5, 6], 12, where="split x")  # 0.5 of 12 is 6 clips: not below 6
    with pytest.raises(ConfigError, match="size_sweep.sizes.*has 14 training clips.*20 asked for"):
        size_sweep.resolve_sizes([1, 20], 12, available=14, where="split x")


@pytest.mark.parametrize("override, words", [
    ('size_sweep.sizes=[4, 2]', "size_sweep.sizes"),
    ('size_sweep.sizes=[1.5, 3]', "size_sweep.sizes"),
    ('size_sweep.predictors={"inverse_dynamics": ["persistence"]}', "size_sweep.predictors.inverse_dynamics"),
    ('size_sweep.predictors={"nowhere": ["arx"]}', "size_sweep"),
])
def test_bad_sweep_config_is_refused_naming_the_key(override, words):
    with pytest.raises(ConfigError, match=words.replace(".", r"\.")):
        config.load("quick", None, [override])


def test_twin_extra_clips_leave_test_clips_byte_identical_and_fit_the_set():
    """More training clips drawn from the twin never change a test clip (each clip is its own seeded draw), and the
    sweep's extra clips belong to the set, outside the split's training, validation and test clips."""
    from benchmark.datasets.twin import TwinDataset

    small = small_config(n_train=12, n_test=6, train_samples=200, test_samples=(120, 140))
    bigger = small_config(n_train=30, n_test=6, train_samples=200, test_samples=(120, 140))
    a, b = make_twin(small), make_twin(bigger)
    test_a = [c for c in a if c.meta.role == "test"]
    test_b = [c for c in b if c.meta.role == "test"]
    assert [c.meta.name for c in test_a] == [c.meta.name for c in test_b]
    for x, y in zip(test_a, test_b):
        for f in ("t", "q", "qd", "current", "tau"):
            assert np.asarray(getattr(x, f)).tobytes() == np.asarray(getattr(y, f)).tobytes()
    train_a = [c for c in a if c.meta.role == "train"]
    for x, y in zip(train_a, b):
        assert x.meta.name == y.meta.name and x.q.tobytes() == y.q.tobytes()

    name = "multi_speed_low_load"
    split = paper_splits(a, n_train=3, n_test=2, by="clip")[name]
    ds = TwinDataset()
    ds._clips, ds._tc = a, small
    extra = ds.extra_training_clips({}, split, 6)
    assert len(extra) == 6
    taken = set(split.picked_train) | {c.meta.name for c in split.val} | {c.meta.name for c in split.test}
    assert all(in_set(c, name) and c.meta.role == "train" and c.meta.name not in taken for c in extra)
    assert len({c.meta.name for c in extra}) == 6
    assert SETS[name].max_speed_pct >= max(c.meta.speed_pct for c in extra)


def _curve(rows):
    cols = ["split", "task", "predictor", "family", "train_clips", "train_samples", "sum_mae", "spread", "n_seeds",
            "status"]
    return pd.DataFrame([dict(zip(cols, r)) for r in rows])


def test_crossover_needs_a_margin_beyond_both_spreads_of_at_least_1_percent_and_two_seeds():
    rows = [("s", "t", "cls", "classical", n, 100.0 * n, 5.0, 0.1, 2, "ok") for n in (1, 2, 4, 8)]
    rows += [("s", "t", "net", "network", 1, 100.0, 9.0, 0.2, 2, "ok"),
             ("s", "t", "net", "network", 2, 200.0, 4.8, 0.2, 2, "ok"),  # below, but within the spreads
             ("s", "t", "net", "network", 4, 400.0, 4.5, 0.2, 2, "ok"),  # beyond: 4.7 < 4.9
             ("s", "t", "net", "network", 8, 800.0, 4.0, 0.2, 2, "ok")]
    rows += [("s", "t", "thin", "semi_parametric", n, 100.0 * n, 4.98, 0.0, 2, "ok") for n in (1, 2)]  # 0.4 %
    rows += [("s", "t", "one_seed", "structured_network", n, 100.0 * n, 1.0, 0.0, 1, "ok") for n in (1, 2)]
    rows += [("s", "t", "flagged", "network", 1, 100.0, 1.0, 0.0, 2, "not_converged")]
    got = {c["predictor"]: c for c in size_sweep.crossovers(_curve(rows))}
    assert got["net"]["train_clips"] == 4 and "from 4 training clips" in got["net"]["text"]
    assert got["one_seed"]["train_clips"] is None  # one seed: no claim
    assert got["thin"]["train_clips"] is None  # beyond a zero spread, but by less than 1 %: a tie
    assert got["flagged"]["train_clips"] is None  # not converged: never ranked
    assert "cls" not in got  # the reference family has no crossover
    assert "up to 200 training samples" in got["one_seed"]["text"]
    assert "1 seed per size, a claim needs 2" in got["one_seed"]["text"]  # said why, with where it would cross
    assert "beats cls from 1 training clip (1.00" in got["one_seed"]["text"]
    assert "does not beat the best classical model" in got["thin"]["text"]  # two seeds and no margin: no hint


def test_a_run_with_the_sweep_scores_every_size_on_the_same_test_samples(tmp_path, monkeypatch):
    """End to end on a tiny twin run: every size is scored on the same test windows, training grows with the size
    (past the split's own clips: the twin's extra ones), the main tables hold only the main units, and the curves,
    crossovers and their files are written."""
    import json

    import reports.build
    from benchmark.experiment import Runner
    from tests.test_run_integrity import tiny_cfg

    monkeypatch.setattr(reports.build, "build", lambda out: out / "benchmark.pdf")
    cfg = tiny_cfg("size_sweep.enabled=true", 'size_sweep.split="low_speed_multi_load"', "size_sweep.sizes=[1, 2, 6]",
                   'size_sweep.predictors={"forecast": ["persistence", "arx_inc"], "inverse_dynamics": ["arx"]}',
                   "size_sweep.seeds=[0, 1]")
    Runner(cfg, tmp_path, executor="serial").run()
    res = json.loads((tmp_path / "results.json").read_text())
    sweep = [r for r in res["records"] if r["group"] == size_sweep.GROUP]
    assert {r["train_clips"] for r in sweep} == {1, 2, 6}
    assert all(r["task"] == "forecast" for r in sweep)  # inverse dynamics is not a task of this run
    assert len({r["n_test"] for r in sweep + [r for r in res["records"] if r["group"] == "main"]}) == 1
    by_size = {n: {r["n_train"] for r in sweep if r["train_clips"] == n} for n in (1, 2, 6)}
    assert all(len(v) == 1 for v in by_size.values())
    assert by_size[1].pop() < by_size[2].pop() < by_size[6].pop()
    agg = [(a["predictor"], a["n_seeds"]) for a in res["aggregate"] if a["task"] == "forecast"]
    assert ("arx_inc", 1) in agg and len(agg) == len(set(agg))  # the sweep's seeds and sizes stay out
    rows = res["size_sweep"]["rows"]
    assert {(r["predictor"], r["train_clips"]) for r in rows} == {(p, n) for p in ("persistence", "arx_inc")
                                                                   for n in (1, 2, 6)}
    assert all(r["n_seeds"] == 2 for r in rows)
    assert (tmp_path / "tables" / "size_sweep.csv").is_file()
    assert "Crossovers" in (tmp_path / "tables" / "size_sweep.md").read_text()


def test_size_verdict_names_the_winner_per_size_the_crossovers_and_checks_the_paper_claim():
    from reports.headline import size_verdicts

    def row(p, fam, n, v):
        return {"split": "s", "task": "inverse_dynamics", "predictor": p, "family": fam, "train_clips": n,
                "train_samples": 100.0 * n, "sum_mae": v, "spread": 0.1, "status": "ok"}

    entry = {"rows": [row("cubic_friction", "classical", 1, 5.0), row("cubic_friction", "classical", 8, 4.0),
                      row("cnn_tcn", "network", 1, 9.0), row("cnn_tcn", "network", 8, 3.0),
                      row("mc_lstm", "network", 1, 8.0), row("mc_lstm", "network", 8, 3.5)],
             "crossovers": [{"split": "s", "task": "inverse_dynamics", "predictor": "cnn_tcn", "train_clips": 8,
                             "up_to_samples": 800.0},
                            {"split": "s", "task": "inverse_dynamics", "predictor": "mc_lstm", "train_clips": None,
                             "up_to_samples": 800.0}]}
    (line,) = size_verdicts(entry)
    assert "at 1 clip (100 samples) classical wins (cubic_friction 5.00" in line
    assert "at 8 clips (800 samples) network wins (cnn_tcn 3.00" in line
    assert "cnn_tcn from 8 clips" in line and "not up to 800 samples: mc_lstm" in line
    assert "best network / the best model): 1 / 1 of 2 sizes" in line
