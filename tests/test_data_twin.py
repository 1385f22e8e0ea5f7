"""The CURA6 twin: determinism, cache, components, signals, set coverage (small twins only)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from benchmark.data import twin
from benchmark.data.splits import SETS, in_set
from benchmark.data.store import DATA_FILE, MANIFEST, load_clips, read_manifest
from identification.cura6 import CURA6_GEAR_RATIO
from identification.robot import Payload


@pytest.fixture(scope="module")
def comp_clips():
    cfg = twin.small_config(n_train=3, n_test=3, train_samples=300, test_samples=(150, 200), keep_components=True)
    return cfg, twin.make_twin(cfg)


def test_same_seed_same_bytes_and_cache_reuse(tmp_path):
    cfg = twin.small_config(n_train=3, n_test=2, train_samples=200, test_samples=(100, 120), seed=5)
    a = twin.load_twin(cfg, cache_dir=tmp_path / "a", progress=False)
    b = twin.load_twin(cfg, cache_dir=tmp_path / "b", progress=False)
    fa, fb = twin.cache_folder(cfg, tmp_path / "a"), twin.cache_folder(cfg, tmp_path / "b")
    assert (fa / DATA_FILE).read_bytes() == (fb / DATA_FILE).read_bytes()
    assert (fa / MANIFEST).read_bytes() == (fb / MANIFEST).read_bytes()
    man = read_manifest(fa)
    assert man["seed"] == 5 and man["version"] == twin.VERSION and man["generator"] == twin.GENERATOR
    assert len(man["config_hash"]) == 16
    # reuse: a second call reads the cache (same arrays), and the cache round-trips exactly
    mtime = (fa / DATA_FILE).stat().st_mtime_ns
    c = twin.load_twin(cfg, cache_dir=tmp_path / "a", progress=False)
    assert (fa / DATA_FILE).stat().st_mtime_ns == mtime
    for x, y, z in zip(a, b, c):
        assert x.meta == z.meta
        for f in ("t", "q", "qd", "current", "tau"):
            np.testing.assert_array_equal(getattr(x, f), getattr(y, f))
            np.testing.assert_array_equal(getattr(x, f), getattr(z, f))
        np.testing.assert_array_equal(x.extra["tau_true"], z.extra["tau_true"])
    loaded, _ = load_clips(fa)
    assert [c.meta.name for c in loaded] == [c.meta.name for c in a]
    # another seed gives other data, and another cache folder
    other = twin.small_config(n_train=3, n_test=2, train_samples=200, test_samples=(100, 120), seed=6)
    assert twin.cache_folder(other, tmp_path) != twin.cache_folder(cfg, tmp_path)
    d = twin.make_twin(other)
    assert not np.array_equal(d[0].tau, a[0].tau)
    assert not list(fa.glob("*.tmp"))  # atomic writes leave no temporary files


def test_torque_equals_components_and_rnea(comp_clips):
    cfg, clips = comp_clips
    plant = twin.true_plant(cfg)
    for c in clips:
        e = c.extra
        total = e["tau_rb"] + e["tau_rotor"] + e["tau_friction"] + e["tau_ripple"]
        np.testing.assert_allclose(e["tau_true"], total, rtol=0, atol=1e-12)
        robot = plant.robot.with_payload(Payload(mass=c.meta.payload_kg, com=tuple(c.meta.extra["payload_com_m"])))
        data = robot.model.createData()
        for k in range(0, len(c), 7):
            ref = pin.rnea(robot.model, data, e["q_true"][k], e["qd_true"][k], e["qdd_true"][k])
            np.testing.assert_allclose(e["tau_rb"][k], ref, atol=1e-9)
        np.testing.assert_allclose(e["tau_rotor"], plant.rotor_inertia * e["qdd_true"], atol=1e-12)
        # friction opposes motion where the arm moves
        moving = np.abs(e["qd_true"]) > 0.05
        assert np.all(e["tau_friction"][moving] * e["qd_true"][moving] > 0)
        # measured torque is the drive gain times the measured current
        np.testing.assert_allclose(c.tau, c.current * plant.robot.drive_gain, atol=1e-12)


def test_true_parameters_off_nominal_but_consistent():
    cfg = twin.TwinConfig()
    plant = twin.true_plant(cfg)
    dev = twin.parameter_deviation(plant)
    assert np.all(np.abs(dev["mass_ratio"] - 1) <= cfg.mass_dev + 1e-12)
    assert np.any(np.abs(dev["mass_ratio"] - 1) > 0.01)
    assert np.all(dev["com_shift_m"] <= math.sqrt(3) * cfg.com_dev + 1e-12)
    from identification.parameters import min_pseudo_inertia_eigs

    assert np.all(min_pseudo_inertia_eigs(plant.robot.params(), 6) > 0)


def test_signals_quantised_within_limits_and_noise(comp_clips):
    cfg, clips = comp_clips
    robot = twin.true_plant(cfg).robot
    q_res = 2 * math.pi / (cfg.encoder_counts * CURA6_GEAR_RATIO)
    i_lsb = 2 * (robot.tau_max / robot.drive_gain) / 2**cfg.adc_bits
    for c in clips:
        assert np.allclose(np.round(c.q / q_res) * q_res, c.q, atol=1e-12)
        assert np.allclose(np.round(c.current / i_lsb) * i_lsb, c.current, atol=1e-12)
        np.testing.assert_allclose(np.diff(c.t), 1 / cfg.rate_hz)
        assert np.all(c.q >= robot.q_min) and np.all(c.q <= robot.q_max)
        assert np.all(np.abs(c.extra["qd_true"]) <= robot.qd_max * c.meta.speed_pct / 100 + 1e-9)
        assert np.all(np.abs(c.extra["tau_true"]) < robot.tau_max)
    err = np.concatenate([c.tau - c.extra["tau_true"] for c in clips])
    std = err.std(axis=0)
    # between the high-current level sigma0/(1+g) and the zero-current level sigma0 (plus quantisation)
    assert np.all(std < twin.NOISE_STD_NM * 1.15) and np.all(std > twin.NOISE_STD_NM / 2 * 0.85)


def test_noise_scale_scales_noise():
    base = twin.small_config(n_train=2, n_test=0, train_samples=300)
    e1 = np.concatenate([c.tau - c.extra["tau_true"] for c in twin.make_twin(base)])
    e3 = np.concatenate([c.tau - c.extra["tau_true"] for c in twin.make_twin(
        twin.small_config(n_train=2, n_test=0, train_samples=300, noise_scale=3.0))])
    ratio = e3[:, :3].std(axis=0) / e1[:, :3].std(axis=0)
    assert np.all((ratio > 2.6) & (ratio < 3.4))


def test_full_config_covers_each_paper_set():
    cfg = twin.TwinConfig()
    metas = {"train": [], "test": []}
    for role, n in (("train", cfg.n_train), ("test", cfg.n_test)):
        for k in range(n):
            _, speed, load, _ = twin.clip_settings(cfg, role, k)
            metas[role].append((speed, load))
            assert 0 < speed <= 70 and 0 <= load <= 4.1
    from benchmark.data.schema import Clip, ClipMeta

    for name in SETS:
        for role in ("train", "test"):
            fake = [Clip(np.zeros(1), np.zeros((1, 6)), np.zeros((1, 6)),
                         ClipMeta("cura6", "x", payload_kg=m, speed_pct=s, role=role)) for s, m in metas[role]]
            assert sum(in_set(c, name) for c in fake) >= 15, (name, role)


def test_profile_is_smooth_and_reaches_target():
    t = np.linspace(0, 5, 50001)
    s, sd, sdd, T = twin._profile(t, 0.8, 3.0)
    assert abs(s[-1] - 1) < 1e-12 and abs(sd[-1]) < 1e-12 and sd.max() <= 0.8 + 1e-12
    assert np.abs(sdd).max() <= 3.0 + 1e-9
    dt = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(s, dt), sd, atol=1e-3)
    np.testing.assert_allclose(np.gradient(sd, dt), sdd, atol=5e-3)


def test_every_twin_field_has_a_doc_and_a_resolvable_type():
    """The ``twin.overrides`` model reads each field's type and ``metadata["doc"]`` (no source text): every field
    the overrides may set has both."""
    import dataclasses
    import typing

    hints = typing.get_type_hints(twin.TwinConfig)
    for f in dataclasses.fields(twin.TwinConfig):
        assert f.name in hints
        if f.name != "seed":
            assert f.metadata.get("doc"), f.name
    assert twin.TwinConfig().key() == twin.TwinConfig(**{f.name: f.default for f in
                                                          dataclasses.fields(twin.TwinConfig)}).key()
