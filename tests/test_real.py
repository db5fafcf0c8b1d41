"""Real driving (hev_rl/sim/real.py): the GPS loader's rules on hand-made records, FASTSim's days
against the survey's own trip table, and the split by vehicle."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hev_rl.errors import HevRlError
from hev_rl.sim import real
from hev_rl.sim.cycle import real_cycle
from hev_rl.sim.real import GpsRules, clean_gps_trace, read_gps_day

RULES = GpsRules(key_off_gap_s=300.0, key_off_stop_s=10.0, max_moving_gap_s=30.0,
                 max_accel_mps2=5.0, max_decel_mps2=10.0, min_day_km=2.0)


def test_a_short_gap_at_rest_is_a_stop_filled_with_zeros():
    t, v, rep = clean_gps_trace([0, 1, 21, 22], [3.0, 0.0, 0.0, 2.0], RULES)
    assert np.array_equal(t, np.arange(23.0))
    assert np.array_equal(v, [3.0, *[0.0] * 21, 2.0])
    assert (rep.stops_filled, rep.key_offs, rep.moving_gaps) == (1, 0, 0)


def test_a_long_gap_at_rest_is_a_key_off_shortened_to_the_set_stop():
    t, v, rep = clean_gps_trace([0, 1, 3601, 3602], [3.0, 0.0, 0.0, 2.0], RULES)
    # 3600 s parked -> a 10 s stop: the samples after it shift back by 3590 s
    assert np.array_equal(t, np.arange(13.0))
    assert v[-1] == 2.0 and not v[1:-1].any()
    assert rep.key_offs == 1 and rep.key_off_removed_s == 3590.0 and rep.stops_filled == 0


def test_the_key_off_threshold_is_the_rule_given():
    rules = GpsRules(**{**RULES.__dict__, "key_off_gap_s": 30.0})
    _, _, rep = clean_gps_trace([0, 1, 41, 42], [3.0, 0.0, 0.0, 2.0], rules)
    assert rep.key_offs == 1 and rep.key_off_removed_s == 30.0


def test_a_gap_while_moving_is_interpolated_linearly_at_1_hz():
    t, v, rep = clean_gps_trace([0, 1, 16, 17], [10.0, 10.0, 13.0, 13.0], RULES)
    assert np.array_equal(t, np.arange(18.0))
    assert np.allclose(v[1:17], 10.0 + 3.0 * np.arange(16) / 15)
    assert (rep.moving_gaps, rep.moving_gap_s) == (1, 15.0)


def test_a_gap_while_moving_beyond_the_limit_is_an_error_naming_its_line():
    with pytest.raises(HevRlError, match=r"day.csv, line 5: a gap of 45 s .*max_moving_gap_s=30"):
        clean_gps_trace([0, 1, 2, 47], [5.0, 5.0, 5.0, 6.0], RULES, where="day.csv",
                        lines=np.array([2, 3, 4, 5]))


def test_a_spike_is_replaced_by_its_neighbours_mean_and_counted():
    speeds = [10.0, 10.0, 30.0, 10.0, 10.0]
    t, v, rep = clean_gps_trace(np.arange(5.0), speeds, RULES)
    assert np.array_equal(v, [10.0] * 5)
    assert (rep.spikes, rep.limited) == (1, 0)
    # a dip too
    _, v, rep = clean_gps_trace(np.arange(5.0), [20.0, 20.0, 0.0, 20.0, 20.0], RULES)
    assert np.array_equal(v, [20.0] * 5) and rep.spikes == 1


def test_an_impossible_launch_is_lowered_to_the_limit_never_raised():
    t, v, rep = clean_gps_trace(np.arange(5.0), [0.0, 12.0, 12.0, 12.0, 12.0], RULES)
    assert np.array_equal(v, [0.0, 5.0, 10.0, 12.0, 12.0])
    assert rep.limited == 2 and rep.spikes == 0
    # and a stop from 30 m/s in one second: the speeds before it come down at 10 m/s2
    _, v, rep = clean_gps_trace(np.arange(5.0), [30.0, 30.0, 30.0, 30.0, 0.0], RULES)
    assert np.array_equal(v, [30.0, 30.0, 20.0, 10.0, 0.0]) and rep.limited == 2
    assert np.all(np.diff(v) <= RULES.max_accel_mps2) and np.all(-np.diff(v) <= RULES.max_decel_mps2)


def test_a_missing_speed_is_dropped_counted_and_its_gap_filled():
    t, v, rep = clean_gps_trace(np.arange(4.0), [4.0, np.nan, 6.0, 6.0], RULES)
    assert np.array_equal(t, np.arange(4.0)) and np.allclose(v, [4.0, 5.0, 6.0, 6.0])
    assert rep.missing_speeds == 1 and rep.moving_gaps == 1


def test_a_negative_speed_is_an_error_naming_its_line():
    with pytest.raises(HevRlError, match=r"day.csv, line 3: speed -1 m/s is negative"):
        clean_gps_trace([0, 1, 2], [0.0, -1.0, 0.0], RULES, where="day.csv",
                        lines=np.array([2, 3, 4]))


def test_times_that_do_not_increase_are_an_error():
    with pytest.raises(HevRlError, match=r"sample 2: the time does not increase"):
        clean_gps_trace([0, 1, 1], [0.0, 1.0, 0.0], RULES)


def _day_file(tmp_path, rows):
    path = tmp_path / "day.csv"
    frame = pd.DataFrame(rows, columns=["timestamp", "speed_mph"])
    frame.to_csv(path, index=False)
    return path


def test_a_day_file_is_read_by_its_timestamps_in_mph(tmp_path):
    rows = [("2007-05-23 06:00:00", "0"), ("2007-05-23 06:00:01", "4.47388"),
            ("2007-05-23 06:00:02", ""), ("2007-05-23 06:00:03", "4.47388"),
            ("2007-05-23 09:00:03", "0"), ("2007-05-23 09:00:04", "0")]
    with pytest.raises(HevRlError, match="key-off|gap"):
        read_gps_day(_day_file(tmp_path, rows), RULES)   # moving -> 3 h later at rest: a gap
    rows[4] = ("2007-05-23 06:00:04", "0")
    trace, rep = read_gps_day(_day_file(tmp_path, rows), RULES)
    assert np.allclose(trace.speed_mps[:4], [0.0, 2.0, 2.0, 2.0], atol=1e-5)
    # 06:00:04 -> 09:00:04 at rest: a key-off, 10 s in the trace
    assert rep.missing_speeds == 1 and rep.key_offs == 1
    assert np.array_equal(trace.time_s, np.arange(15.0))


@pytest.mark.parametrize(("cell", "field", "message"), [
    ("timestamp", "23/05/2007 06:00", r"line 3: timestamp .* is not YYYY-mm-dd HH:MM:SS"),
    ("speed_mph", "fast", r"line 3: speed_mph='fast' is not a number"),
])
def test_a_bad_cell_in_a_day_file_is_named_by_line(tmp_path, cell, field, message):
    rows = [["2007-05-23 06:00:00", "0"], ["2007-05-23 06:00:01", "1"]]
    rows[1][0 if cell == "timestamp" else 1] = field
    with pytest.raises(HevRlError, match=message):
        read_gps_day(_day_file(tmp_path, rows), RULES)


def test_a_day_file_without_its_columns_is_refused(tmp_path):
    path = tmp_path / "day.csv"
    path.write_text("time,speed\n0,0\n1,1\n")
    with pytest.raises(HevRlError, match="no column 'timestamp'"):
        read_gps_day(path, RULES)


def test_fastsims_days_keep_the_surveys_distance_at_1_hz():
    """Each day, cleaned, drives the distance the survey's trips.csv gives for that day's trips
    (to 1e-9: the survey integrates its 15-s dropouts as straight lines, as the loader fills
    them); every step is 1 s and within the rate limits."""
    days = real.cmap_days()
    assert len(days) == 45
    for name in days:
        vehicle, day = name.split("/")[1:]
        trips = pd.read_csv(real.cmap_folder() / vehicle / "trips.csv")
        km_survey = trips[trips.start_ts.str.startswith(day)].distance_total.sum() * 1.609344
        cyc = real_cycle(name)
        v = cyc.speed_mps
        km = float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(cyc.time_s))) / 1000.0
        assert km == pytest.approx(km_survey, rel=1e-9), name
        assert np.all(np.diff(cyc.time_s) == 1.0), name
        assert np.diff(v).max() <= RULES.max_accel_mps2 and -np.diff(v).max() <= RULES.max_decel_mps2


def test_long_haul_legs_end_at_rest_and_keep_the_recorded_grade():
    legs = real.longhaul_legs()
    raw = real._longhaul_raw()
    assert len(legs) >= 2
    for k, (start, stop) in enumerate(legs, start=1):
        cyc = real_cycle(f"longhaul/{k}")
        assert cyc.speed_mps[0] == 0.0 and cyc.speed_mps[-1] == 0.0
        assert np.array_equal(cyc.grade, raw.grade[start:stop]) and np.abs(cyc.grade).max() > 0
    with pytest.raises(HevRlError, match="unknown long-haul leg"):
        real_cycle(f"longhaul/{len(legs) + 1}")
    # the leg is the file's samples: FASTSim's own reader gives the same
    from hev_rl.sim.cycle import fastsim_cycle

    whole = fastsim_cycle("longHaulDriveCycle")
    start, stop = legs[0]
    assert np.array_equal(real_cycle("longhaul/1").speed_mps, whole.speed_mps[start:stop])


def test_the_split_is_disjoint_by_vehicle_covers_the_corpus_and_is_the_seeded_draw():
    conf = real.split_config()
    days = real.cmap_days()
    drawn = real.draw_split(days, conf["seed"], conf["test_share"], conf["validation_share"])
    assert drawn == {name: conf[name] for name in real.SPLITS}       # stable: the listed draw
    assert drawn == real.draw_split(days, conf["seed"], conf["test_share"], conf["validation_share"])
    vehicles = {name: {real.cmap_vehicle(d) for d in conf[name]} for name in real.SPLITS}
    assert not vehicles["train"] & vehicles["test"]
    assert not vehicles["train"] & vehicles["validation"]
    assert not vehicles["validation"] & vehicles["test"]
    assert sorted(sum((conf[name] for name in real.SPLITS), [])) == sorted(days)
    assert len(conf["test"]) >= len(days) / 3
    assert real.split_days("test") == conf["test"]
    with pytest.raises(HevRlError, match="unknown split"):
        real.split_days("holdout")


def test_an_unknown_day_suggests_the_nearest():
    with pytest.raises(HevRlError, match="did you mean cmap/4107032_1/2007-05-2"):
        real_cycle("cmap/4107032_1/2007-05-32")


# --- real traces wherever a cycle is named, and training on real days ---------------------------

def test_a_real_trace_is_a_cycle_name_for_load_cycle_configs_and_trips():
    from hev_rl.config import compose
    from hev_rl.sim.cycle import cycle_from_config, load_cycle

    name = "cmap/4107032_1/2007-05-27"
    direct = real_cycle(name)
    assert np.array_equal(load_cycle(name).speed_mps, direct.speed_mps)
    cfg = compose("simulate", [f"cycle={name}"])
    assert cfg.cycle.source == "real" and cfg.cycle.trace == name
    built = cycle_from_config(cfg.cycle)
    assert built.name == name and np.array_equal(built.speed_mps, direct.speed_mps)
    # a rule is an override: a key-off from 60 s on shortens the day further
    stricter = cycle_from_config(compose("simulate", [f"cycle={name}",
                                                      "cycle.key_off_gap_s=60"]).cycle)
    assert stricter.duration_s < direct.duration_s
    assert stricter.distance_km == pytest.approx(direct.distance_km, rel=1e-12)
    trip = load_cycle(f"{name}+longhaul/3")
    assert len(trip) == len(direct) + len(real_cycle("longhaul/3")) - 1


def test_a_bad_rule_or_an_unknown_day_is_a_one_line_error(tmp_path, monkeypatch):
    from test_bad_input import assert_refused

    monkeypatch.chdir(tmp_path)
    assert_refused(["simulate", "cycle=cmap/4107032_1/2007-13-01"], "unknown GPS day", tmp_path)
    assert_refused(["simulate", "cycle=cmap/4107032_1/2007-05-27", "cycle.max_accel_mps2=0"],
                   "cycle.max_accel_mps2 and cycle.max_decel_mps2 must be > 0", tmp_path)
    assert_refused(["simulate", "cycle=real"], "cycle=real needs cycle.trace=NAME", tmp_path)


def test_a_window_between_stops_starts_and_ends_at_rest_and_is_a_piece_of_the_day():
    import re

    from hev_rl.sim.augment import crop_between_stops

    cyc = real_cycle("cmap/4107032_1/2007-05-22")
    rng = np.random.default_rng(0)
    lengths = []
    for _ in range(50):
        part = crop_between_stops(cyc, 600.0, 1800.0, rng)
        start, stop = (int(x) for x in re.search(r"\[(\d+):(\d+)\]$", part.name).groups())
        assert np.array_equal(part.speed_mps, cyc.speed_mps[start:stop])
        assert part.speed_mps[0] == 0.0 and part.speed_mps[-1] == 0.0
        assert part.duration_s >= 600.0
        lengths.append(part.duration_s)
    assert len(set(lengths)) > 10          # drawn, not one window
    short = real_cycle("tsdc/42648")  # 300 s: at most min_s, returned whole
    assert crop_between_stops(short, 600.0, 1800.0, rng) is short


def test_training_on_real_days_draws_only_the_splits_days():
    from hev_rl.sim.augment import make_cycle_sampler
    from hev_rl.sim.cycle import load_cycle

    base = load_cycle("wltp_c3")
    sampler = make_cycle_sampler(base, {"enabled": True, "days": "train"})
    rng = np.random.default_rng(1)
    names = {sampler(rng).name for _ in range(40)}
    assert names <= set(real.split_days("train")) and len(names) > 5
    assert not names & set(real.split_days("test"))
    cropped = make_cycle_sampler(base, {"enabled": True, "days": "train",
                                        "stop_crop_s": [900, 1800]})
    for _ in range(10):
        cyc = cropped(rng)
        assert cyc.speed_mps[0] == 0.0 and cyc.speed_mps[-1] == 0.0
    with pytest.raises(HevRlError, match="train.cycle_augment.days: unknown split 'holdout'"):
        make_cycle_sampler(base, {"enabled": True, "days": "holdout"})
    with pytest.raises(HevRlError, match="days and trip_parts both"):
        make_cycle_sampler(base, {"enabled": True, "days": "train", "trip_parts": ["udds"]})
    with pytest.raises(HevRlError, match="stop_crop_s"):
        make_cycle_sampler(base, {"enabled": True, "stop_crop_s": [10, 5]})


def test_simulate_on_a_gps_day_writes_one_run_folder(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from hev_rl.cli import app

    monkeypatch.chdir(tmp_path)
    out = CliRunner().invoke(app, ["simulate", "cycle=cmap/4107032_1/2007-05-27", "--json"])
    assert out.exit_code == 0, out.output
    runs = list((tmp_path / "outputs" / "simulate").iterdir())
    assert len(runs) == 1 and runs[0].name.startswith("prius__cmap-4107032_1-2007-05-27__")
    assert (runs[0] / "run.json").is_file()


def test_the_real_preset_trains_on_windows_of_training_days_and_evaluates_on_a_validation_day():
    from omegaconf import OmegaConf

    from hev_rl.config import compose
    from hev_rl.sim.augment import make_cycle_sampler
    from hev_rl.sim.cycle import cycle_from_config

    cfg = compose("train", ["experiment=cs_real"])
    base = cycle_from_config(cfg.cycle)
    assert base.name in real.split_days("validation")
    sampler = make_cycle_sampler(base, OmegaConf.to_container(cfg.train.cycle_augment))
    rng = np.random.default_rng(0)
    train_days = real.split_days("train")
    for _ in range(20):
        cyc = sampler(rng)
        assert cyc.name.split("[")[0] in train_days
        assert cyc.speed_mps[0] == 0.0 and cyc.speed_mps[-1] == 0.0
    # A-ECMS is calibrated on training days only
    parts = str(cfg.reward.aecms_fit_cycle).split("+")
    assert parts and set(parts) <= set(train_days)


def test_the_real_presets_a_ecms_is_calibrated_on_windows_of_training_days_as_its_episodes_are():
    from omegaconf import OmegaConf

    from hev_rl.config import compose
    from hev_rl.controllers.aecms import calibration_cycles
    from hev_rl.resolve import aecms_settings, resolve_cycle, reward_aecms_settings

    cfg = compose("train", ["experiment=cs_real"])
    settings = reward_aecms_settings(OmegaConf.to_container(cfg.reward, resolve=True))
    library = aecms_settings()
    assert settings["fit_cycle"] == cfg.reward.aecms_fit_cycle
    # the keys it names replace the library's; the rest (count, seed) are the library's
    assert settings["variants"] == {**library["variants"], "days": "train",
                                    "stop_crop_s": list(cfg.train.cycle_augment.stop_crop_s),
                                    "crop_min_fraction": 1.0}
    # and its kinetic shares replace the library's grid, which they extend
    grid = list(cfg.reward.aecms_soc_ref_kinetic_grid)
    assert settings["soc_ref_kinetic_grid"] == grid
    assert set(library["soc_ref_kinetic_grid"]) < set(grid)
    assert {k: v for k, v in settings.items() if k != "variants"} == {
        **{k: v for k, v in library.items() if k != "variants"},
        "fit_cycle": settings["fit_cycle"], "soc_ref_kinetic_grid": grid}
    fit = resolve_cycle(settings["fit_cycle"])
    cycles = calibration_cycles(fit, settings)
    assert len(cycles) == 1 + library["variants"]["count"] and cycles[0] is fit
    train_days = real.split_days("train")
    min_s = float(cfg.train.cycle_augment.stop_crop_s[0])
    days = set()
    for cyc in cycles[1:]:
        day = cyc.name.split("[")[0]  # a crop of the joined fit days would not be a day's name
        assert day in train_days
        days.add(day)
        assert cyc.speed_mps[0] == 0.0 and cyc.speed_mps[-1] == 0.0
        assert cyc.duration_s >= min_s or cyc.duration_s == resolve_cycle(day).duration_s
    assert len(days) > 2  # more of the training days than the two fit days
    # the same cycles every call (seeded)
    again = calibration_cycles(fit, settings)
    assert [c.name for c in again] == [c.name for c in cycles]


def test_reward_aecms_variants_refuses_a_key_that_names_no_setting():
    from hev_rl.resolve import reward_aecms_settings

    assert reward_aecms_settings({"aecms_fit_cycle": None, "aecms_variants": None,
                                  "aecms_soc_ref_kinetic_grid": None}) is None
    with pytest.raises(HevRlError, match=r"reward.aecms_variants: unknown key\(s\) \['counts'\]"):
        reward_aecms_settings({"aecms_variants": {"counts": 3}})


def test_reward_aecms_soc_ref_kinetic_grid_replaces_the_librarys_and_is_range_checked():
    from hev_rl.resolve import aecms_settings, reward_aecms_settings

    settings = reward_aecms_settings({"aecms_soc_ref_kinetic_grid": [0, 0.5, 1]})
    assert settings == {**aecms_settings(), "soc_ref_kinetic_grid": [0.0, 0.5, 1.0]}
    for bad in ([0.5, 1.5], [-0.1], [], "0.5", [True]):
        with pytest.raises(HevRlError, match="reward.aecms_soc_ref_kinetic_grid=.*: must be a "
                                             "non-empty list of shares"):
            reward_aecms_settings({"aecms_soc_ref_kinetic_grid": bad})


def test_the_rewards_aecms_fit_cycle_variants_and_kinetic_grid_are_what_a_ecms_is_calibrated_on(
        monkeypatch):
    import hev_rl.resolve as resolve

    seen = {}

    def calibrated(veh, trip, settings=None, overrides=()):
        settings = settings or resolve.aecms_settings()
        seen["fit_cycle"], seen["variants"] = settings["fit_cycle"], settings["variants"]
        seen["kinetic"] = settings["soc_ref_kinetic_grid"]
        raise RuntimeError("calibrated")

    monkeypatch.setattr(resolve, "aecms_calibration", calibrated)
    veh = resolve.resolve_vehicle("prius")
    env = resolve.env_settings({"init_soc": "cs"})
    library = resolve.aecms_settings()
    windows = {"days": "train", "stop_crop_s": [1200, 2400], "crop_min_fraction": 1.0}
    grid = library["soc_ref_kinetic_grid"]
    for fit, variants, kinetic, expected, expected_variants, expected_kinetic in (
            (None, None, None, library["fit_cycle"], library["variants"], grid),
            ("cmap/4109114_1/2007-05-19", None, None, "cmap/4109114_1/2007-05-19",
             library["variants"], grid),
            (None, windows, None, library["fit_cycle"], {**library["variants"], **windows}, grid),
            (None, None, [0.5, 1.0], library["fit_cycle"], library["variants"], [0.5, 1.0])):
        with pytest.raises(RuntimeError, match="calibrated"):
            resolve.resolve_reward(veh, real_cycle("tsdc/42648"),
                                   {"type": "equivalent_fuel", "equivalence_factor": "aecms",
                                    "aecms_fit_cycle": fit, "aecms_variants": variants,
                                    "aecms_soc_ref_kinetic_grid": kinetic}, env, 0.3)
        assert seen["fit_cycle"] == expected
        assert seen["variants"] == expected_variants
        assert seen["kinetic"] == expected_kinetic
