"""Drive cycles: FASTSim's bundled cycles, the NEDC built from its regulation, user CSV files, and
real driving (hev_rl/sim/real.py: FASTSim's GPS days, long-haul legs and TSDC trip).

A cycle is a speed trace sampled at increasing times, with an optional road grade (rise/run)
per sample. FASTSim's step `i` covers the interval (time_s[i-1], time_s[i]] and targets
speed_mps[i] at its end; the same convention holds here.
"""

from __future__ import annotations

import csv
import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from hev_rl.conf_files import cycle_names, load_cycle_config
from hev_rl.errors import HevRlError, closest
from hev_rl.sim.real import GpsRules, is_real_name, real_trace
from hev_rl.sim.vehicle import fastsim_resources

KMH_PER_MPS = 3.6


@dataclass(frozen=True)
class Cycle:
    """A drive cycle: `time_s` strictly increasing, `speed_mps` >= 0, `grade` (rise/run)."""

    name: str
    time_s: np.ndarray = field(repr=False)
    speed_mps: np.ndarray = field(repr=False)
    grade: np.ndarray = field(repr=False)
    # A trip (`join_cycles`): the index of the last sample of each part, in order; () if the
    # cycle was not joined from parts.
    part_ends: tuple[int, ...] = field(default=(), repr=False)

    def __post_init__(self) -> None:
        for name in ("time_s", "speed_mps", "grade"):
            array = np.ascontiguousarray(getattr(self, name), dtype=np.float64)
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        if not len(self.speed_mps) == len(self.time_s) == len(self.grade):
            raise HevRlError(f"cycle {self.name}: time_s, speed_mps and grade have "
                             f"{len(self.time_s)}, {len(self.speed_mps)} and {len(self.grade)} "
                             "samples; they must have one each per sample")
        # A Cycle built in Python (simulate(), the Gymnasium env) is checked as a file is.
        validate_trace(f"cycle {self.name}", self.time_s, self.speed_mps, self.grade)

    def __len__(self) -> int:
        return len(self.time_s)

    @functools.cached_property
    def dt_s(self) -> np.ndarray:
        """Step durations; dt_s[0] = 0 (the initial state is not a step)."""
        return np.diff(self.time_s, prepend=self.time_s[0])

    @functools.cached_property
    def sin_slope(self) -> np.ndarray:
        """sin(atan(grade)) per sample, evaluated as FASTSim does (numpy, one scalar at a time,
        whose last bit can differ from the C library's)."""
        return self._slope_terms()[0]

    @functools.cached_property
    def cos_slope(self) -> np.ndarray:
        return self._slope_terms()[1]

    def _slope_terms(self) -> tuple[np.ndarray, np.ndarray]:
        if not np.any(self.grade):
            return np.zeros(len(self)), np.ones(len(self))
        slopes = [np.arctan(g) for g in self.grade]
        return (np.array([np.sin(a) for a in slopes], dtype=np.float64),
                np.array([np.cos(a) for a in slopes], dtype=np.float64))

    @functools.cached_property
    def accel_mps2(self) -> np.ndarray:
        """Acceleration over each step (0 for the initial sample)."""
        dt = self.dt_s
        accel = np.zeros_like(self.speed_mps)
        accel[1:] = np.diff(self.speed_mps) / dt[1:]
        return accel

    def first_parts(self, n_parts: int) -> Cycle:
        """A trip's first `n_parts` parts, as a trip of its own (the whole cycle if n_parts
        covers every part, or the cycle is no trip)."""
        if n_parts >= len(self.part_ends) or n_parts < 1:
            return self
        end = self.part_ends[n_parts - 1] + 1
        return Cycle(f"{self.name}[:{n_parts}]", self.time_s[:end], self.speed_mps[:end],
                     self.grade[:end], self.part_ends[:n_parts])

    @property
    def is_trip(self) -> bool:
        """Joined from two or more parts (`join_cycles`, `cycle.repeat`, `cycle=trip`)."""
        return len(self.part_ends) > 1

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def distance_km(self) -> float:
        """Distance as FASTSim counts it: the speed at the end of each step times its length."""
        return float(np.sum(self.speed_mps * self.dt_s) / 1000.0)

    @functools.cached_property
    def cumulative_distance_m(self) -> np.ndarray:
        """Distance driven on the trace up to each sample, m (0 at the first), counted as
        `distance_km` counts it; its last value is the trip's length, so the share of the trip
        still ahead at sample i is 1 - cumulative_distance_m[i] / cumulative_distance_m[-1]."""
        distance_m = np.cumsum(self.speed_mps * self.dt_s)
        distance_m.setflags(write=False)
        return distance_m

    @property
    def max_speed_kmh(self) -> float:
        return float(self.speed_mps.max() * KMH_PER_MPS)



# Range checks on a trace a user gives. Grade is rise over run: the steepest public roads
# (Baldwin Street, Dunedin; Ffordd Pen Llech, Harlech) are about 0.35. Speed: 100 m/s (360 km/h)
# is above any road vehicle's drive cycle, and a km/h column read as m/s lands above it.
MAX_ABS_GRADE = 0.35
MAX_SPEED_MPS = 100.0
# A step while the vehicle moves: drive cycles are sampled at 1 s (some at 0.1 s); a step of
# minutes while moving is a gap in the record or a time column in ms, and the step model (average
# powers over the step) would drive tens of km through it. A stop may last as long as it lasts.
MAX_MOVING_STEP_S = 60.0


def validate_trace(name: str, time_s: np.ndarray, speed_mps: np.ndarray, grade: np.ndarray,
                   where: str | None = None, lines: list[int] | None = None) -> None:
    """Raise a one-line `HevRlError` naming the first bad sample of a trace (`where`: the file,
    `lines`: each sample's line in it; default: data from line 2 on, after the header)."""
    src = where or name

    def row_of(index: int) -> str:
        if not where:
            return f"sample {index}"
        return f"line {lines[index] if lines is not None else index + 2}"

    if len(time_s) < 2:
        raise HevRlError(f"{src}: a cycle needs at least 2 samples, found {len(time_s)}")
    for label, values in (("time_s", time_s), ("speed_mps", speed_mps), ("grade", grade)):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise HevRlError(f"{src}, {row_of(int(bad[0]))}: {label} is not a finite number")
    bad = np.flatnonzero(speed_mps < 0)
    if bad.size:
        raise HevRlError(
            f"{src}, {row_of(int(bad[0]))}: speed_mps={speed_mps[bad[0]]} is negative; "
            "speeds must be >= 0"
        )
    bad = np.flatnonzero(np.diff(time_s) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise HevRlError(
            f"{src}, {row_of(i)}: time_s={time_s[i]} does not increase "
            f"(previous {time_s[i - 1]}); times must be strictly increasing"
        )
    steps = np.diff(time_s)
    moving = (speed_mps[1:] > 0) | (speed_mps[:-1] > 0)
    bad = np.flatnonzero(moving & (steps > MAX_MOVING_STEP_S))
    if bad.size:
        i = int(bad[0]) + 1
        hint = ("; the column looks like milliseconds: divide it by 1000"
                if np.median(steps) >= 100 else
                "; a gap in the record: split the cycle there (a stop may be as long as it is)")
        raise HevRlError(
            f"{src}, {row_of(i)}: time_s jumps {steps[i - 1]:g} s (from {time_s[i - 1]:g}) while "
            f"the vehicle moves; steps are in seconds, at most {MAX_MOVING_STEP_S:g} s unless it "
            f"stands still{hint}"
        )
    bad = np.flatnonzero(speed_mps > MAX_SPEED_MPS)
    if bad.size:
        hint = ""
        if speed_mps.max() / 3.6 <= MAX_SPEED_MPS:
            hint = "; the column looks like km/h: divide it by 3.6"
        raise HevRlError(
            f"{src}, {row_of(int(bad[0]))}: speed_mps={speed_mps[bad[0]]} is above "
            f"{MAX_SPEED_MPS:g} m/s ({MAX_SPEED_MPS * KMH_PER_MPS:g} km/h); speeds are in m/s{hint}"
        )
    bad = np.flatnonzero(np.abs(grade) > MAX_ABS_GRADE)
    if bad.size:
        hint = ""
        if np.abs(grade).max() / 100 <= MAX_ABS_GRADE:
            hint = "; the column looks like percent: divide it by 100"
        raise HevRlError(
            f"{src}, {row_of(int(bad[0]))}: grade={grade[bad[0]]} is outside "
            f"[-{MAX_ABS_GRADE:g}, {MAX_ABS_GRADE:g}]; grade is rise over run (0.05 is a 5 % "
            f"climb, {MAX_ABS_GRADE:g} about the steepest public roads){hint}"
        )


def read_csv_cycle(path: str | Path, name: str | None = None) -> Cycle:
    """A cycle from a CSV file with columns `time_s,speed_mps` and optionally `grade`.

    FASTSim's own column names (`cycSecs`/`cycMps`/`cycGrade`, or `time_s`/`mps`/`grade`) are
    read too, so any FASTSim cycle file works.
    """
    path = Path(path)
    if not path.is_file():
        raise HevRlError(f"cycle file {path} does not exist")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise HevRlError(f"cycle file {path}: cannot be read as text ({exc})") from None
    numbered = [(k, r) for k, r in enumerate(csv.reader(text.splitlines()), start=1)
                if any(cell.strip() for cell in r)]  # blank lines skipped, lines still counted
    if not numbered:
        raise HevRlError(f"cycle file {path} is empty: it needs a header time_s,speed_mps[,grade]")
    header_line = numbered[0][0]
    rows = [r for _, r in numbered]
    header = [h.strip() for h in rows[0]]
    aliases = {"time_s": ("time_s", "cycSecs"), "speed_mps": ("speed_mps", "mps", "cycMps"),
               "grade": ("grade", "cycGrade")}
    columns: dict[str, int] = {}
    for key, names in aliases.items():
        for alias in names:
            if alias in header:
                columns[key] = header.index(alias)
                break
    for key in ("time_s", "speed_mps"):
        if key not in columns:
            hint = ""
            if len(header) == 1 and (";" in header[0] or "\t" in header[0]):
                hint = "; the file looks separated by semicolons or tabs: use commas"
            elif any(h.lower() in {a.lower() for a in aliases[key]} for h in header):
                hint = "; column names are case-sensitive"
            raise HevRlError(
                f"cycle file {path}, line {header_line}: no column {key!r} in header "
                f"{','.join(header)}; required columns: time_s,speed_mps (optional: grade){hint}"
            )
    lines = [k for k, _ in numbered[1:]]
    data = rows[1:]
    if not data:
        raise HevRlError(f"cycle file {path} has a header but no data rows")
    values = {key: np.empty(len(data)) for key in aliases}
    for k, (line, row) in enumerate(zip(lines, data, strict=True)):
        for key in aliases:
            if key not in columns:
                values[key][k] = 0.0
                continue
            col = columns[key]
            cell = row[col].strip() if col < len(row) else ""
            try:
                values[key][k] = float(cell)
            except ValueError:
                raise HevRlError(
                    f"cycle file {path}, line {line}: {key}={cell!r} is not a number"
                ) from None
    validate_trace(str(path), values["time_s"], values["speed_mps"], values["grade"],
                   where=str(path), lines=lines)
    return Cycle(name or path.stem, values["time_s"], values["speed_mps"], values["grade"])


def fastsim_cycle_names() -> list[str]:
    """File names (without .csv) of the cycles bundled with fastsim."""
    folder = fastsim_resources() / "cycles"
    return sorted(p.stem for p in folder.glob("*.csv"))


@functools.lru_cache(maxsize=64)
def fastsim_cycle(file_name: str) -> Cycle:
    """A cycle bundled with fastsim, by its file name (e.g. 'wltc_3b').

    Read with pandas as FASTSim reads it: pandas' float parser can differ from Python's in the
    last bit, and our loop is compared with FASTSim's from identical numbers.
    """
    stem = file_name[:-4] if file_name.endswith(".csv") else file_name
    path = fastsim_resources() / "cycles" / f"{stem}.csv"
    if not path.is_file():
        names = fastsim_cycle_names()
        raise HevRlError(
            f"unknown FASTSim cycle {stem!r}{closest(stem, names)}; bundled: {', '.join(names)}"
        )
    frame = pd.read_csv(path, encoding="utf-8-sig")
    columns = {"time_s": ("time_s", "cycSecs"), "speed_mps": ("mps", "cycMps"),
               "grade": ("grade", "cycGrade")}
    values = {}
    for key, names in columns.items():
        found = [n for n in names if n in frame.columns]
        values[key] = (frame[found[0]].to_numpy(dtype=float) if found
                       else np.zeros(len(frame)))
    validate_trace(str(path), values["time_s"], values["speed_mps"], values["grade"],
                   where=str(path))
    return Cycle(stem, values["time_s"], values["speed_mps"], values["grade"])


# --- NEDC, from UN ECE Regulation 83 (Annex 4a, Appendix 1) --------------------------------
# Each operation: (duration in s, speed in km/h at its end). Speeds change linearly within an
# operation; idling and steady speeds repeat the previous speed. Gear changes during an
# acceleration hold the speed; the one at 176-178 s of the urban part continues the
# deceleration from 35 to 32 km/h, as the regulation's table gives 32 km/h at its end.
_ECE15_OPERATIONS = (
    (11, 0), (4, 15), (8, 15), (2, 10), (3, 0),                    # 0-28 s
    (21, 0), (5, 15), (2, 15), (5, 32), (24, 32), (8, 10), (3, 0),  # 28-96 s
    (21, 0), (5, 15), (2, 15), (9, 35), (2, 35), (8, 50), (12, 50),  # 96-155 s
    (8, 35), (13, 35), (2, 32), (7, 10), (3, 0), (7, 0),            # 155-195 s
)
_EUDC_OPERATIONS = (
    (20, 0), (5, 15), (2, 15), (9, 35), (2, 35), (8, 50), (2, 50), (13, 70),  # 0-61 s
    (50, 70), (8, 50), (69, 50), (13, 70), (50, 70), (35, 100), (30, 100),    # 61-316 s
    (20, 120), (10, 120), (16, 80), (8, 50), (10, 0), (20, 0),                # 316-400 s
)


def _trace_from_operations(operations: tuple[tuple[int, int], ...]) -> np.ndarray:
    """Speeds (km/h) at 1 s samples from t=0 to the end of the operations."""
    speeds = [0.0]
    for duration_s, end_kmh in operations:
        start = speeds[-1]
        speeds.extend(start + (end_kmh - start) * (k / duration_s) for k in range(1, duration_s + 1))
    return np.asarray(speeds)


@functools.lru_cache(maxsize=1)
def nedc() -> Cycle:
    """The New European Driving Cycle: four ECE-15 urban parts and one extra-urban part (1180 s)."""
    urban = _trace_from_operations(_ECE15_OPERATIONS)
    extra_urban = _trace_from_operations(_EUDC_OPERATIONS)
    # Parts join end to start: each begins at rest where the previous one stopped.
    speed_kmh = np.concatenate([urban] + [urban[1:]] * 3 + [extra_urban[1:]])
    time_s = np.arange(len(speed_kmh), dtype=float)
    return Cycle("nedc", time_s, speed_kmh / KMH_PER_MPS, np.zeros_like(time_s))


# --- Trips: cycles driven one after another ------------------------------------------------
# A trip spec names one: `udds+hwfet+us06` (parts in order), `wltp_c3*4` (a cycle N times), or
# both (`udds*2+us06`); `cycle=trip cycle.parts=[...]` and `cycle.repeat=N` in the configs.
TRIP_JOIN = "+"
TRIP_REPEAT = "*"


def join_cycles(parts: list[Cycle], name: str) -> Cycle:
    """Cycles driven one after another, time and distance continuing.

    Each part's trace is shifted to start where the previous one ended. Where the previous part
    ends at the speed the next starts at (standard cycles start and end at rest) the next part's
    first sample is the same state and is dropped, so that the joined trip's duration and distance
    are the parts' sums; otherwise it is kept, one of its own first steps later.
    """
    if not parts:
        raise HevRlError(f"trip {name}: no parts to join")
    times, speeds, grades = [parts[0].time_s], [parts[0].speed_mps], [parts[0].grade]
    for part in parts[1:]:
        end_s, end_mps = times[-1][-1], speeds[-1][-1]
        if part.speed_mps[0] == end_mps:
            first = 1
            offset_s = end_s - part.time_s[0]
        else:
            first = 0
            offset_s = end_s - part.time_s[0] + float(part.time_s[1] - part.time_s[0])
        times.append(part.time_s[first:] + offset_s)
        speeds.append(part.speed_mps[first:])
        grades.append(part.grade[first:])
    # a part that is itself a trip keeps its own joins
    ends: list[int] = []
    start = 0
    for k, part in enumerate(parts):
        # a dropped first sample is the previous part's last; a kept one comes a step after it
        shift = 0 if k == 0 else 1 - (len(part) - len(times[k]))
        inner = part.part_ends or (len(part) - 1,)
        ends += [start + end + shift for end in inner]
        start = ends[-1]
    return Cycle(name, np.concatenate(times), np.concatenate(speeds), np.concatenate(grades),
                 tuple(ends))


def check_repeat(value: Any, key: str = "cycle.repeat",
                 meaning: str = "how many times the trace is driven, e.g. cycle.repeat=4") -> int:
    """A count: a whole number >= 1, else a one-line error saying so."""
    whole = (isinstance(value, (int, np.integer)) and not isinstance(value, bool)) or (
        isinstance(value, str) and value.strip().isdigit())
    if not whole or int(value) < 1:
        raise HevRlError(f"{key}={value!r}: must be a whole number >= 1 ({meaning})")
    return int(value)


def repeat_cycle(cyc: Cycle, times: int) -> Cycle:
    """The trace driven `times` times in a row (`join_cycles`), named e.g. wltp_c3x4."""
    times = check_repeat(times)
    if times == 1:
        return cyc
    return join_cycles([cyc] * times, f"{cyc.name}x{times}")


def trip_part_names() -> list[str]:
    """What a trip part can be named by config: every cycle config but the trip itself."""
    return [n for n in cycle_names() if n != "trip"]


def _allowed_parts_text() -> str:
    return (f"{', '.join(trip_part_names())}, a FASTSim cycle "
            f"({', '.join(fastsim_cycle_names())}), a real trace (hev-rl cycles) or a CSV path")


def trip_from_parts(parts: Any, name: str | None = None, key: str = "cycle.parts") -> Cycle:
    """A trip of the named cycles in order; each name may carry a repeat (`udds*2`)."""
    if isinstance(parts, str) or parts is None or not hasattr(parts, "__iter__"):
        raise HevRlError(f"{key}={parts!r}: must be a list of cycles, e.g. "
                         f"{key}=[udds,hwfet,us06]; allowed parts: {_allowed_parts_text()}")
    names = [str(p).strip() for p in parts]
    if not names:
        raise HevRlError(f"{key} is empty: list at least one cycle, e.g. {key}=[udds,hwfet,us06];"
                         f" allowed parts: {_allowed_parts_text()}")
    cycles = []
    for part in names:
        base = part.split(TRIP_REPEAT, 1)[0].strip()
        known = (base in trip_part_names() or base in fastsim_cycle_names()
                 or base.endswith(".csv") or Path(base).is_file() or is_real_name(base))
        if not known:
            allowed = trip_part_names() + fastsim_cycle_names()
            raise HevRlError(f"{key}: unknown cycle {base!r}{closest(base, allowed)}; allowed "
                             f"parts: {_allowed_parts_text()}")
        try:
            cycles.append(load_cycle(part))
        except HevRlError as exc:
            raise HevRlError(f"{key}: {exc}") from None
    if len(cycles) == 1:
        return cycles[0] if name is None else Cycle(name, cycles[0].time_s, cycles[0].speed_mps,
                                                    cycles[0].grade)
    return join_cycles(cycles, name or TRIP_JOIN.join(c.name for c in cycles))


def _is_trip_spec(text: str) -> bool:
    return (TRIP_JOIN in text or TRIP_REPEAT in text) and not Path(text).is_file()


def _load_trip_spec(text: str) -> Cycle:
    pieces = [p.strip() for p in text.split(TRIP_JOIN)]
    if len(pieces) > 1:
        if not all(pieces):
            raise HevRlError(f"trip {text!r}: an empty part; write parts as udds+hwfet+us06, "
                             f"allowed parts: {_allowed_parts_text()}")
        return trip_from_parts(pieces, key=f"trip {text!r}")
    base, _, count = text.partition(TRIP_REPEAT)
    cyc = load_cycle(base.strip())
    return repeat_cycle(cyc, check_repeat(count.strip(), key=f"trip {text!r}: repeat"))


def load_cycle(name: str | Path) -> Cycle:
    """A cycle by config name (wltp_c3, udds, hwfet, us06, nedc, trip), FASTSim file name, real
    trace (`cmap/4107032_1/2007-05-23`, `longhaul/1`, `tsdc/42648`), CSV path, or trip spec
    (`udds+hwfet+us06`, `wltp_c3*4`)."""
    text = str(name)
    if _is_trip_spec(text):
        return _load_trip_spec(text)
    if text in cycle_names():
        return cycle_from_config(load_cycle_config(text))
    if text.endswith(".csv") or Path(text).is_file():
        return read_csv_cycle(text)
    if text in fastsim_cycle_names():
        return fastsim_cycle(text)
    if is_real_name(text):
        return real_cycle(text)
    allowed = cycle_names() + fastsim_cycle_names()
    raise HevRlError(
        f"unknown cycle {text!r}{closest(text, allowed)}; allowed: {', '.join(cycle_names())}, "
        f"a FASTSim cycle ({', '.join(fastsim_cycle_names())}), a real trace "
        "(cmap/<vehicle>/<day>, longhaul/<k>, tsdc/42648: hev-rl cycles), a CSV path or a trip "
        "(udds+hwfet+us06, wltp_c3*4)"
    )


def real_cycle(name: str, rules: GpsRules | None = None, label: str | None = None) -> Cycle:
    """A real trace (hev_rl/sim/real.py: a GPS day, a long-haul leg, the TSDC trip) by name, read
    by `rules` (default: conf/cycle/real.yaml's), as a cycle named `label` (default: its name)."""
    trace = real_trace(name, rules)
    return Cycle(label or name, trace.time_s, trace.speed_mps, trace.grade)


def cycle_from_config(cfg) -> Cycle:
    """Build the cycle a `conf/cycle/*.yaml` node describes (keys: name, source, file/path or
    parts, crop_s, repeat), driven `repeat` times in a row."""
    base = _base_cycle_from_config(cfg)
    if cfg.get("crop_s") is not None:
        base = crop_seconds(base, cfg.get("crop_s"), str(cfg.get("name") or base.name))
    # A config saved before `repeat` existed drives its cycle once.
    repeat = cfg.get("repeat")
    return base if repeat is None else repeat_cycle(base, check_repeat(repeat))


def crop_cycle(cyc: Cycle, start: int, stop: int, name: str | None = None) -> Cycle:
    """Samples [start, stop) of a cycle, with its time shifted to start at 0 (named
    `name[start:stop]` unless given a name)."""
    return Cycle(name or f"{cyc.name}[{start}:{stop}]", cyc.time_s[start:stop] - cyc.time_s[start],
                 cyc.speed_mps[start:stop], cyc.grade[start:stop])


def crop_seconds(cyc: Cycle, window: Any, name: str) -> Cycle:
    """The samples of `cyc` from time t0 to t1 (both included; `window` = [t0, t1] in s): a phase
    of a cycle (cycle.crop_s)."""
    try:
        t0, t1 = (float(t) for t in window)
    except (TypeError, ValueError):
        raise HevRlError(f"cycle.crop_s={window!r}: must be [start_s, end_s]") from None
    start = int(np.searchsorted(cyc.time_s, t0, side="left"))
    stop = int(np.searchsorted(cyc.time_s, t1, side="right"))
    if not (0 <= t0 < t1) or stop - start < 2:
        raise HevRlError(f"cycle.crop_s={window!r}: must be [start_s, end_s] with 0 <= start_s "
                         f"< end_s, within {cyc.name}'s 0-{cyc.time_s[-1]:g} s")
    return crop_cycle(cyc, start, stop, name)


def _base_cycle_from_config(cfg) -> Cycle:
    source = cfg.get("source")
    name = cfg.get("name") or "cycle"
    if source == "fastsim":
        if not cfg.get("file"):
            raise HevRlError("cycle=fastsim needs cycle.file=NAME, a cycle bundled with FASTSim "
                             "(or give it directly: cycle=NAME; the names: hev-rl cycles)")
        cyc = fastsim_cycle(str(cfg.get("file")))
        name = cfg.get("name") or cyc.name
        return Cycle(name, cyc.time_s, cyc.speed_mps, cyc.grade)
    if source == "nedc":
        cyc = nedc()
        return Cycle(name, cyc.time_s, cyc.speed_mps, cyc.grade)
    if source == "csv":
        path = cfg.get("path")
        if not path:
            raise HevRlError("cycle=custom needs cycle.path=FILE (a CSV with time_s,speed_mps)")
        return read_csv_cycle(path, name=Path(str(path)).stem if name == "custom" else name)
    if source == "real":
        trace = cfg.get("trace")
        if not trace:
            raise HevRlError("cycle=real needs cycle.trace=NAME, e.g. cmap/4107032_1/2007-05-23 "
                             "(or give it directly: cycle=NAME; the names: hev-rl cycles)")
        return real_cycle(str(trace), GpsRules.from_config(cfg), str(cfg.get("name") or trace))
    if source == "trip":
        parts = cfg.get("parts")
        return trip_from_parts(list(parts) if hasattr(parts, "__iter__") and not isinstance(
            parts, str) else parts, name=None if name == "trip" else name)
    raise HevRlError(f"cycle.source={source!r} is not one of fastsim, nedc, csv, real, trip")

