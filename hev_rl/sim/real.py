"""Real driving as cycles: FASTSim's GPS days of Chicago vehicles, legs of its long-haul cycle
(real grade) and its graded TSDC trip.

Names (`cycle=NAME`, listed by `hev-rl cycles`):
  * `cmap/<vehicle>/<day>`, e.g. `cmap/4107032_1/2007-05-23`: one vehicle's driving day from
    `resources/cycles/cmap_subset` (a sample of the Chicago Metropolitan Agency for Planning's
    GPS survey, 1 Hz), its trips joined with their stops;
  * `longhaul/<k>`: the k-th leg (from 1) of `longHaulDriveCycle`, cut at its long stops, with
    the grade it was recorded with;
  * `tsdc/42648`: the TSDC trip FASTSim ships, with grade.

A GPS day is a record, not a cycle: it has gaps where the logger paused or the car was parked,
and it may hold spikes. How each is read is a rule (`conf/cycle/real.yaml`, each one a Hydra
override: `cycle.key_off_gap_s=600`), applied in this order by `clean_gps_trace`, and counted
(`GpsRepairs`, printed by `hev-rl cycles`):
  1. time is the file's `timestamp` (its `cycle_sec` column jumps back by 86,400 s mid-day in
     14 of the 48 files); a row without a speed is a missing sample (counted) and leaves a gap;
  2. a gap at rest (0 m/s on both sides) of at least `key_off_gap_s` is a key-off (parked): it
     becomes a stop of `key_off_stop_s`, so that a night parked does not draw the auxiliaries
     for hours; a shorter one is a stop, filled at 1 Hz with 0 m/s (the logger pauses at rest);
  3. a gap while moving of at most `max_moving_gap_s` (GPS dropout: every one in FASTSim's days
     is 15 s) is filled at 1 Hz by linear interpolation; a longer one is an error;
  4. a spike, one sample that rises by more than `max_accel_mps2` and falls by more than
     `max_decel_mps2` (or falls and rises by more), is replaced by its neighbours' mean;
  5. what is left beyond those limits is lowered to them (forward for acceleration, backward
     for deceleration; a speed is never raised).
A negative speed, a timestamp that does not increase or cannot be read are errors naming the
file and line. Days shorter than `min_day_km` (three of FASTSim's 48: 0.1-1.0 km) are left
out of the corpus (`cmap_days`) but can still be named.
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from hev_rl.errors import HevRlError, closest, finite_nonnegative
from hev_rl.sim.vehicle import fastsim_resources

MPS_PER_MPH = 0.44704
CMAP = "cmap"
LONGHAUL = "longhaul"
TSDC = "tsdc"
TSDC_TRIP = "42648"
REAL_SOURCES = (CMAP, LONGHAUL, TSDC)


class Trace(NamedTuple):
    """A real trace as arrays, sampled as a `hev_rl.sim.cycle.Cycle` is (which wraps it: this
    module sits below cycle.py and does not import it)."""

    time_s: np.ndarray
    speed_mps: np.ndarray
    grade: np.ndarray

    def distance_km(self) -> float:
        """As `Cycle.distance_km`: each step's end speed times its duration."""
        return float(np.sum(self.speed_mps[1:] * np.diff(self.time_s))) / 1000.0

    def window(self, start: int, stop: int) -> Trace:
        """Samples [start, stop), the time shifted to start at 0."""
        return Trace(self.time_s[start:stop] - self.time_s[start], self.speed_mps[start:stop],
                     self.grade[start:stop])


@dataclass(frozen=True)
class GpsRules:
    """How a GPS record is read as a cycle (conf/cycle/real.yaml holds the values)."""

    key_off_gap_s: float
    key_off_stop_s: float
    max_moving_gap_s: float
    max_accel_mps2: float
    max_decel_mps2: float
    min_day_km: float

    @classmethod
    def from_config(cls, cfg: Any) -> GpsRules:
        values = {f.name: finite_nonnegative(f"cycle.{f.name}", cfg.get(f.name))
                  for f in fields(cls)}
        if values["max_accel_mps2"] <= 0 or values["max_decel_mps2"] <= 0:
            raise HevRlError("cycle.max_accel_mps2 and cycle.max_decel_mps2 must be > 0")
        if values["key_off_stop_s"] > values["key_off_gap_s"]:
            raise HevRlError(f"cycle.key_off_stop_s={values['key_off_stop_s']:g} is longer than "
                             f"cycle.key_off_gap_s={values['key_off_gap_s']:g}: a key-off "
                             "would be made longer than the gap it replaces")
        return cls(**values)


def default_rules() -> GpsRules:
    """conf/cycle/real.yaml's rules."""
    from hev_rl.conf_files import load_cycle_config

    return GpsRules.from_config(load_cycle_config("real"))


@dataclass
class GpsRepairs:
    """What `clean_gps_trace` did to a record, counted."""

    missing_speeds: int = 0
    stops_filled: int = 0
    key_offs: int = 0
    key_off_removed_s: float = 0.0
    moving_gaps: int = 0
    moving_gap_s: float = 0.0
    spikes: int = 0
    limited: int = 0

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    def summary(self) -> str:
        return (f"{self.key_offs} key-offs ({self.key_off_removed_s / 3600:.1f} h parked "
                f"removed), {self.stops_filled} stops filled, {self.moving_gaps} moving gaps "
                f"({self.moving_gap_s:g} s) interpolated, {self.spikes} spikes, {self.limited} "
                f"samples limited, {self.missing_speeds} missing speeds")


def _line_of(lines: np.ndarray | None, index: int) -> str:
    return f"line {int(lines[index])}" if lines is not None else f"sample {index}"


def _fill_gaps(time_s: np.ndarray, speed_mps: np.ndarray, rules: GpsRules, where: str,
               lines: np.ndarray | None, repairs: GpsRepairs) -> tuple[np.ndarray, np.ndarray]:
    """Rules 2 and 3: key-offs shortened, stops and moving gaps filled at 1 Hz."""
    out_t = [time_s[:1]]
    out_v = [speed_mps[:1]]
    shift_s = 0.0   # time removed by key-offs so far
    for i in range(1, len(time_s)):
        gap_s = time_s[i] - time_s[i - 1]
        v0, v1 = speed_mps[i - 1], speed_mps[i]
        t0 = time_s[i - 1] - shift_s
        if gap_s > 1.0:
            if v0 == 0.0 and v1 == 0.0 and gap_s >= rules.key_off_gap_s:
                repairs.key_offs += 1
                removed = gap_s - rules.key_off_stop_s
                repairs.key_off_removed_s += removed
                shift_s += removed
                gap_s = rules.key_off_stop_s
            elif v0 == 0.0 and v1 == 0.0:
                repairs.stops_filled += 1
            elif gap_s <= rules.max_moving_gap_s:
                repairs.moving_gaps += 1
                repairs.moving_gap_s += gap_s
            else:
                raise HevRlError(
                    f"{where}, {_line_of(lines, i)}: a gap of {gap_s:g} s in the record while "
                    f"moving ({v0:.2f} -> {v1:.2f} m/s), longer than cycle.max_moving_gap_s="
                    f"{rules.max_moving_gap_s:g}; raise it to interpolate across, or cut the "
                    "trace there")
            inner = np.arange(1.0, gap_s, 1.0)
            if inner.size:
                out_t.append(t0 + inner)
                out_v.append(v0 + (v1 - v0) * inner / gap_s)
        out_t.append(np.array([t0 + gap_s]))
        out_v.append(np.array([v1]))
    return np.concatenate(out_t), np.concatenate(out_v)


def _remove_spikes(time_s: np.ndarray, speed_mps: np.ndarray, rules: GpsRules,
                   repairs: GpsRepairs) -> np.ndarray:
    """Rule 4: single-sample peaks and dips beyond the limits, replaced by the neighbours'
    mean (one pass, left to right, so that a repaired sample is the next one's neighbour)."""
    v = speed_mps.copy()
    for i in range(1, len(v) - 1):
        before = (v[i] - v[i - 1]) / (time_s[i] - time_s[i - 1])
        after = (v[i + 1] - v[i]) / (time_s[i + 1] - time_s[i])
        peak = before > rules.max_accel_mps2 and -after > rules.max_decel_mps2
        dip = -before > rules.max_decel_mps2 and after > rules.max_accel_mps2
        if peak or dip:
            v[i] = 0.5 * (v[i - 1] + v[i + 1])
            repairs.spikes += 1
    return v


def _limit_rates(time_s: np.ndarray, speed_mps: np.ndarray, rules: GpsRules,
                 repairs: GpsRepairs) -> np.ndarray:
    """Rule 5: speeds lowered so that no step accelerates beyond max_accel_mps2 (a forward
    pass) or decelerates beyond max_decel_mps2 (a backward pass)."""
    v = speed_mps.copy()
    dt = np.diff(time_s)
    for i in range(1, len(v)):
        v[i] = min(v[i], v[i - 1] + rules.max_accel_mps2 * dt[i - 1])
    for i in range(len(v) - 2, -1, -1):
        v[i] = min(v[i], v[i + 1] + rules.max_decel_mps2 * dt[i])
    repairs.limited += int(np.count_nonzero(v < speed_mps))
    return v


def clean_gps_trace(time_s: np.ndarray, speed_mps: np.ndarray, rules: GpsRules,
                    where: str = "GPS trace",
                    lines: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, GpsRepairs]:
    """A GPS record (times in s, increasing; speeds in m/s, NaN where missing) as a 1-Hz cycle
    starting at 0 s, by the module's rules; with what was repaired. `lines`: each sample's line
    in its file, for the errors."""
    time_s = np.asarray(time_s, dtype=np.float64)
    speed_mps = np.asarray(speed_mps, dtype=np.float64)
    repairs = GpsRepairs()
    bad = np.flatnonzero(~np.isfinite(time_s))
    if bad.size:
        raise HevRlError(f"{where}, {_line_of(lines, int(bad[0]))}: the time is missing")
    present = np.isfinite(speed_mps)
    repairs.missing_speeds = int(np.count_nonzero(~present))
    time_s, speed_mps = time_s[present], speed_mps[present]
    lines = lines[present] if lines is not None else np.flatnonzero(present) if (
        not present.all()) else None
    if lines is not None and where == "GPS trace":
        where = "GPS trace (sample numbers)"
    if len(time_s) < 2:
        raise HevRlError(f"{where}: {len(time_s)} sample(s) with a speed; a trace needs 2")
    bad = np.flatnonzero(speed_mps < 0)
    if bad.size:
        i = int(bad[0])
        raise HevRlError(f"{where}, {_line_of(lines, i)}: speed {speed_mps[i]:g} m/s is "
                         "negative; a GPS speed is >= 0 (fix or drop the row)")
    bad = np.flatnonzero(np.diff(time_s) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise HevRlError(f"{where}, {_line_of(lines, i)}: the time does not increase "
                         f"({time_s[i - 1]:g} -> {time_s[i]:g} s); the samples must be in order "
                         "and each once")
    t, v = _fill_gaps(time_s - time_s[0], speed_mps, rules, where, lines, repairs)
    v = _remove_spikes(t, v, rules, repairs)
    v = _limit_rates(t, v, rules, repairs)
    return t, v, repairs


def read_gps_day(path: str | Path, rules: GpsRules) -> tuple[Trace, GpsRepairs]:
    """A GPS day file (columns `timestamp` as YYYY-mm-dd HH:MM:SS and `speed_mph`, CMAP's
    format) as a trace, with its repairs."""
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise HevRlError(f"GPS file {path} does not exist")
    try:
        table = pd.read_csv(path, dtype=str, keep_default_na=False, skip_blank_lines=False)
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise HevRlError(f"GPS file {path}: cannot be read as CSV ({exc})") from None
    for column in ("timestamp", "speed_mph"):
        if column not in table.columns:
            raise HevRlError(f"GPS file {path}, line 1: no column {column!r} in header "
                             f"{','.join(table.columns)}; required: timestamp,speed_mph")
    lines = np.arange(len(table)) + 2
    stamps = pd.to_datetime(table["timestamp"].str.strip(), format="%Y-%m-%d %H:%M:%S",
                            errors="coerce")
    bad = np.flatnonzero(stamps.isna().to_numpy())
    if bad.size:
        i = int(bad[0])
        raise HevRlError(f"{where}, line {lines[i]}: timestamp {table['timestamp'].iloc[i]!r} "
                         "is not YYYY-mm-dd HH:MM:SS")
    time_s = (stamps - stamps.iloc[0]).dt.total_seconds().to_numpy()
    text = table["speed_mph"].str.strip()
    speed = pd.to_numeric(text.where(text != ""), errors="coerce").to_numpy(dtype=np.float64)
    unreadable = np.flatnonzero(np.isnan(speed) & (text != "").to_numpy())
    if unreadable.size:
        i = int(unreadable[0])
        raise HevRlError(f"{where}, line {lines[i]}: speed_mph={text.iloc[i]!r} is not a number "
                         "(leave the cell empty for a missing sample)")
    t, v, repairs = clean_gps_trace(time_s, speed * MPS_PER_MPH, rules, where, lines)
    return Trace(t, v, np.zeros_like(v)), repairs


# --- FASTSim's real traces ----------------------------------------------------------------------

def cmap_folder() -> Path:
    return fastsim_resources() / "cycles" / "cmap_subset"


@functools.lru_cache(maxsize=1)
def _cmap_files() -> dict[str, Path]:
    folder = cmap_folder()
    if not folder.is_dir():
        return {}
    return {f"{CMAP}/{p.parent.name}/{p.stem}": p for p in sorted(folder.glob("*/*.csv"))
            if p.name != "trips.csv"}


def cmap_vehicle(name: str) -> str:
    """`cmap/4107032_1/2007-05-23` -> `4107032_1` (the survey's household and vehicle)."""
    return name.split("/")[1]


@functools.cache
def _gps_day(name: str, rules: GpsRules) -> tuple[Trace, GpsRepairs]:
    files = _cmap_files()
    if name not in files:
        raise HevRlError(f"unknown GPS day {name!r}{closest(name, list(files))}; the days: "
                         "hev-rl cycles (cmap/<vehicle>/<YYYY-mm-dd>)")
    return read_gps_day(files[name], rules)


def cmap_days(rules: GpsRules | None = None) -> list[str]:
    """The corpus: every GPS day FASTSim ships of at least `rules.min_day_km`, by name."""
    rules = rules or default_rules()
    return [name for name in _cmap_files()
            if _gps_day(name, rules)[0].distance_km() >= rules.min_day_km]


@functools.cache
def _fastsim_trace(stem: str) -> Trace:
    """A cycle file FASTSim ships, as it is (its own columns: cycSecs or time_s, cycMps or
    mps, cycGrade or grade)."""
    table = pd.read_csv(fastsim_resources() / "cycles" / f"{stem}.csv", encoding="utf-8-sig")
    time_s, speed, grade = (table[next(c for c in names if c in table.columns)].to_numpy(
        dtype=np.float64) for names in (("cycSecs", "time_s"), ("cycMps", "mps"),
                                        ("cycGrade", "grade")))
    return Trace(time_s, speed, grade)


def _longhaul_raw() -> Trace:
    return _fastsim_trace("longHaulDriveCycle")


def longhaul_legs(rules: GpsRules | None = None) -> list[tuple[int, int]]:
    """The long-haul cycle's legs as sample ranges [start, stop): cut where it stands still for
    at least `key_off_gap_s` (its rests), each leg from its last sample at rest before moving
    to its first at rest after; legs shorter than `min_day_km` dropped."""
    rules = rules or default_rules()
    raw = _longhaul_raw()
    rest = raw.speed_mps == 0.0
    edges = np.diff(np.r_[0, rest.astype(np.int8), 0])
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    rests = [(a, b) for a, b in zip(starts, stops, strict=True)
             if raw.time_s[b - 1] - raw.time_s[a] >= rules.key_off_gap_s]
    legs, begin, n = [], 0, len(raw.time_s)
    for a, b in [*rests, (n, n)]:
        stop = min(a + 1, n)
        if stop - begin >= 2 and raw.window(begin, stop).distance_km() >= rules.min_day_km:
            legs.append((begin, stop))
        begin = max(b - 1, 0)
    return legs


def real_trace(name: str, rules: GpsRules | None = None) -> Trace:
    """A real trace by name (module docstring); `hev_rl.sim.cycle.real_cycle` makes it a
    Cycle."""
    rules = rules or default_rules()
    source = name.split("/")[0]
    if source == CMAP:
        return _gps_day(name, rules)[0]
    if source == LONGHAUL:
        legs = longhaul_legs(rules)
        _, _, index = name.partition("/")
        if not index.isdigit() or not 1 <= int(index) <= len(legs):
            raise HevRlError(f"unknown long-haul leg {name!r}; the legs: "
                             f"{', '.join(f'{LONGHAUL}/{k + 1}' for k in range(len(legs)))}")
        return _longhaul_raw().window(*legs[int(index) - 1])
    if name == f"{TSDC}/{TSDC_TRIP}":
        return _fastsim_trace(f"TSDC_tripno_{TSDC_TRIP}_cycle")
    raise HevRlError(f"unknown real trace {name!r}; names are cmap/<vehicle>/<day>, "
                     f"{LONGHAUL}/<k> or {TSDC}/{TSDC_TRIP} (hev-rl cycles lists them)")


def gps_repairs(name: str, rules: GpsRules | None = None) -> GpsRepairs:
    """What reading GPS day `name` repaired."""
    return _gps_day(name, rules or default_rules())[1]


def is_real_name(text: str) -> bool:
    return text.split("/")[0] in REAL_SOURCES and "/" in text and not Path(text).is_file()


def real_cycle_names(rules: GpsRules | None = None) -> list[str]:
    """Every real trace by name: the GPS corpus, the long-haul legs, the TSDC trip."""
    rules = rules or default_rules()
    return [*cmap_days(rules),
            *(f"{LONGHAUL}/{k + 1}" for k in range(len(longhaul_legs(rules)))),
            f"{TSDC}/{TSDC_TRIP}"]


# --- The split by vehicle -----------------------------------------------------------------------

SPLITS = ("train", "validation", "test")


def draw_split(days: list[str], seed: int, test_share: float,
               validation_share: float) -> dict[str, list[str]]:
    """The GPS corpus split by vehicle: the vehicles in an order drawn with `seed`, each one's
    days going to test until test holds at least `test_share` of the days, then to validation
    until it holds `validation_share`, the rest to training. A vehicle's days stay together, so
    that no test driver's habits are seen in training."""
    by_vehicle: dict[str, list[str]] = {}
    for day in days:
        by_vehicle.setdefault(cmap_vehicle(day), []).append(day)
    vehicles = sorted(by_vehicle)
    order = np.random.default_rng(seed).permutation(len(vehicles))
    split: dict[str, list[str]] = {name: [] for name in SPLITS}
    for k in order:
        vehicle = vehicles[k]
        if len(split["test"]) < test_share * len(days):
            target = "test"
        elif len(split["validation"]) < validation_share * len(days):
            target = "validation"
        else:
            target = "train"
        split[target].extend(by_vehicle[vehicle])
    return {name: sorted(split[name]) for name in SPLITS}


def split_config() -> dict[str, Any]:
    """conf/real_split.yaml: the seed, the shares and the days of each split."""
    from omegaconf import OmegaConf

    from hev_rl.conf_files import conf_dir

    return OmegaConf.to_container(OmegaConf.load(conf_dir() / "real_split.yaml"), resolve=True)


def split_days(split: str) -> list[str]:
    """The GPS days of `split` (train, validation or test), as conf/real_split.yaml lists them."""
    if split not in SPLITS:
        raise HevRlError(f"unknown split {split!r}; allowed: {', '.join(SPLITS)}")
    return list(split_config()[split])
