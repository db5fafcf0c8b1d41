"""`hev-rl train`: DDPG (or SAC, agent=sac) with prioritized replay on one vehicle and one training cycle.

The loop, top to bottom: seed everything from `cfg.seed`; build the environment (training cycle,
or the cycle generator's variants), the agent and the replay buffer; then step, store, learn
(from `agent.learning_starts` on), and at the end of every episode evaluate the deterministic
policy on the training cycle, append a row to metrics.csv and checkpoint. Ctrl-C stops cleanly
with a checkpoint of the exact state; `train.resume=DIR` continues it, step for step as if it had
not stopped. (SIGINT is only noted while the loop runs: the step it lands in, an update or an
episode's evaluation included, is finished first, so the checkpoint never holds half a step.)

Run folder: config.yaml, metrics.csv, checkpoints/{episode_1,last,final}.pt, learning_curve.png,
evaluation.png (RL against rule-based on the training cycle), eval_traces.csv. final.pt is the
policy the run delivers: the last episode's, or with `train.keep_best` the episode whose
evaluation on the training cycle scored least (checkpoints/best.pt, kept as it is found; run.json
names the episode as kept_episode).
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch
from omegaconf import DictConfig, OmegaConf

from hev_rl import runs
from hev_rl.agent.factory import Agent, make_agent
from hev_rl.agent.nstep import NStepReturns
from hev_rl.agent.replay import ReplayBuffer
from hev_rl.agent.settings import make_buffer, make_noise
from hev_rl.checkpoint import (
    check_finished_training,
    load_checkpoint,
    save_checkpoint,
    to_numpy,
)
from hev_rl.config import input_files, load_run_config, run_vehicle_label, to_yaml
from hev_rl.controllers.policy import evaluate_policy
from hev_rl.controllers.rule import RuleController
from hev_rl.env import PowerSplitEnv
from hev_rl.errors import HevRlError
from hev_rl.progress import progress_bar
from hev_rl.resolve import Training, resolve_training
from hev_rl.sim.drive import scored_fuel_kwh
from hev_rl.tensorboard import TrainingBoard

ACT_DIM = 1
METRIC_COLUMNS = ["episode", "train_return", "total_kwh", "fuel_kwh", "ess_kwh", "final_soc",
                  "max_speed_miss_mps", "wall_s", "soc_corrected_fuel_kwh", "eval_return",
                  "q_mean", "q_std", "env_steps", "updates", "engine_starts", "scored_fuel_kwh"]
# Keys that may change when a run is resumed; anything else is the run's identity.
RESUMABLE_KEYS = ("train.episodes", "train.progress", "train.torch_threads", "train.tensorboard",
                  "train.tensorboard_every", "train.eval_every_episodes",
                  "train.interrupt_at_step", "train.resume")


class TrainingInterrupted(Exception):
    """Ctrl-C during training: the state is saved; carries the run folder."""

    def __init__(self, run_dir: Path, episode: int, step: int):
        super().__init__(f"interrupted in episode {episode} at step {step}")
        self.run_dir, self.episode, self.step = run_dir, episode, step


@dataclass
class LoopState:
    episode: int = 1               # the episode being run (1-based)
    step: int = 0                  # steps taken in it
    total_steps: int = 0
    episode_return: float = 0.0
    wall_s: float = 0.0            # training wall time before this session
    rows: list[dict[str, Any]] = field(default_factory=list)
    needs_reset: bool = True


def write_training_record(run_dir: Path, episodes: int, finished: bool,
                          inputs: dict[str, str] | None = None,
                          kept_episode: int | None = None) -> None:
    """run.json after metrics.csv (hev_rl/runs.py): what tells this run whole from damaged.
    `inputs` (the run's first record only): the digests of the user's files it is made from,
    which a resume or a transfer finds unchanged or refuses. `kept_episode`: the episode whose
    policy final.pt holds (train.keep_best)."""
    extra = {} if inputs is None else {"inputs": inputs}
    if kept_episode is not None:
        extra["kept_episode"] = kept_episode
    runs.write_record(run_dir, ["config.yaml", "metrics.csv"], command="train",
                      episodes=episodes, finished=finished, **extra)


def input_digests(cfg: DictConfig) -> dict[str, str]:
    return {str(path): runs.file_digest(path) for path in input_files(cfg)}


def resume_config(cfg: DictConfig, overrides: list[str]) -> DictConfig:
    """The config of the run in cfg.train.resume, with only the resumable keys taken from cfg."""
    run_dir = Path(cfg.train.resume)
    saved_path = run_dir / "config.yaml"
    if not saved_path.is_file():
        if (run_dir / "checkpoints").is_dir() or (run_dir / runs.RECORD).is_file():
            raise HevRlError(f"train.resume={run_dir} is damaged: config.yaml is missing")
        raise HevRlError(f"train.resume={run_dir}: no config.yaml there; is it a training run?")
    if not (run_dir / "checkpoints" / "last.pt").is_file():
        raise HevRlError(f"train.resume={run_dir}: no checkpoints/last.pt to continue from")
    try:
        runs.check_inputs(run_dir, runs.read_record(run_dir))
    except HevRlError as exc:
        raise HevRlError(f"train.resume={run_dir}" + str(exc).removeprefix(str(run_dir))) from None
    if (run_dir / "checkpoints" / "final.pt").is_file():
        # A finished run's metrics.csv is its result (an unfinished one's is rebuilt from the
        # checkpoint as it continues): a damaged one is refused, not continued from.
        try:
            check_finished_training(run_dir, outputs=False)  # transfer.csv is not its result
        except HevRlError as exc:
            raise HevRlError(f"train.resume={run_dir}"
                             + str(exc).removeprefix(str(run_dir))) from None
    given = []
    for override in overrides:
        key = override.split("=", 1)[0].lstrip("+~")
        if key not in RESUMABLE_KEYS:
            raise HevRlError(
                f"{override!r}: when resuming only {', '.join(RESUMABLE_KEYS[:-1])} may change; "
                f"the run's own config is {saved_path}"
            )
        given.append(key)
    saved = load_run_config(saved_path)
    for key in given:  # what was said on this command line; the rest is the run's own
        OmegaConf.update(saved, key, OmegaConf.select(cfg, key), merge=False)
    saved.run_dir = str(run_dir)
    return saved


def train(cfg: DictConfig, overrides: list[str] | None = None,
          episode_callback: Callable[[int, Agent], None] | None = None) -> Path:
    """Train per `cfg`; returns the run folder. Raises TrainingInterrupted on Ctrl-C.

    `episode_callback(episode, agent)` runs after each episode's evaluation and checkpoint (the
    tuner reports validation scores through it, and may stop the run by raising).
    """
    resuming = bool(cfg.train.resume)
    if resuming:
        cfg = resume_config(cfg, list(overrides or []))
    return train_resolved(resolve_training(cfg), resuming, episode_callback)


def train_resolved(training: Training, resuming: bool = False,
                   episode_callback: Callable[[int, Agent], None] | None = None) -> Path:
    """`train` on a config `resolve_training` has resolved (the module docstring's loop)."""
    cfg, setup, settings = training.cfg, training.setup, training.agent
    veh, cyc = setup.vehicle, setup.cycle
    torch.set_num_threads(int(cfg.train.torch_threads))
    env = PowerSplitEnv(setup=setup, cycle_sampler=training.sampler)
    run_dir = Path(cfg.run_dir) if resuming else _new_run_dir(cfg, veh, cyc)

    # --- seeding, in one place: torch (initial weights, dropout), then one child generator each
    # for the replay buffer, the exploration noise, the environment and the episodes' start
    # SOCs (SeedSequence children do not depend on how many are spawned)
    torch.manual_seed(int(cfg.seed))
    buffer_seed, noise_seed, env_seed, start_seed = np.random.SeedSequence(int(cfg.seed)).spawn(4)
    obs_dim = env.observation_space.shape[0]
    agent = make_agent(obs_dim, ACT_DIM, settings)
    buffer = make_buffer(settings, obs_dim, ACT_DIM, buffer_seed)
    noise_rng = np.random.default_rng(noise_seed)
    noise = make_noise(settings, ACT_DIM, noise_rng)
    returns = agent.n_step_returns()
    start_rng = np.random.default_rng(start_seed)
    first_reset_seed = int(env_seed.generate_state(1)[0])

    # --- the run folder appears only now, everything built and checked; it is this
    # command's until it ends (a second resume or a transfer meanwhile is refused)
    if not resuming:
        run_dir = runs.claim_dir(run_dir, unique=not cfg.run_dir)
        (run_dir / "checkpoints").mkdir(exist_ok=True)
        cfg.run_dir = str(run_dir)
    with runs.locked(run_dir, "train"):
        loop = LoopState()
        if resuming:
            loop = _restore(run_dir / "checkpoints" / "last.pt", veh, agent, buffer, noise,
                            noise_rng, start_rng, env, returns)
            rows_before = len(loop.rows)
        else:
            runs.write_atomic(run_dir / "config.yaml", to_yaml(cfg))
            runs.write_record(run_dir, ["config.yaml"], command="train", episodes=0,
                              finished=False, inputs=input_digests(cfg))
        session = _Session(cfg, training, env, agent, buffer, noise, noise_rng, start_rng,
                           returns, loop, run_dir)
        _loop(session, first_reset_seed, episode_callback)
        session.finish(rows_before if resuming else None)
    return run_dir


def _loop(session: _Session, first_reset_seed: int,
          episode_callback: Callable[[int, Agent], None] | None) -> None:
    """The loop: act, step, store, learn; at an episode's end evaluate, log, checkpoint. Ctrl-C
    (or SIGTERM) ends it after the step it lands in, with a checkpoint of that exact state."""
    cfg, loop, settings = session.cfg, session.loop, session.training.agent
    env, agent, buffer, returns = session.env, session.agent, session.buffer, session.returns
    stop = _StopRequest()
    try:
        while loop.episode <= session.episodes:
            if loop.needs_reset:
                session.reset(first_reset_seed)
            u = exploration_action(agent, session.obs, session.noise, session.noise_rng,
                                   settings.noise.epsilon,
                                   warm_up=loop.total_steps < settings.learning_starts)
            next_obs, reward, terminated, truncated, _ = env.step(u)
            session.board.action(u)
            for transition in returns.push(session.obs, u, reward, next_obs, terminated,
                                           truncated):
                buffer.add(*transition)
            session.obs = next_obs
            loop.step += 1
            loop.total_steps += 1
            loop.episode_return += reward
            session.learn()
            session.bar.update(1)
            if cfg.train.interrupt_at_step is not None \
                    and loop.total_steps == int(cfg.train.interrupt_at_step):
                stop.requested = True
            if terminated or truncated:
                session.end_episode(episode_callback)
            if stop.requested:  # the step is complete: its state is consistent
                raise KeyboardInterrupt
    except KeyboardInterrupt:
        stop.release()
        session.close()
        session.checkpoint(session.run_dir / "checkpoints" / "last.pt")
        raise TrainingInterrupted(session.run_dir, loop.episode, loop.step) from None
    except BaseException:
        session.close()  # the bar's line ends before the error is said
        raise
    finally:
        stop.release()
    session.close()


def _new_run_dir(cfg: DictConfig, veh, cyc) -> Path:
    """The run's folder: run_dir, else outputs/train/<vehicle>__<cycle>__s<seed>__<time> (a
    default name another training takes meanwhile is no error: `runs.claim_dir` moves on)."""
    if cfg.run_dir:
        return runs.check_new_run_dir(Path(cfg.run_dir))
    run_dir = runs.default_run_dir("train", run_vehicle_label(cfg.vehicle, veh), cyc.name,
                                   f"s{cfg.seed}")
    runs.check_creatable(run_dir)
    return run_dir


class _Session:
    """What the loop carries beside its own lines: the settings read once, the learner's update,
    an episode's end (evaluation, metrics.csv, checkpoints), the progress bar and TensorBoard."""

    def __init__(self, cfg: DictConfig, training: Training, env: PowerSplitEnv, agent: Agent,
                 buffer: ReplayBuffer, noise, noise_rng, start_rng, returns: NStepReturns,
                 loop: LoopState, run_dir: Path):
        self.cfg, self.training, self.env, self.agent = cfg, training, env, agent
        self.buffer, self.noise, self.noise_rng, self.start_rng = buffer, noise, noise_rng, start_rng
        self.returns, self.loop, self.run_dir = returns, loop, run_dir
        setup = training.setup
        # Read once: each OmegaConf lookup in the step loop cost ~3 % of a training's time.
        self.episodes = int(cfg.train.episodes)
        self.eval_every = int(cfg.train.eval_every_episodes)
        # Runs saved before the key existed delivered their last episode.
        self.keep_best = bool(OmegaConf.select(cfg, "train.keep_best", default=False))
        self.keep_best_soc_tol = OmegaConf.select(cfg, "train.keep_best_soc_tol", default=None)
        self.steps_per_episode = len(setup.cycle) - 1
        self.planned_steps = self.episodes * self.steps_per_episode
        self.rule = RuleController(setup.vehicle).drive(setup.cycle, setup.init_soc)
        self.start_s = time.perf_counter()
        self.bar = progress_bar(self.planned_steps, f"train {run_vehicle_label(cfg.vehicle, setup.vehicle)}",
                                unit="step", initial=loop.total_steps,
                                disable=not cfg.train.progress)
        self.board = TrainingBoard(run_dir if cfg.train.tensorboard else None,
                                   cfg.train.tensorboard_every)
        self.obs = env.episodes.observe(0) if not loop.needs_reset else None
        self.last_eval = None

    def wall_s(self) -> float:
        return self.loop.wall_s + time.perf_counter() - self.start_s

    def reset(self, first_reset_seed: int) -> None:
        loop = self.loop
        self.obs, _ = self.env.reset(seed=first_reset_seed if loop.total_steps == 0 else None,
                                     options=episode_start(self.cfg, self.env, self.start_rng))
        self.noise.reset()
        loop.needs_reset = False

    def learn(self) -> None:
        """The learner's updates after a step, once learning has started."""
        loop, settings = self.loop, self.training.agent
        if loop.total_steps < settings.learning_starts or len(self.buffer) < settings.batch_size:
            return
        # Training progress for PER's beta, counted in episodes so that it reaches 1 at the end
        # even when the cycle generator makes episodes shorter or longer; on the plain cycle
        # this is total_steps / planned_steps exactly.
        episode_steps = len(self.env.current_cycle) - 1
        progress = ((loop.episode - 1) * self.steps_per_episode
                    + loop.step * self.steps_per_episode / episode_steps) / self.planned_steps
        for _ in range(settings.updates_per_step):
            batch = self.buffer.sample(settings.batch_size, progress=progress)
            out = self.agent.update(batch)
            self.buffer.update_priorities(batch.index, out["td_error"])
            self.board.update(self.agent, out, batch, self.buffer, progress)

    def end_episode(self, episode_callback: Callable[[int, Agent], None] | None) -> None:
        """Evaluate (every train.eval_every_episodes, and the last), append the episode's row to
        metrics.csv, checkpoint, then start the next."""
        loop, run_dir = self.loop, self.run_dir
        ev = None
        if loop.episode % self.eval_every == 0 or loop.episode == self.episodes:
            ev = evaluate_policy(self.agent, self.training.setup)
        loop.rows.append(_metrics_row(loop, ev, self.wall_s(), self.agent.updates,
                                      self.training.setup.reward.coeffs.get("start_cost_kj", 0.0)))
        self.board.episode(loop.rows[-1])
        runs.write_frame(run_dir / "metrics.csv", pd.DataFrame(loop.rows, columns=METRIC_COLUMNS))
        write_training_record(run_dir, len(loop.rows), finished=False)
        if ev is not None:
            self.bar.set_postfix_str(f"ep {loop.episode}: {ev.result.total_kwh:.3f} kWh "
                                     f"(rule {self.rule.total_kwh:.3f}), miss "
                                     f"{ev.result.max_speed_miss_mps:.2f} m/s")
        episode_done = loop.episode
        loop.episode += 1
        loop.step = 0
        loop.episode_return = 0.0
        loop.needs_reset = True
        if self.keep_best and ev is not None and self.kept_episode() == episode_done:
            # Before last.pt: a run killed between the two resumes from the episode before and
            # runs this one again, step for step, so best.pt never lags the rows.
            self.checkpoint(run_dir / "checkpoints" / "best.pt")
        self.checkpoint(run_dir / "checkpoints" / "last.pt")
        if episode_done in list(self.cfg.train.checkpoint_episodes or []):
            _copy_atomic(run_dir / "checkpoints" / "last.pt",
                         run_dir / "checkpoints" / f"episode_{episode_done}.pt")
        self.last_eval = ev if ev is not None else self.last_eval
        if episode_callback is not None:
            episode_callback(episode_done, self.agent)

    def kept_episode(self) -> int | None:
        return kept_episode(self.loop.rows, self.training.setup.init_soc, self.keep_best_soc_tol)

    def checkpoint(self, path: Path) -> None:
        loop = self.loop
        save_checkpoint(path, {
            "vehicle": self.training.setup.vehicle.describe(),
            "config": OmegaConf.to_container(self.cfg, resolve=True),
            "agent": self.agent.state_dict(), "buffer": self.buffer.state_dict(),
            "noise": self.noise.state_dict(), "noise_rng": self.noise_rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(), "env": self.env.get_state(),
            "start_rng": self.start_rng.bit_generator.state, "n_step": self.returns.state_dict(),
            "loop": {"episode": loop.episode, "step": loop.step, "total_steps": loop.total_steps,
                     "episode_return": loop.episode_return, "wall_s": self.wall_s(),
                     "rows": loop.rows, "needs_reset": loop.needs_reset},
        })

    def close(self) -> None:
        self.bar.close()
        self.board.close()

    def finish(self, rows_before_resume: int | None = None) -> None:
        """final.pt, the run's record and its figures, after the last episode. A resume that
        trained more episodes makes an earlier transfer's table another policy's: it is kept
        aside as transfer_<time>.csv (and .png), not reported as this run's."""
        run_dir, loop = self.run_dir, self.loop
        kept_ep = self.kept_episode() if self.keep_best else None
        if kept_ep is not None and kept_ep != int(loop.rows[-1]["episode"]):
            best = run_dir / "checkpoints" / "best.pt"
            state = load_checkpoint(best, self.training.setup.vehicle.describe())
            if len(state["loop"]["rows"]) != kept_ep:
                raise HevRlError(f"{best} holds episode {len(state['loop']['rows'])}, where "
                                 f"metrics.csv's best is episode {kept_ep}: the run is damaged")
            _copy_atomic(best, run_dir / "checkpoints" / "final.pt")
            self.agent.load_state_dict(state["agent"])
            self.last_eval = evaluate_policy(self.agent, self.training.setup)
        else:
            _copy_atomic(run_dir / "checkpoints" / "last.pt", run_dir / "checkpoints" / "final.pt")
        if not loop.rows:
            return
        if rows_before_resume is not None and len(loop.rows) > rows_before_resume:
            kept = runs.keep_previous(run_dir / "transfer.csv", also=[run_dir / "transfer.png"])
            if kept is not None:
                sys.stderr.write(f"note: {run_dir}'s transfer.csv evaluated an earlier policy: "
                                 f"kept as {kept.name}; run hev-rl transfer again\n")
        write_training_record(run_dir, len(loop.rows), finished=True, kept_episode=kept_ep)
        if self.last_eval is None:  # resumed after the last episode: evaluate again
            self.last_eval = evaluate_policy(self.agent, self.training.setup)
        setup = self.training.setup
        _write_figures(run_dir, loop.rows, self.last_eval.result, self.rule, setup.vehicle,
                       setup.cycle)


def kept_episode(rows: list[dict[str, Any]], init_soc: float | None = None,
                 soc_tol: float | None = None) -> int | None:
    """The evaluated episode with the least scored fuel on the training cycle, the last of
    equals (a later policy has learned from more); None before any evaluation. With `soc_tol`
    (train.keep_best_soc_tol), among the evaluations that ended within it of `init_soc` where
    any did: the SOC correction prices a run's end linearly, at its own average efficiencies,
    and a run that ends far off can score least without being the better policy."""
    evaluated = [r for r in rows
                 if r.get("scored_fuel_kwh") is not None and np.isfinite(r["scored_fuel_kwh"])]
    if soc_tol is not None and init_soc is not None:
        balanced = [r for r in evaluated if abs(float(r["final_soc"]) - init_soc) <= soc_tol]
        evaluated = balanced or evaluated
    scored = [(float(r["scored_fuel_kwh"]), int(r["episode"])) for r in evaluated]
    if not scored:
        return None
    least = min(fuel for fuel, _ in scored)
    return max(episode for fuel, episode in scored if fuel == least)


def _metrics_row(loop: LoopState, ev, wall_s: float, updates: int,
                 start_cost_kj: float = 0.0) -> dict:
    """metrics.csv's row for the episode just ended; the evaluation's columns are NaN for an
    episode that was not evaluated (train.eval_every_episodes). scored_fuel_kwh prices the
    evaluation's engine starts at `start_cost_kj` (the reward's; 0: the SOC-corrected fuel)."""
    row = {"episode": loop.episode, "train_return": loop.episode_return, "wall_s": wall_s,
           "env_steps": loop.total_steps, "updates": updates}
    if ev is None:
        return row  # the frame fills the missing columns with NaN
    return {**row, **{k: ev.result.metrics[k] for k in ("total_kwh", "fuel_kwh", "ess_kwh",
                                                         "final_soc", "max_speed_miss_mps")},
            "soc_corrected_fuel_kwh": ev.result.soc_corrected_fuel_kwh,
            "eval_return": ev.episode_return, "q_mean": ev.q_mean, "q_std": ev.q_std,
            "engine_starts": ev.result.engine_starts,
            "scored_fuel_kwh": scored_fuel_kwh(ev.result, start_cost_kj)}


def exploration_action(agent: Agent, obs: np.ndarray, noise, rng: np.random.Generator,
                       epsilon: float, warm_up: bool) -> np.ndarray:
    """The action taken in training: uniform in [-1, 1] during the warm-up and, after it, with
    probability epsilon; otherwise the agent's exploring action (DDPG: the actor's plus the
    exploration noise, clipped; SAC: a draw from its actor, from `rng`)."""
    if warm_up:
        return rng.uniform(-1.0, 1.0, ACT_DIM)
    if epsilon and rng.random() < epsilon:
        # A uniform action now and then keeps every split reachable, whatever the actor has
        # converged to (Gaussian noise around a saturated actor stays on its side).
        return rng.uniform(-1.0, 1.0, ACT_DIM)
    return agent.explore(obs, noise, rng)


def _copy_atomic(source: Path, target: Path) -> None:
    """A copy that is whole or absent, however the process dies (shutil.copyfile leaves a
    partial file behind a SIGKILL, and a partial episode checkpoint cannot be resumed)."""
    runs.write_atomic(target, source.read_bytes())


class _StopRequest:
    """Ctrl-C (SIGINT) or SIGTERM (what `timeout`, a container stop and a batch scheduler send)
    while the loop runs, noted rather than raised: a KeyboardInterrupt in the middle of a step
    (between the critic's and the actor's update, or between the env step and storing its
    transition) would checkpoint half a step, and the resumed run would differ. The previous
    handlers are back once the loop ends. Outside the main thread (where Python delivers no
    signals) nothing is installed."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.requested = False
        self._installed = threading.current_thread() is threading.main_thread()
        self._previous = {}
        if self._installed:
            for number in self.SIGNALS:
                self._previous[number] = signal.signal(number, self._note)

    def _note(self, signum, frame) -> None:
        self.requested = True

    def release(self) -> None:
        if self._installed:
            for number, previous in self._previous.items():
                # None: the handler was not set from Python; SIGINT's default raises
                # KeyboardInterrupt, SIGTERM's ends the process
                if previous is None:
                    previous = (signal.default_int_handler if number == signal.SIGINT
                                else signal.SIG_DFL)
                signal.signal(number, previous)
            self._installed = False


def episode_start(cfg: DictConfig, env: PowerSplitEnv, rng: np.random.Generator) -> dict | None:
    """Reset options of a training episode: a start SOC drawn uniformly within
    train.init_soc_spread of the configured start (clipped to the SOC window), and the trip
    reference's start drawn within train.trip_ref_spread of the start SOC; None (the configured
    start, on the line) when both spreads are 0. Evaluation always starts at the configured
    start, on the line."""
    spread = float(cfg.train.init_soc_spread)
    ref_spread = float(cfg.train.get("trip_ref_spread", 0.0))
    if not (spread or ref_spread):
        return None
    veh, options = env.vehicle, {}
    if spread:
        soc = env.episodes.init_soc + rng.uniform(-spread, spread)
        options["init_soc"] = float(min(max(soc, veh.min_soc), veh.max_soc))
    if ref_spread:
        options["trip_ref_offset"] = float(rng.uniform(-ref_spread, ref_spread))
    return options


def _restore(path: Path, veh, agent: Agent, buffer: ReplayBuffer, noise, noise_rng, start_rng,
             env, returns: NStepReturns) -> LoopState:
    state = load_checkpoint(path, veh.describe())
    agent.load_state_dict(state["agent"])
    buffer.load_state_dict(to_numpy(state["buffer"]), one_step_discount=agent.gamma)
    noise.load_state_dict(to_numpy(state["noise"]))
    noise_rng.bit_generator.state = state["noise_rng"]
    if "start_rng" in state:  # checkpoints written before train.init_soc_spread existed
        start_rng.bit_generator.state = state["start_rng"]
    if "n_step" in state:  # before agent.n_step, every transition went to the buffer at once
        returns.load_state_dict(to_numpy(state["n_step"]))
    torch.set_rng_state(state["torch_rng"])
    env_state = to_numpy(state["env"])
    env.reset(seed=0)  # create the env's generator, then overwrite everything
    env.set_state(env_state)
    loop = state["loop"]
    return LoopState(episode=int(loop["episode"]), step=int(loop["step"]),
                     total_steps=int(loop["total_steps"]),
                     episode_return=float(loop["episode_return"]), wall_s=float(loop["wall_s"]),
                     rows=[{k: (v.item() if hasattr(v, "item") else v) for k, v in r.items()}
                           for r in loop["rows"]],
                     needs_reset=bool(loop["needs_reset"]))


def _write_figures(run_dir: Path, rows, final_result, rule, veh, cyc) -> None:
    import matplotlib.pyplot as plt

    from hev_rl.report import plot_runs

    frame = pd.DataFrame(rows)
    fig, (ax_energy, ax_miss) = plt.subplots(1, 2, figsize=(11, 4))
    ax_energy.plot(frame["episode"], frame["total_kwh"], "o-", color="tab:blue", label="RL (eval)")
    ax_energy.axhline(rule.total_kwh, color="tab:red", ls="--", label="rule-based")
    ax_energy.set_xlabel("episode")
    ax_energy.set_ylabel("total energy (kWh)")
    ax_energy.legend()
    ax_energy.grid(alpha=0.3)
    ax_miss.plot(frame["episode"], frame["max_speed_miss_mps"], "o-", color="tab:gray")
    ax_miss.axhline(rule.max_speed_miss_mps, color="tab:red", ls="--")
    ax_miss.set_xlabel("episode")
    ax_miss.set_ylabel("max speed miss (m/s)")
    ax_miss.grid(alpha=0.3)
    fig.suptitle(f"{veh.scenario_name}, trained on {cyc.name}")
    fig.tight_layout()
    runs.save_figure(fig, run_dir / "learning_curve.png")
    runs.save_figure(plot_runs({"rule": rule, "rl": final_result},
                               f"{veh.scenario_name} on {cyc.name}: RL (final) vs rule-based"),
                     run_dir / "evaluation.png")
    runs.write_frame(run_dir / "eval_traces.csv", final_result.to_frame())
