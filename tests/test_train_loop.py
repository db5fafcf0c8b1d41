"""The training loop checked by behaviour (issue 12): what it stores at a cycle's end, that it
hands every update's TD errors to the buffer, the options it must honour, and resuming after a
real SIGINT (landing anywhere in a step: in the environment step, between the critic's and the
actor's update, in the evaluation, in a checkpoint write) or a SIGKILL, against the run that
was never stopped."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

import hev_rl.train as train_module
from hev_rl.agent.adam import Adam
from hev_rl.agent.ddpg import DDPG
from hev_rl.agent.noise import OrnsteinUhlenbeckNoise
from hev_rl.agent.replay import PrioritizedReplayBuffer, ReplayBuffer
from hev_rl.config import compose
from hev_rl.env import PowerSplitEnv
from hev_rl.train import TrainingInterrupted, train

STEPS = 60  # per episode: the first minute of UDDS
LEARNING_STARTS = 20
BATCH = 16


@pytest.fixture(scope="module")
def minute_cycle(tmp_path_factory, cycle_head):
    return cycle_head(tmp_path_factory.mktemp("cycles"), "udds", STEPS + 1)


def quick(cycle: Path, run_dir: Path, *extra: str) -> list[str]:
    return [f"cycle={cycle}", f"agent.learning_starts={LEARNING_STARTS}",
            f"agent.batch_size={BATCH}", "train.progress=false", f"run_dir={run_dir}",
            "train.episodes=2", *extra]


@pytest.fixture
def no_figures(monkeypatch):
    """The figures are the slowest part of a short run and are checked elsewhere."""
    monkeypatch.setattr(train_module, "_write_figures", lambda *args, **kwargs: None)


def metrics(run_dir: Path) -> pd.DataFrame:
    return pd.read_csv(run_dir / "metrics.csv").drop(columns="wall_s")


def final_agent(run_dir: Path) -> dict:
    return torch.load(run_dir / "checkpoints" / "final.pt", weights_only=True)["agent"]


def assert_same_run(run: Path, reference: Path) -> None:
    pd.testing.assert_frame_equal(metrics(run), metrics(reference), check_exact=True)
    ours, theirs = final_agent(run), final_agent(reference)
    for net in ("actor", "critic", "actor_target", "critic_target"):
        for name, value in theirs[net].items():
            assert torch.equal(ours[net][name], value), (net, name)
    assert ours["updates"] == theirs["updates"]


def test_loop_stores_truncation_unterminated_and_hands_every_td_error_to_the_buffer(
        minute_cycle, tmp_path, monkeypatch, no_figures):
    stored, updates, handed, buffers = [], [], [], []
    real_add, real_update = PrioritizedReplayBuffer.add, DDPG.update
    real_priorities = PrioritizedReplayBuffer.update_priorities
    real_step = PowerSplitEnv.step
    ends = []

    def add(self, obs, action, reward, next_obs, terminated, discount):
        stored.append((float(terminated), np.array(next_obs)))
        return real_add(self, obs, action, reward, next_obs, terminated, discount)

    def update(self, batch):
        out = real_update(self, batch)
        updates.append((batch.index.copy(), out["td_error"].copy()))
        return out

    def priorities(self, index, td_error):
        buffers.append(self)
        handed.append((np.array(index), np.array(td_error), len(updates)))
        return real_priorities(self, index, td_error)

    def step(self, action):
        out = real_step(self, action)
        ends.append((id(self), out[3]))  # truncated
        return out

    monkeypatch.setattr(PrioritizedReplayBuffer, "add", add)
    monkeypatch.setattr(DDPG, "update", update)
    monkeypatch.setattr(PrioritizedReplayBuffer, "update_priorities", priorities)
    monkeypatch.setattr(PowerSplitEnv, "step", step)
    run = train(compose("train", quick(minute_cycle, tmp_path / "run",
                                       "agent.updates_per_step=2")))
    # the cycle's end is a truncation: stored as not terminated (its next state bootstraps)
    training_env = ends[0][0]  # the evaluations step envs of their own
    ends = [end for env, end in ends if env == training_env]
    assert len(stored) == len(ends) == 2 * STEPS
    assert [k for k, end in enumerate(ends) if end] == [STEPS - 1, 2 * STEPS - 1]
    assert all(terminated == 0.0 for terminated, _ in stored)
    # two updates in every step from learning_starts on, each followed by its priorities
    learning_steps = 2 * STEPS - LEARNING_STARTS + 1
    assert len(updates) == 2 * learning_steps == metrics(run).updates.iloc[-1]
    assert len(handed) == len(updates)
    for k, ((index, td), (h_index, h_td, after)) in enumerate(zip(updates, handed, strict=True)):
        assert after == k + 1  # right after update k, before the next one
        np.testing.assert_array_equal(index, h_index)
        np.testing.assert_array_equal(td, h_td)
    # and the tree holds (|TD| + eps)^alpha of the last write to each slot
    buf = buffers[0]
    expected = {}
    for index, td in updates:
        for i, e in zip(index, td, strict=True):
            expected[int(i)] = (abs(float(e)) + buf.eps) ** buf.alpha
    slots = np.array(sorted(expected))
    np.testing.assert_allclose(buf.tree[slots], [expected[i] for i in slots], rtol=1e-6)


def test_uniform_replay_ou_noise_and_clipped_gradients_take_effect(minute_cycle, tmp_path,
                                                                    monkeypatch, no_figures):
    sampled, drawn, clipped = [], [], []
    real_sample, real_noise = ReplayBuffer.sample, OrnsteinUhlenbeckNoise.__call__
    real_clipped = DDPG._clipped  # both gradient paths (explicit and autograd) end here

    def sample(self, batch_size, progress=0.0):
        batch = real_sample(self, batch_size, progress)
        sampled.append((type(self), batch.weight.copy()))
        return batch

    def noise(self):
        drawn.append(self.state.copy())
        return real_noise(self)

    def gradients(self, grads):
        grads = real_clipped(self, grads)
        clipped.append(float(torch.linalg.vector_norm(torch.stack(
            [torch.linalg.vector_norm(g) for g in grads]))))
        return grads

    monkeypatch.setattr(ReplayBuffer, "sample", sample)
    monkeypatch.setattr(OrnsteinUhlenbeckNoise, "__call__", noise)
    monkeypatch.setattr(DDPG, "_clipped", gradients)
    train(compose("train", quick(minute_cycle, tmp_path / "run", "agent.replay.type=uniform",
                                 "agent.noise.type=ou", "agent.grad_clip=0.01")))
    assert sampled and all(kind is ReplayBuffer and np.all(w == 1.0) for kind, w in sampled)
    acting_steps = 2 * STEPS - LEARNING_STARTS
    assert len(drawn) == acting_steps
    # the OU state carries over from step to step within an episode (and restarts at 0)
    # zero exactly twice: the first noisy step of episode 1, and episode 2's first step
    assert sum(1 for state in drawn if np.all(state == 0.0)) == 2
    assert max(clipped) <= 0.01 * (1 + 1e-5)


# --- resuming after a real SIGINT --------------------------------------------------------------

def _sigint_on_call(monkeypatch, owner, name: str, call: int, before: bool = False) -> dict:
    """Wrap owner.name so that its `call`-th call sends this process a SIGINT (after the
    wrapped call, or before it): a Ctrl-C landing exactly there."""
    real = getattr(owner, name)
    count = {"n": 0, "sent": False}

    def wrapper(*args, **kwargs):
        count["n"] += 1
        hit = count["n"] == call
        if hit and before:
            count["sent"] = True
            os.kill(os.getpid(), signal.SIGINT)
        out = real(*args, **kwargs)
        if hit and not before:
            count["sent"] = True
            os.kill(os.getpid(), signal.SIGINT)
        return out

    monkeypatch.setattr(owner, name, wrapper)
    return count


# Where a SIGINT lands: the k-th call of a function inside a step. Adam.step is called twice per
# update (critic, then actor): an odd call is mid-update. The steps are drawn at random once
# (seeded, so a failure can be rerun).
_DRAW = random.Random(12)
LANDINGS = {
    "mid_update": (Adam, "step", 2 * _DRAW.randrange(5, 2 * STEPS - LEARNING_STARTS) + 1, False),
    "after_env_step": (PowerSplitEnv, "step", _DRAW.randrange(1, 2 * STEPS - 1), False),
    "in_evaluation": (train_module, "evaluate_policy", 1, True),
    "in_checkpoint_write": (train_module, "save_checkpoint", 1, True),
    "before_learning": (PowerSplitEnv, "step", _DRAW.randrange(1, LEARNING_STARTS), False),
    "last_step_of_a_run": (PowerSplitEnv, "step", 2 * STEPS, False),
}


@pytest.fixture(scope="module")
def uninterrupted(minute_cycle, tmp_path_factory):
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(train_module, "_write_figures", lambda *args, **kwargs: None)
        return train(compose("train", quick(minute_cycle, tmp_path_factory.mktemp("ref") / "run")))


@pytest.mark.parametrize("landing", [
    "mid_update", "after_env_step",
    *[pytest.param(name, marks=pytest.mark.slow) for name in
      ("in_evaluation", "in_checkpoint_write", "before_learning", "last_step_of_a_run")]])
def test_a_real_sigint_anywhere_in_a_step_resumes_as_if_never_stopped(
        landing, minute_cycle, uninterrupted, tmp_path, monkeypatch, no_figures):
    owner, name, call, before = LANDINGS[landing]
    run = tmp_path / "run"
    handler = signal.getsignal(signal.SIGINT)
    with monkeypatch.context() as patch:
        sent = _sigint_on_call(patch, owner, name, call, before)
        with pytest.raises(TrainingInterrupted):
            train(compose("train", quick(minute_cycle, run)))
    assert sent["sent"]
    assert signal.getsignal(signal.SIGINT) is handler  # handed back
    resume = [f"train.resume={run}", "train.progress=false"]
    train(compose("train", resume), resume)
    assert_same_run(run, uninterrupted)


def _cli_train(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hev_rl.cli", "train", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for(path: Path, proc: subprocess.Popen) -> None:
    """Until the file exists (an observable state, not a time), or the process ended."""
    while not path.exists() and proc.poll() is None:
        time.sleep(0.05)


OUTSIDE_EPISODES = 6  # episode 1 to time the machine by, then five to land a SIGINT in


@pytest.fixture(scope="module")
def uninterrupted_long(minute_cycle, tmp_path_factory):
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(train_module, "_write_figures", lambda *args, **kwargs: None)
        return train(compose("train", quick(minute_cycle, tmp_path_factory.mktemp("ref6") / "run",
                                            f"train.episodes={OUTSIDE_EPISODES}")))


@pytest.mark.slow
def test_sigint_from_outside_at_random_moments_then_resume(minute_cycle, uninterrupted_long,
                                                           tmp_path, no_figures):
    """Ctrl-C sent by another process at random moments after the first episode. The moment is
    a random share of two episodes' time, timed on this machine by the first episode's own
    wall_s (its metrics.csv row): the later episodes, with the learner running, take longer
    than the first, so the signal lands within episodes 2-4 of 6 on a fast or a slow machine."""
    draw = random.Random(7)
    in_the_loop = 0
    for attempt in range(3):
        run = tmp_path / f"run{attempt}"
        proc = _cli_train(*quick(minute_cycle, run, f"train.episodes={OUTSIDE_EPISODES}"))
        # metrics.csv appears at episode 1's end, before its checkpoint: the loop is running
        _wait_for(run / "metrics.csv", proc)
        episode_s = float(pd.read_csv(run / "metrics.csv").wall_s.iloc[0])
        time.sleep(draw.uniform(0.0, 2.0) * episode_s)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=600)
        # 130 and "interrupted in episode": stopped in the loop; 130 alone: in the figures
        # after it; 0: it had finished already
        assert proc.returncode in (0, 130), stderr
        assert "Traceback" not in stderr
        in_the_loop += "interrupted in episode" in stderr
        if proc.returncode == 130:
            resume = [f"train.resume={run}", "train.progress=false"]
            train(compose("train", resume), resume)
        assert_same_run(run, uninterrupted_long)
    # at least one landed in the loop (else the attempts tested nothing); with the timing above
    # all three do, unless the machine slowed down by half during episode 1 alone
    assert in_the_loop


@pytest.mark.slow
def test_resume_from_an_episode_checkpoint_after_sigkill(minute_cycle, uninterrupted, tmp_path,
                                                         no_figures):
    run = tmp_path / "run"
    proc = _cli_train(*quick(minute_cycle, run))
    _wait_for(run / "checkpoints" / "episode_1.pt", proc)
    time.sleep(random.Random(3).uniform(0.0, 0.3))
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    # whatever it was doing, the episode-1 checkpoint is whole; continue from it
    os.replace(run / "checkpoints" / "episode_1.pt", run / "checkpoints" / "last.pt")
    resume = [f"train.resume={run}", "train.progress=false"]
    train(compose("train", resume), resume)
    assert_same_run(run, uninterrupted)


def test_episodes_left_unevaluated_train_exactly_as_evaluated_ones(minute_cycle, tmp_path,
                                                                  no_figures):
    """train.eval_every_episodes=2 over 3 episodes evaluates after episodes 2 and 3 (the last):
    episode 1's evaluation columns are empty, and every other number equals that of the run
    evaluated after each episode (evaluating never moves the training's generators)."""
    runs = {}
    for every in (1, 2):
        run_dir = tmp_path / f"every{every}"
        train(compose("train", quick(minute_cycle, run_dir, "train.episodes=3",
                                     f"train.eval_every_episodes={every}")))
        runs[every] = metrics(run_dir)
    sparse, full = runs[2], runs[1]
    assert sparse.loc[0, ["total_kwh", "eval_return", "q_mean"]].isna().all()
    assert sparse.loc[1:, "total_kwh"].notna().all() and full.total_kwh.notna().all()
    pd.testing.assert_frame_equal(sparse.loc[1:], full.loc[1:])
    pd.testing.assert_frame_equal(sparse[["train_return", "env_steps", "updates"]],
                                  full[["train_return", "env_steps", "updates"]])


def test_a_benchmark_training_evaluated_last_only_is_the_same_training(minute_cycle, tmp_path,
                                                                       no_figures):
    """scripts/_bench.py's train_timed(eval_last_only=True), as scripts/bench_real.py trains:
    only the last episode is evaluated, and the final checkpoint's agent equals that of the same
    training evaluated after every episode, to the bit."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
    try:
        from _bench import train_timed
    finally:
        sys.path.pop(0)
    overrides = [o for o in quick(minute_cycle, tmp_path, "train.episodes=3")
                 if not o.startswith("run_dir=")]
    rows = {last: train_timed("default", "prius", 0, tmp_path / str(last), overrides,
                              eval_last_only=last) for last in (False, True)}
    sparse, full = (metrics(Path(rows[last]["run_dir"])) for last in (True, False))
    assert sparse.total_kwh.isna().tolist() == [True, True, False]
    assert full.total_kwh.notna().all()
    pd.testing.assert_frame_equal(sparse.iloc[2:], full.iloc[2:])
    for key, value in final_agent(Path(rows[False]["run_dir"])).items():
        if isinstance(value, dict):
            other = final_agent(Path(rows[True]["run_dir"]))[key]
            assert all(torch.equal(v, other[k]) for k, v in value.items()
                       if isinstance(v, torch.Tensor)), key


def test_kept_episode_is_the_least_scored_evaluated_episode_the_last_of_equals():
    rows = [{"episode": 1, "scored_fuel_kwh": 2.0}, {"episode": 2, "scored_fuel_kwh": float("nan")},
            {"episode": 3, "scored_fuel_kwh": 1.5}, {"episode": 4, "scored_fuel_kwh": 1.5},
            {"episode": 5, "scored_fuel_kwh": 1.7}]
    assert train_module.kept_episode(rows) == 4
    assert train_module.kept_episode(rows[:2]) == 1
    assert train_module.kept_episode(rows[1:2]) is None
    # train.keep_best_soc_tol: among the evaluations that ended within it of the start, where any did
    socs = {1: 0.60, 3: 0.55, 4: 0.57, 5: 0.61}
    for r in rows:
        r["final_soc"] = socs.get(r["episode"], float("nan"))
    assert train_module.kept_episode(rows, init_soc=0.6, soc_tol=0.02) == 5
    assert train_module.kept_episode(rows, init_soc=0.6, soc_tol=0.035) == 4
    assert train_module.kept_episode(rows[2:4], init_soc=0.6, soc_tol=0.02) == 4  # none balanced
    assert train_module.kept_episode(rows, init_soc=0.6) == 4


def test_keep_best_delivers_the_best_episode_and_trains_as_without(minute_cycle, tmp_path,
                                                                   no_figures, monkeypatch):
    """train.keep_best: final.pt holds the agent of the episode that scored least (here episode
    2, by scripted scores), the very checkpoint a plain run takes after episode 2; the training
    itself (every metrics.csv row, last.pt) is the same run's as without the option."""
    scores = iter([3.0, 1.0, 2.0, 1.5] * 2)
    monkeypatch.setattr(train_module, "scored_fuel_kwh", lambda result, cost: next(scores))
    runs = {}
    for keep in (False, True):
        run_dir = tmp_path / f"keep_{keep}"
        train(compose("train", quick(minute_cycle, run_dir, "train.episodes=4",
                                     f"train.keep_best={str(keep).lower()}",
                                     "train.checkpoint_episodes=[2]")))
        runs[keep] = run_dir
    pd.testing.assert_frame_equal(metrics(runs[False]), metrics(runs[True]))
    record = json.loads((runs[True] / "run.json").read_text())
    assert record["kept_episode"] == 2 and "kept_episode" not in json.loads(
        (runs[False] / "run.json").read_text())

    def agent_of(run_dir: Path, name: str) -> dict:
        return torch.load(run_dir / "checkpoints" / name, weights_only=True)["agent"]

    def same(a: dict, b: dict) -> bool:
        return all(torch.equal(v, b["actor"][k]) for k, v in a["actor"].items())

    kept, plain_episode_2 = final_agent(runs[True]), agent_of(runs[False], "episode_2.pt")
    assert same(kept, plain_episode_2)
    assert not same(kept, agent_of(runs[True], "last.pt"))
    assert same(final_agent(runs[False]), agent_of(runs[True], "last.pt"))


def test_keep_best_survives_an_interruption(minute_cycle, tmp_path, no_figures, monkeypatch,
                                           stop_and_resume):
    """Stopped in episode 3 after the best (episode 2) and resumed: final.pt is the uninterrupted
    run's, the best checkpoint written before the stop."""
    def scripted():
        scores = iter([3.0, 1.0, 2.0, 1.5])
        monkeypatch.setattr(train_module, "scored_fuel_kwh", lambda result, cost: next(scores))

    keep = ["train.episodes=4", "train.keep_best=true"]
    scripted()
    full = train(compose("train", quick(minute_cycle, tmp_path / "full", *keep)))
    scripted()
    stopped = tmp_path / "stopped"
    stop_and_resume(quick(minute_cycle, stopped, *keep), at_step=2 * STEPS + 30)
    assert json.loads((stopped / "run.json").read_text())["kept_episode"] == 2
    assert_same_run(stopped, full)
