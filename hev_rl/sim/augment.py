"""The cycle generator (the paper's section III-A): noisy, concatenated, cropped, speed-scaled or
time-compressed variants of a standard cycle, so that a policy sees more than one trace while it
trains."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from hev_rl.errors import HevRlError
from hev_rl.sim.cycle import Cycle, crop_cycle, join_cycles, load_cycle, validate_trace

# Cycles one after another (a trip); kept under its old name for the generator's callers.
concat_cycles = join_cycles


def add_speed_noise(cyc: Cycle, std_mps: float, smoothing: int, rng: np.random.Generator) -> Cycle:
    """Smoothed Gaussian noise on the moving samples; stops stay stops, speeds stay >= 0."""
    noise = rng.normal(0.0, std_mps, len(cyc))
    if smoothing > 1:
        noise = np.convolve(noise, np.ones(smoothing) / smoothing, mode="same")
    moving = cyc.speed_mps > 0
    speed = np.where(moving, np.maximum(cyc.speed_mps + noise, 0.0), 0.0)
    return Cycle(f"{cyc.name}+noise", cyc.time_s, speed, cyc.grade)


def scale_speed(cyc: Cycle, factor: float) -> Cycle:
    """The same trace driven `factor` times faster at every sample (accelerations scale too)."""
    return Cycle(f"{cyc.name}x{factor:.2f}", cyc.time_s, cyc.speed_mps * factor, cyc.grade)


def compress_time(cyc: Cycle, factor: float) -> Cycle:
    """The same speed profile played `factor` times faster: accelerations scale by `factor` and
    speeds do not (speed scaling cannot give hard launches without absurd top speeds).
    Resampled by linear interpolation onto steps of the cycle's own (first) time step."""
    dt_s = float(cyc.time_s[1] - cyc.time_s[0])
    span_s = (cyc.time_s[-1] - cyc.time_s[0]) / factor
    time_s = np.arange(0.0, span_s + 1e-9, dt_s)
    source_s = cyc.time_s[0] + time_s * factor
    speed = np.interp(source_s, cyc.time_s, cyc.speed_mps)
    grade = np.interp(source_s, cyc.time_s, cyc.grade)
    return Cycle(f"{cyc.name}/t{factor:.2f}", time_s, speed, grade)


def make_cycle_sampler(base: Cycle, cfg: Mapping[str, Any]
                       ) -> Callable[[np.random.Generator], Cycle] | None:
    """A function rng -> training cycle per `train.cycle_augment`, or None when disabled (the
    settings are checked either way: a bad value is refused even while it is off)."""
    extra = [load_cycle(name) for name in (cfg.get("concat") or [])]
    crop_min = float(cfg.get("crop_min_fraction", 1.0))
    noise_std = float(cfg.get("speed_noise_std_mps", 0.0))
    smoothing = int(cfg.get("noise_smoothing_s", 1))
    scale_max = float(cfg.get("speed_scale_max", 1.0))
    time_scale_max = float(cfg.get("time_scale_max", 1.0))
    time_scale_share = float(cfg.get("time_scale_share", 1.0))
    if not 0 < crop_min <= 1:
        raise HevRlError(f"train.cycle_augment.crop_min_fraction={crop_min}: must be in (0, 1]")
    if noise_std < 0:
        raise HevRlError(f"train.cycle_augment.speed_noise_std_mps={noise_std}: must be >= 0")
    if scale_max < 1:
        raise HevRlError(f"train.cycle_augment.speed_scale_max={scale_max}: must be >= 1")
    if time_scale_max < 1:
        raise HevRlError(f"train.cycle_augment.time_scale_max={time_scale_max}: must be >= 1")
    if not 0 <= time_scale_share <= 1:
        raise HevRlError(f"train.cycle_augment.time_scale_share={time_scale_share}: must be in "
                         "[0, 1]")
    if smoothing < 1:
        raise HevRlError(f"train.cycle_augment.noise_smoothing_s={smoothing}: must be a whole "
                         "number of seconds >= 1")
    trip_parts, trip_min, trip_max = _trip_sampling(cfg)
    days = _split_days(cfg)
    if days and trip_parts:
        raise HevRlError("train.cycle_augment.days and trip_parts both choose each episode's "
                         "cycle: give one of them")
    stop_crop = _stop_crop(cfg)
    if not cfg.get("enabled"):
        return None

    def sample(rng: np.random.Generator) -> Cycle:
        cyc = base
        if days:
            cyc = days[int(rng.integers(0, len(days)))]
        if stop_crop:
            cyc = crop_between_stops(cyc, *stop_crop, rng)
        if trip_parts:
            # no draw when trips are off: runs made before random trips replay exactly
            n_parts = int(rng.integers(trip_min, trip_max + 1))
            picks = rng.integers(0, len(trip_parts), n_parts)
            chosen = [trip_parts[k] for k in picks]
            cyc = chosen[0] if n_parts == 1 else join_cycles(
                chosen, "+".join(c.name for c in chosen))
        if extra:
            order = rng.permutation(len(extra))
            cyc = concat_cycles([base] + [extra[k] for k in order], f"{base.name}+concat")
        if crop_min < 1:
            n = len(cyc)
            length = int(rng.integers(max(2, int(np.ceil(crop_min * n))), n + 1))
            start = int(rng.integers(0, n - length + 1))
            cyc = crop_cycle(cyc, start, start + length)
        if scale_max > 1:
            cyc = scale_speed(cyc, float(rng.uniform(1.0, scale_max)))
        if time_scale_max > 1:
            factor = float(rng.uniform(1.0, time_scale_max))
            # no extra draw when every episode is compressed: the same variants as before the
            # share existed, so earlier runs with time_scale_max replay exactly
            if time_scale_share == 1 or rng.random() < time_scale_share:
                cyc = compress_time(cyc, factor)
        if noise_std > 0:
            cyc = add_speed_noise(cyc, noise_std, smoothing, rng)
        validate_trace(cyc.name, cyc.time_s, cyc.speed_mps, cyc.grade)
        return cyc

    return sample


def crop_between_stops(cyc: Cycle, min_s: float, max_s: float, rng: np.random.Generator
                       ) -> Cycle:
    """A window of `cyc` from a standstill to a standstill, about U(min_s, max_s) long: it
    starts at a sample at rest drawn among those at least min_s before the end, and ends at
    the last sample at rest within the drawn length (or, where none is, at the first one after
    min_s; or at the end). A cycle of at most min_s, or with fewer than two samples at rest,
    is returned whole. An episode that ends at speed would read the kinetic energy it still
    holds as charge it is short of (hev_rl/controllers/aecms.py, `_to_last_stop`)."""
    stops = np.flatnonzero(cyc.speed_mps == 0.0)
    if cyc.duration_s <= min_s or stops.size < 2:
        return cyc
    length_s = float(rng.uniform(min_s, max_s))
    starts = stops[cyc.time_s[stops] <= cyc.time_s[-1] - min_s]
    start = int(starts[rng.integers(0, starts.size)]) if starts.size else int(stops[0])
    t0 = cyc.time_s[start]
    later = stops[cyc.time_s[stops] >= t0 + min_s]
    within = later[cyc.time_s[later] <= t0 + length_s]
    end = int(within[-1]) if within.size else int(later[0]) if later.size else len(cyc) - 1
    return crop_cycle(cyc, start, end + 1)


def _split_days(cfg: Mapping[str, Any]) -> list[Cycle]:
    """The GPS days of `train.cycle_augment.days` (a split of conf/real_split.yaml), or []."""
    split = cfg.get("days")
    if split is None:
        return []
    from hev_rl.sim.real import split_days

    try:
        names = split_days(str(split))
    except HevRlError as exc:
        raise HevRlError(f"train.cycle_augment.days: {exc}") from None
    return [load_cycle(name) for name in names]


def _stop_crop(cfg: Mapping[str, Any]) -> tuple[float, float] | None:
    """`train.cycle_augment.stop_crop_s` as (min_s, max_s), or None when off."""
    window = cfg.get("stop_crop_s")
    if window is None:
        return None
    try:
        low, high = (float(x) for x in window)
    except (TypeError, ValueError):
        raise HevRlError(f"train.cycle_augment.stop_crop_s={window!r}: must be [min_s, max_s] "
                         "or null") from None
    if not 0 < low <= high < float("inf"):
        raise HevRlError(f"train.cycle_augment.stop_crop_s={window!r}: must be [min_s, max_s] "
                         "with 0 < min_s <= max_s")
    return low, high


def _trip_sampling(cfg: Mapping[str, Any]) -> tuple[list[Cycle], int, int]:
    """Random trips (`train.cycle_augment.trip_parts`): the part cycles and the fewest and most
    parts of a trip; no parts means the training cycle itself."""
    from hev_rl.sim.cycle import check_repeat, trip_from_parts

    names = cfg.get("trip_parts") or []
    if isinstance(names, str):
        names = [names]
    parts = [trip_from_parts([name], key="train.cycle_augment.trip_parts") for name in names]
    meaning = "the number of parts of a random trip"
    low = check_repeat(cfg.get("trip_parts_min", 1), "train.cycle_augment.trip_parts_min", meaning)
    high = check_repeat(cfg.get("trip_parts_max", 1), "train.cycle_augment.trip_parts_max", meaning)
    if high < low:
        raise HevRlError(f"train.cycle_augment.trip_parts_max={high} is below trip_parts_min={low}"
                         "; a random trip has between trip_parts_min and trip_parts_max parts")
    return parts, low, high
