"""The one moving/resting definition (benchmark.data.motion) against the twin's noise-free velocity."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.data import twin
from benchmark.data.motion import K_SIGMA, moving_mask, moving_thresholds, velocity_noise_std
from benchmark.data.windows import make_windows

#: resting truth: every joint's noise-free speed below this [rad/s] (the twin's rests are exactly 0)
TRUE_REST_QD = 1e-6


def twin_clips(noise_scale: float = 1.0) -> list:
    """A small generated twin whose clips carry the noise-free velocity ``extra['qd_true']``."""
    cfg = twin.small_config(n_train=8, n_test=8, train_samples=600, test_samples=(300, 400), keep_components=True,
                            noise_scale=noise_scale)
    return twin.make_twin(cfg)


def rates(clips, mask_of) -> tuple[float, float]:
    """(share of truly resting samples called resting, share of truly moving samples called moving)."""
    rest_ok, move_ok = [], []
    for c in clips:
        moving = mask_of(c)
        rest = np.abs(c.extra["qd_true"]).max(axis=1) < TRUE_REST_QD
        rest_ok.append(~moving[rest])
        move_ok.append(moving[~rest])
    return float(np.concatenate(rest_ok).mean()), float(np.concatenate(move_ok).mean())


@pytest.mark.parametrize("noise_scale", [1.0, 3.0])
def test_twin_rest_and_motion_classified_right(noise_scale: float) -> None:
    clips = twin_clips(noise_scale)
    rest_ok, move_ok = rates(clips, lambda c: moving_mask(c.qd))
    assert rest_ok >= 0.95, f"only {rest_ok:.1%} of truly resting samples called resting"
    assert move_ok >= 0.95, f"only {move_ok:.1%} of truly moving samples called moving"


def test_former_fixed_threshold_was_below_the_noise() -> None:
    """The old 1e-3 rad/s threshold called most resting samples moving; the noise-derived one is above it."""
    clips = twin_clips()
    rest_ok, _ = rates(clips, lambda c: np.abs(c.qd).max(axis=1) > 1e-3)
    assert rest_ok < 0.2
    assert np.all(moving_thresholds(clips[0].qd) > 1e-3)


def test_windows_use_the_definition() -> None:
    clips = twin_clips()[:3]
    for task, start in (("forecast", 8), ("inverse_dynamics", 7)):
        sets = make_windows(clips, 8, task=task, concat=False)
        for c, ws in zip(clips, sets):
            np.testing.assert_array_equal(ws.moving, moving_mask(c.qd)[start:])
    ws = make_windows(clips, 8, task="forecast")
    truth = np.concatenate([np.abs(c.extra["qd_true"][8:]).max(axis=1) >= TRUE_REST_QD for c in clips])
    assert np.mean(ws.moving == truth) >= 0.95


def test_noise_estimate_on_smooth_motion_plus_noise() -> None:
    """White noise on a smooth move with rests: the estimate is the noise std (quantised: + step^2 / 12)."""
    rng = np.random.default_rng(3)
    t = np.arange(4000) / 100.0
    sigma = np.array([0.002, 0.01, 0.0005])
    true = np.stack([np.where(np.sin(0.3 * t) > 0, 0.5 * np.sin(0.3 * t) ** 2, 0.0), 0.2 * np.sin(t),
                     np.zeros_like(t)], axis=1)
    qd = true + sigma * rng.standard_normal(true.shape)
    np.testing.assert_allclose(velocity_noise_std(qd), sigma, rtol=0.1)
    step = 0.004
    quantised = np.round(qd / step) * step
    expect = np.sqrt(sigma**2 + step**2 / 12)
    assert abs(velocity_noise_std(quantised)[0] / expect[0] - 1) < 0.15
    # a noise-free, constant signal has no noise: any non-zero speed is motion
    flat = np.zeros((50, 2))
    assert np.array_equal(velocity_noise_std(flat), [0.0, 0.0])
    assert not moving_mask(flat).any()


def test_given_noise_std_and_bad_input() -> None:
    qd = np.zeros((10, 3))
    qd[4, 1] = 0.05
    np.testing.assert_allclose(moving_thresholds(qd, noise_std=0.01), K_SIGMA * 0.01)
    assert moving_mask(qd, noise_std=[0.01, 0.01, 0.01]).tolist() == [i == 4 for i in range(10)]
    assert not moving_mask(qd, noise_std=0.02).any()  # 0.05 < 4 x 0.02
    with pytest.raises(ValueError, match="noise_std"):
        moving_thresholds(qd, noise_std=-1.0)
    with pytest.raises(ValueError, match="shape"):
        moving_mask(np.zeros(5))
    with pytest.raises(ValueError, match="at least 3"):
        velocity_noise_std(np.zeros((2, 6)))
