"""Shared fixtures: FASTSim 2.1.5 reference runs (cached per session) and quiet logging."""

from __future__ import annotations

import functools
import logging

import numpy as np
import pytest
import torch

# One torch thread per test process, as training uses (train.torch_threads): with pytest-xdist's
# two workers on two cores, torch's default of a thread per core oversubscribes them, and beside
# another CPU-bound job its spinning threads made the gradient tests 10-20 x slower.
torch.set_num_threads(1)


@functools.cache
def fastsim_run(db_id: int, cycle_file: str, init_soc: float | None):
    """FASTSim's own Python `SimDrive` on a DB vehicle and a bundled cycle."""
    logging.getLogger("fastsim").setLevel(logging.ERROR)
    from fastsim import cycle, simdrive, vehicle

    veh = vehicle.Vehicle.from_vehdb(db_id)
    cyc = cycle.Cycle.from_file(cycle_file)
    sd = simdrive.SimDrive(cyc, veh)
    sd.sim_drive(init_soc)
    dt = np.asarray(sd.cyc.dt_s)
    return {
        "fuel_kwh": float(np.sum(sd.fs_kw_out_ach * dt) / 3600),
        "ess_kwh": float(np.sum(sd.ess_kw_out_ach * dt) / 3600),
        "final_soc": float(sd.soc[-1]),
        "max_speed_miss_mps": float(sd.trace_miss_speed_mps),
        "energy_audit_error": float(sd.energy_audit_error),
        "traces": {
            "mps_ach": np.asarray(sd.mps_ach, dtype=float),
            "soc": np.asarray(sd.soc, dtype=float),
            "fc_kw_out": np.asarray(sd.fc_kw_out_ach, dtype=float),
            "fc_kw_in": np.asarray(sd.fc_kw_in_ach, dtype=float),
            "ess_kw_out": np.asarray(sd.ess_kw_out_ach, dtype=float),
            "mc_mech_kw_out": np.asarray(sd.mc_mech_kw_out_ach, dtype=float),
            "mc_elec_kw_in": np.asarray(sd.mc_elec_kw_in_ach, dtype=float),
            "trans_kw_out": np.asarray(sd.trans_kw_out_ach, dtype=float),
            "fric_brake_kw": np.asarray(sd.cyc_fric_brake_kw, dtype=float),
            "cur_max_trans_kw_out": np.asarray(sd.cur_max_trans_kw_out, dtype=float),
        },
        "min_soc": float(veh.min_soc),
    }


def write_cycle_head(folder, source: str, samples: int, name: str | None = None):
    """The first `samples` samples of a FASTSim cycle, written as a user CSV (a short cycle)."""
    import pandas as pd

    from hev_rl.sim.cycle import fastsim_cycle

    cyc = fastsim_cycle(source)
    path = folder / f"{name or source + str(samples - 1)}.csv"
    pd.DataFrame({"time_s": cyc.time_s[:samples], "speed_mps": cyc.speed_mps[:samples]}).to_csv(
        path, index=False)
    return path


@pytest.fixture(scope="session")
def stop_and_resume():
    """`run(overrides, at_step)`: train with `overrides` (which name the run_dir), stopped as by
    Ctrl-C at global step `at_step`, then resumed to the end."""
    def run(overrides: list[str], at_step: int) -> None:
        from hev_rl.config import compose
        from hev_rl.train import TrainingInterrupted, train

        run_dir = next(o.split("=", 1)[1] for o in overrides if o.startswith("run_dir="))
        with pytest.raises(TrainingInterrupted):
            train(compose("train", [*overrides, f"train.interrupt_at_step={at_step}"]))
        resume = [f"train.resume={run_dir}", "train.progress=false"]
        train(compose("train", resume), resume)
    return run


@pytest.fixture(scope="session")
def cycle_head():
    return write_cycle_head


@pytest.fixture(scope="session")
def short_cycle(tmp_path_factory):
    """The first 200 s of UDDS (its first hill): 200 steps per episode, for quick trainings."""
    return write_cycle_head(tmp_path_factory.mktemp("cycles"), "udds", 201)


@pytest.fixture(scope="session")
def fastsim_reference():
    return fastsim_run


@pytest.fixture(autouse=True)
def _isolate_outputs(tmp_path, monkeypatch):
    """Run every test in its own folder so that outputs/ of the checkout is never touched."""
    monkeypatch.chdir(tmp_path)


@pytest.fixture
def quick_aecms(monkeypatch):
    """A-ECMS calibrated on a small grid (one k, one kinetic share, two crops): the plumbing of
    `transfer --optimal` and the benchmarks at a few seconds, not the minute the default grid
    takes per vehicle (tests/test_aecms.py checks the calibration itself)."""
    from hev_rl import resolve

    full = resolve.aecms_settings()
    small = {**full, "soc_feedback_grid": [20.0], "soc_ref_kinetic_grid": [0.2],
             "start_weight_grid": [0.1, 0.3], "stop_weight_grid": [0.0, 0.3],
             "s0_coarse_points": 6, "s0_fine_points": 4,
             "variants": {**full["variants"], "count": 2},
             "trip": {**full["trip"], "scale_grid": [0.86], "soc_feedback_grid": [4.0]}}
    monkeypatch.setattr(resolve, "aecms_settings", lambda: small)
    return small
