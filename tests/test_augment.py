"""The cycle generator: concatenated, cropped, speed-scaled and noisy variants of a cycle."""

from __future__ import annotations

import numpy as np
import pytest

from hev_rl import load_cycle
from hev_rl.errors import HevRlError
from hev_rl.sim.augment import (
    add_speed_noise,
    compress_time,
    concat_cycles,
    crop_cycle,
    make_cycle_sampler,
    scale_speed,
)


def test_concat_joins_at_rest_with_continuous_time():
    udds, hwfet = load_cycle("udds"), load_cycle("hwfet")
    both = concat_cycles([udds, hwfet], "both")
    assert len(both) == len(udds) + len(hwfet) - 1
    assert np.all(np.diff(both.time_s) > 0)
    assert both.duration_s == udds.duration_s + hwfet.duration_s
    assert both.distance_km == pytest.approx(udds.distance_km + hwfet.distance_km)


def test_crop_scale_and_noise():
    wltp = load_cycle("wltp_c3")
    part = crop_cycle(wltp, 100, 400)
    assert len(part) == 300 and part.time_s[0] == 0
    np.testing.assert_array_equal(part.speed_mps, wltp.speed_mps[100:400])
    fast = scale_speed(wltp, 1.2)
    np.testing.assert_allclose(fast.speed_mps, 1.2 * wltp.speed_mps)
    noisy = add_speed_noise(wltp, 1.0, 5, np.random.default_rng(0))
    stopped = wltp.speed_mps == 0
    assert np.all(noisy.speed_mps[stopped] == 0) and np.all(noisy.speed_mps >= 0)
    assert 0.2 < np.std(noisy.speed_mps[~stopped] - wltp.speed_mps[~stopped]) < 1.0


def test_compress_time_keeps_speeds_scales_accelerations_and_shortens_the_trip():
    wltp = load_cycle("wltp_c3")
    fast = compress_time(wltp, 2.0)
    assert len(fast) == (len(wltp) - 1) // 2 + 1 and np.all(np.diff(fast.time_s) == 1.0)
    # every other sample of a 1 s cycle: the same speeds, at twice the acceleration
    np.testing.assert_array_equal(fast.speed_mps, wltp.speed_mps[::2])
    assert fast.speed_mps.max() == wltp.speed_mps.max()
    assert np.abs(np.diff(fast.speed_mps)).max() > 1.8 * np.abs(np.diff(wltp.speed_mps)).max()
    assert fast.distance_km == pytest.approx(wltp.distance_km / 2, rel=0.01)
    odd = compress_time(wltp, 1.5)   # between samples: linear interpolation
    np.testing.assert_allclose(odd.speed_mps[1], wltp.speed_mps[1:3].mean())


def test_time_scale_share_compresses_that_share_of_episodes():
    udds = load_cycle("udds")
    cfg = {"enabled": True, "time_scale_max": 2.0}
    lengths = [len(make_cycle_sampler(udds, {**cfg, "time_scale_share": share})(
        np.random.default_rng(seed))) for share in (0.0, 0.5) for seed in range(40)]
    never, half = lengths[:40], lengths[40:]
    assert set(never) == {len(udds)}
    compressed = sum(n < len(udds) for n in half)
    assert 10 <= compressed <= 30      # binomial(40, 0.5): outside this about once in 1000


def test_sampler_is_off_by_default_and_seeded_when_on():
    wltp = load_cycle("wltp_c3")
    assert make_cycle_sampler(wltp, {"enabled": False}) is None
    cfg = {"enabled": True, "concat": ["udds"], "crop_min_fraction": 0.5,
           "speed_noise_std_mps": 0.5, "noise_smoothing_s": 3, "speed_scale_max": 1.3}
    sample = make_cycle_sampler(wltp, cfg)
    a, b = sample(np.random.default_rng(7)), sample(np.random.default_rng(7))
    np.testing.assert_array_equal(a.speed_mps, b.speed_mps)
    lengths = {len(sample(np.random.default_rng(s))) for s in range(10)}
    full = len(wltp) + len(load_cycle("udds")) - 1
    assert all(0.5 * full <= n <= full for n in lengths) and len(lengths) > 1


@pytest.mark.parametrize(("cfg", "message"), [
    ({"crop_min_fraction": 0.0}, "crop_min_fraction=0.0: must be in"),
    ({"speed_noise_std_mps": -1.0}, "speed_noise_std_mps=-1.0: must be >= 0"),
    ({"speed_scale_max": 0.5}, "speed_scale_max=0.5: must be >= 1"),
    ({"time_scale_max": 0.9}, "time_scale_max=0.9: must be >= 1"),
    ({"time_scale_share": 1.5}, "time_scale_share=1.5: must be in"),
    ({"concat": ["nowhere"]}, "unknown cycle 'nowhere'"),
])
def test_bad_augmentation_settings(cfg, message):
    with pytest.raises(HevRlError, match=message):
        make_cycle_sampler(load_cycle("udds"), {"enabled": True, **cfg})
