"""`hev-rl train`: a short run end to end, determinism, Ctrl-C and resume, bad input."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from typer.testing import CliRunner

from hev_rl.cli import app
from hev_rl.config import compose
from hev_rl.train import METRIC_COLUMNS, TrainingInterrupted, train

runner = CliRunner()
REQUIRED_COLUMNS = ["episode", "train_return", "total_kwh", "fuel_kwh", "ess_kwh", "final_soc",
                    "max_speed_miss_mps", "wall_s"]


def quick(short_cycle: Path, run_dir: Path, *extra: str) -> list[str]:
    return [f"cycle={short_cycle}", "agent.learning_starts=50", "agent.batch_size=32",
            "train.progress=false", f"run_dir={run_dir}", *extra]


def metrics(run_dir: Path) -> pd.DataFrame:
    return pd.read_csv(run_dir / "metrics.csv")


def test_200_step_training_run_writes_the_run_folder(short_cycle, tmp_path):
    out = runner.invoke(app, ["train", *quick(short_cycle, tmp_path / "run", "train.episodes=1")])
    assert out.exit_code == 0, out.output
    run = Path(out.stdout.strip().splitlines()[-1])
    assert run == tmp_path / "run"
    frame = metrics(run)
    assert list(frame.columns[:8]) == REQUIRED_COLUMNS and list(frame.columns) == METRIC_COLUMNS
    assert len(frame) == 1 and frame.env_steps.iloc[0] == 200 and frame.updates.iloc[0] == 151
    assert frame.total_kwh.iloc[0] == pytest.approx(frame.fuel_kwh.iloc[0] + frame.ess_kwh.iloc[0])
    for name in ("config.yaml", "learning_curve.png", "evaluation.png", "eval_traces.csv",
                 "checkpoints/episode_1.pt", "checkpoints/final.pt", "checkpoints/last.pt"):
        assert (run / name).is_file(), name
    state = torch.load(run / "checkpoints" / "final.pt", weights_only=True)
    assert {"agent", "buffer", "torch_rng", "noise_rng", "env", "loop"} <= set(state)
    assert state["vehicle"]["db_id"] == 12


def test_same_seed_same_metrics(short_cycle, tmp_path):
    runs = [train(compose("train", quick(short_cycle, tmp_path / f"r{k}", "train.episodes=2")))
            for k in range(2)]
    a, b = (metrics(r).drop(columns="wall_s") for r in runs)
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    other = train(compose("train", quick(short_cycle, tmp_path / "r2", "train.episodes=2",
                                         "seed=1")))
    assert not metrics(other).drop(columns="wall_s").equals(a)


@pytest.mark.slow  # 10-25 s: kept out of the 4-minute default run
def test_interrupt_and_resume_continue_step_for_step(short_cycle, tmp_path):
    full = train(compose("train", quick(short_cycle, tmp_path / "full", "train.episodes=3")))
    stopped = tmp_path / "stopped"
    with pytest.raises(TrainingInterrupted) as info:
        train(compose("train", quick(short_cycle, stopped, "train.episodes=3",
                                     "train.interrupt_at_step=330")))
    assert (info.value.episode, info.value.step) == (2, 130)
    assert len(metrics(stopped)) == 1  # episode 1 finished before the interruption
    resume = [f"train.resume={stopped}", "train.progress=false"]
    train(compose("train", resume), resume)
    pd.testing.assert_frame_equal(metrics(full).drop(columns="wall_s"),
                                  metrics(stopped).drop(columns="wall_s"), check_exact=True)


@pytest.mark.slow  # 6-11 s each: kept out of the 4-minute default run (2 cores, a job beside)
@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["sigint", "sigterm"])
def test_ctrl_c_saves_and_says_how_to_resume(short_cycle, tmp_path, stop):
    """A real SIGINT (Ctrl-C) or SIGTERM (timeout, a container stop, a batch scheduler) to a
    training process: checkpoint and metrics saved, exit 130, the resume command said."""
    run = tmp_path / "stopped"
    cmd = [sys.executable, "-m", "hev_rl.cli", "train",
           *quick(short_cycle, run, "train.episodes=200")]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # wait on the state (an episode done), not on a time: a busy machine only makes it later
    while not (run / "metrics.csv").exists() and proc.poll() is None:
        time.sleep(0.2)
    assert (run / "metrics.csv").exists(), "training ended before an episode: " + proc.stderr.read()
    proc.send_signal(stop)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert f"hev-rl train train.resume={run}" in stderr
    assert "Traceback" not in stderr
    assert stdout.strip().splitlines()[-1] == str(run)
    assert (run / "checkpoints" / "last.pt").is_file()
    assert len(metrics(run)) >= 1


@pytest.mark.parametrize(("args", "message"), [
    (["agent.foo=1"], "unknown config key 'agent.foo'"),
    (["reward.a1=-1"], "reward.a1=-1: must be a finite number >= 0"),
    (["reward.a2_per_mps=-5"], "reward.a2_per_mps=-5: must be a finite number >= 0"),
    (["env.observe_powertrain=maybe"], "env.observe_powertrain='maybe': allowed true, false"),
    (["agent.gamma=2"], "agent.gamma=2: must be in [0, 1]"),
    (["train.episodes=0"], "train.episodes=0: must be a positive integer"),
    (["train.eval_every_episodes=0"], "train.eval_every_episodes=0: must be a positive integer"),
    (["agent.replay.type=fancy"], "agent.replay.type='fancy': allowed prioritized, uniform"),
    (["env.action_map=cubic"], "env.action_map='cubic': allowed linear, deadband"),
    (["vehicle.db_id=1"], "Conv without both an engine and an electric drive"),
])
def test_bad_training_input(args, message, tmp_path):
    out = runner.invoke(app, ["train", *args, f"run_dir={tmp_path / 'x'}", "train.progress=false"])
    assert out.exit_code == 2, out.output
    assert message in out.stderr and "Traceback" not in out.output
    assert len(out.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()  # nothing written for a run that could not start


@pytest.mark.slow  # 10-25 s: kept out of the 4-minute default run
def test_resume_guards(short_cycle, tmp_path):
    run = tmp_path / "run"
    train(compose("train", quick(short_cycle, run, "train.episodes=1")))
    before = (run / "metrics.csv").read_bytes()
    # another vehicle's checkpoint in the run folder
    other = tmp_path / "other"
    train(compose("train", quick(short_cycle, other, "train.episodes=1", "vehicle=volt")))
    os.replace(other / "checkpoints" / "last.pt", run / "checkpoints" / "last.pt")
    out = runner.invoke(app, ["train", f"train.resume={run}"])
    assert out.exit_code == 2 and "is of another vehicle: 2016 CHEVROLET Volt" in out.stderr
    # a corrupt checkpoint
    (run / "checkpoints" / "last.pt").write_bytes(b"not a checkpoint")
    out = runner.invoke(app, ["train", f"train.resume={run}"])
    assert out.exit_code == 2 and "is corrupt or not an hev-rl checkpoint" in out.stderr
    # changing the run's identity when resuming
    out = runner.invoke(app, ["train", f"train.resume={run}", "vehicle=i3"])
    assert out.exit_code == 2 and "when resuming only train.episodes" in out.stderr
    # a run folder that exists is never overwritten
    out = runner.invoke(app, ["train", *quick(short_cycle, run)])
    assert out.exit_code == 2 and "already exists and is not empty" in out.stderr
    assert (run / "metrics.csv").read_bytes() == before


@pytest.mark.slow  # 10-25 s: kept out of the 4-minute default run
def test_training_on_generated_cycles_and_resuming_one(short_cycle, tmp_path, stop_and_resume):
    """With the cycle generator on, each episode drives its own variant; evaluation stays on
    the training cycle; an interrupted run resumes on the same variant."""
    augment = ["train.cycle_augment.enabled=true", "train.cycle_augment.crop_min_fraction=0.6",
               "train.cycle_augment.speed_noise_std_mps=0.5", "train.episodes=3"]
    full = train(compose("train", quick(short_cycle, tmp_path / "full", *augment)))
    steps = metrics(full).env_steps.tolist()
    assert steps[0] < 200 and len(set(pd.Series(steps).diff().dropna())) > 1  # crops vary
    stopped = tmp_path / "stopped"
    stop_and_resume(quick(short_cycle, stopped, *augment), at_step=steps[0] + 20)
    pd.testing.assert_frame_equal(metrics(full).drop(columns="wall_s"),
                                  metrics(stopped).drop(columns="wall_s"), check_exact=True)


def test_per_beta_anneals_to_one_over_episodes_of_any_length(short_cycle, tmp_path, monkeypatch):
    """PER's progress is counted in episodes: it ends at 1 when the generator's crops make the
    episodes shorter than the cycle, and rises steadily through the run."""
    from hev_rl.agent.replay import PrioritizedReplayBuffer

    seen: list[float] = []
    original = PrioritizedReplayBuffer.sample

    def recording(self, batch_size, progress):
        seen.append(progress)
        return original(self, batch_size, progress)

    monkeypatch.setattr(PrioritizedReplayBuffer, "sample", recording)
    augment = ["train.cycle_augment.enabled=true", "train.cycle_augment.crop_min_fraction=0.5",
               "train.episodes=3"]
    run = train(compose("train", quick(short_cycle, tmp_path / "run", *augment)))
    assert metrics(run).env_steps.iloc[-1] < 3 * 200          # the crops did shorten episodes
    assert seen[-1] == pytest.approx(1.0, abs=1e-12)
    assert np.all(np.diff(seen) > 0) and 0 < seen[0] < 1
