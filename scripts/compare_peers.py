"""Our agent beside Stable-Baselines3's SAC, TD3 and DDPG: same environment, budget and scoring.

    python scripts/compare_peers.py                                   # the whole grid (slow)
    python scripts/compare_peers.py --algos ours,sac --seeds 0 --vehicles prius --episodes 1

Every learner trains on `hev_rl/PowerSplit-v0` built from one composed config, the one
`hev-rl train experiment=cs vehicle=V seed=S` uses (or, with --experiment default, the paper's
defaults): same vehicle, training cycle, reward, observation, shield, start-SOC spread and
number of environment steps (train.episodes, or --episodes, passes over the training cycle).
Our agent is `hev_rl.train.train` on that config itself. SB3's algorithms run with the library's
defaults and with one set of settings chosen for this problem (conf/peers.yaml).

Scoring: after every training episode, each policy is run deterministically by
`hev_rl.controllers.policy.evaluate_policy` (the code `hev-rl transfer` uses) on every cycle from the
charge-sustaining start (min_soc + env.cs_soc_margin), and its scored fuel (SOC-corrected fuel
plus the experiment's start cost, `scored_fuel_kwh`) is compared with DP's from the same start
on the same problem (experiment=cs: load-point shifting and priced starts) by
`hev_rl.transfer.add_share_of_optimum` (share_of_dp_pct = 100 x DP / policy; on_dp_trace: the policy's speed miss within DP's + 0.1 m/s; off the trace the
share flatters, since driving slower takes less energy, so the tables count only on-trace seeds).
wall_s is training time only: the evaluations made here are not counted. Our agent's trainer
evaluates on the training cycle only after its last episode (train.eval_every_episodes = the
episode count; that one evaluation is counted), since the scoring here does the same for every
learner after every episode (before 2026-12-17 it evaluated after each episode, ~7 % of its time).

Writes to --out (default outputs/peers, or outputs/peers_<experiment> for other experiments; a
partial run, with fewer learners, seeds, vehicles or cycles than the whole grid, or other
episodes, defaults to partial_<time>/ inside it, so that the committed grid is never mixed):
peers.csv (one row per learner, seed, vehicle and cycle, after the last episode), peers_curve.csv
(the same after every episode), peers.md and peers.png (share of DP against environment steps,
median and range over seeds). Rows of a re-run cell replace that cell's rows; the others are
kept, so that one cell can be re-run alone into a folder given with --out. The last line printed
is the CSV's path.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

ALGOS = ("ours", "sac", "td3", "ddpg")
SB3_ALGOS = ALGOS[1:]
SETTINGS = ("default", "tuned")
OURS_SETTINGS = "experiment"
INSTALL_HINT = "pip install -e '.[peers]'"
# One learner on one (vehicle, seed): the rows it owns in the CSVs.
CELL_KEYS = ["experiment", "algo", "settings", "seed", "vehicle"]
RESULT_COLUMNS = [*CELL_KEYS, "cycle", "episode", "env_steps", "soc_corrected_fuel_kwh",
                  "dp_soc_corrected_fuel_kwh", "scored_fuel_kwh", "dp_scored_fuel_kwh",
                  "engine_starts", "dp_engine_starts", "share_of_dp_pct", "on_dp_trace",
                  "max_speed_miss_mps", "dp_max_speed_miss_mps", "init_soc", "final_soc", "wall_s",
                  "env_steps_per_s", "aecms_share_of_dp_pct", "aecms_engine_starts"]


class InputError(Exception):
    """Bad input to the script: printed as one `error:` line, exit status 2."""


# ---------------------------------------------------------------------------------------------
# Arguments
# ---------------------------------------------------------------------------------------------

class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse prints usage and two lines; we want one
        raise InputError(message)


def _choices(text: str, allowed: list[str] | tuple[str, ...], what: str) -> list[str]:
    from hev_rl.errors import closest

    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise InputError(f"no {what} given; allowed: {', '.join(allowed)}")
    for name in names:
        if name not in allowed:
            raise InputError(f"unknown {what} {name!r}{closest(name, list(allowed))}; "
                             f"allowed: {', '.join(allowed)}")
    return list(dict.fromkeys(names))


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    from omegaconf import OmegaConf

    from hev_rl.config import conf_dir, cycle_names, group_options, vehicle_names

    peers = OmegaConf.load(conf_dir() / "peers.yaml")
    parser = _Parser(description=__doc__.splitlines()[0])
    parser.add_argument("--algos", default=",".join(ALGOS))
    parser.add_argument("--settings", default=",".join(SETTINGS),
                        help="SB3 settings (conf/peers.yaml); our agent runs its config as is")
    parser.add_argument("--seeds", default=",".join(str(s) for s in peers.seeds))
    parser.add_argument("--vehicles", default=",".join(peers.vehicles))
    parser.add_argument("--cycles", default=",".join(peers.cycles))
    parser.add_argument("--experiment", default="cs",
                        help="conf/experiment/<name>.yaml, or default (the paper's set-up)")
    parser.add_argument("--episodes", default=None,
                        help="training episodes (passes over the training cycle); default: "
                             "the composed config's train.episodes")
    parser.add_argument("--score-every", default=str(peers.score_every_episodes),
                        help="score every this many episodes (and after the last)")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--jobs", default="1",
                        help="cells trained at once, each in its own process on one core "
                             "(wall_s stays one core's time as long as jobs <= cores)")
    args = parser.parse_args(argv)
    if args.out is None:
        # Two experiments' tables must not overwrite each other; and a partial run (fewer
        # learners, seeds, vehicles or cycles, or other episodes, than the whole grid) goes to
        # a folder of its own, so that one machine's cell never lands in another machine's grid.
        args.out = Path("outputs") / ("peers" if args.experiment == "cs"
                                      else f"peers_{args.experiment}")
        whole = all(getattr(args, key) == parser.get_default(key)
                    for key in ("algos", "settings", "seeds", "vehicles", "cycles", "episodes",
                                "score_every"))
        if not whole:
            args.out = args.out / f"partial_{time.strftime('%Y%m%d-%H%M%S')}"
    args.algos = _choices(args.algos, ALGOS, "algo")
    args.settings = _choices(args.settings, SETTINGS, "settings")
    args.vehicles = _choices(args.vehicles, vehicle_names(), "vehicle")
    args.cycles = _choices(args.cycles, cycle_names(), "cycle")
    experiments = ["default", *group_options("experiment")]
    args.experiment = _choices(args.experiment, experiments, "experiment")
    if len(args.experiment) != 1:
        raise InputError(f"--experiment takes one name; allowed: {', '.join(experiments)}")
    args.experiment = args.experiment[0]
    args.seeds = [_non_negative_int(s, "--seeds") for s in args.seeds.split(",") if s.strip()]
    if not args.seeds:
        raise InputError("--seeds: give integers >= 0, e.g. 0,1,2")
    if args.episodes is not None:
        args.episodes = _non_negative_int(args.episodes, "--episodes")
        if args.episodes == 0:
            raise InputError("--episodes=0: must be an integer >= 1")
    args.jobs = _non_negative_int(args.jobs, "--jobs")
    if args.jobs == 0:
        raise InputError("--jobs=0: must be an integer >= 1")
    args.score_every = _non_negative_int(args.score_every, "--score-every")
    if args.score_every == 0:
        raise InputError("--score-every=0: must be an integer >= 1")
    if any(a in SB3_ALGOS for a in args.algos):
        try:
            import stable_baselines3  # noqa: F401
        except ImportError:
            raise InputError(f"stable-baselines3 is not installed (needed for "
                             f"{', '.join(a for a in args.algos if a in SB3_ALGOS)}); "
                             f"install the extra: {INSTALL_HINT}") from None
    return args


def _non_negative_int(text: str, option: str) -> int:
    try:
        value = int(str(text).strip())
    except ValueError:
        raise InputError(f"{option}={text!r}: must be an integer >= 0") from None
    if value < 0:
        raise InputError(f"{option}={text!r}: must be an integer >= 0")
    return value


# ---------------------------------------------------------------------------------------------
# The problem, from the composed config
# ---------------------------------------------------------------------------------------------

@dataclass
class Problem:
    """One vehicle and seed of the experiment: what every learner trains and is scored on."""

    cfg: Any                    # the composed train config (DictConfig)
    vehicle: Any
    train_cycle: Any
    env_cfg: dict
    reward_cfg: dict
    score_env_cfg: dict         # env_cfg, started at the charge-sustaining SOC
    episodes: int

    @property
    def env_steps(self) -> int:
        return self.episodes * (len(self.train_cycle) - 1)


def compose_problem(experiment: str, vehicle: str, seed: int, episodes: int | None) -> Problem:
    from omegaconf import OmegaConf

    from hev_rl.config import compose, vehicle_from_config
    from hev_rl.sim.cycle import cycle_from_config

    overrides = [f"vehicle={vehicle}", f"seed={seed}", "train.progress=false"]
    if experiment != "default":
        overrides.append(f"experiment={experiment}")
    if episodes is not None:
        overrides.append(f"train.episodes={episodes}")
    cfg = compose("train", overrides)
    env_cfg = OmegaConf.to_container(cfg.env, resolve=True)
    # Scored from the charge-sustaining start whatever the training start, so that the two
    # experiments' tables share one reference (DP, charge-sustaining, from the same SOC).
    score_env_cfg = {**env_cfg, "init_soc": "cs"}
    veh, cyc = vehicle_from_config(cfg.vehicle), cycle_from_config(cfg.cycle)
    # reward.equivalence_factor=fit: fitted once on the training cycle, as `hev-rl train` does,
    # so that every learner trains on the same reward and scoring never refits it.
    from hev_rl.resolve import resolve_env

    reward_cfg = OmegaConf.to_container(cfg.reward, resolve=True)
    if reward_cfg.get("equivalence_factor") == "fit":
        fitted = resolve_env(veh, cyc, env_cfg, reward_cfg).reward.coeffs
        reward_cfg["equivalence_factor"] = fitted["equivalence_factor"]
        cfg.reward.equivalence_factor = fitted["equivalence_factor"]
    return Problem(cfg, veh, cyc, env_cfg, reward_cfg, score_env_cfg, int(cfg.train.episodes))


class Scorer:
    """Deterministic evaluation of a policy on every cycle from the CS start, against DP."""

    def __init__(self, problem: Problem, cycle_names: list[str], dp_cache: dict):
        from hev_rl.benchmarks import optimal
        from hev_rl.resolve import resolve_cycle, resolve_env

        self.problem = problem
        # The problem as the experiment poses it: load-point shifting and the start's price
        # (the DP's; A-ECMS runs in its own preset, experiment=cs).
        self.start_cost_kj = float(problem.reward_cfg.get("start_cost_kj", 0.0))
        dp_settings = {"load_shifting": bool(problem.env_cfg.get("load_shifting", False)),
                       "start_cost_kj": self.start_cost_kj}
        self.cycles = {name: resolve_cycle(name) for name in cycle_names}
        self.dp, self.aecms = {}, {}
        for name, cyc in self.cycles.items():
            for method, kept in (("dp", self.dp), ("aecms", self.aecms)):
                settings = dp_settings if method == "dp" else {}
                key = (problem.vehicle.scenario_name, name, method, *sorted(settings.items()))
                if key not in dp_cache:
                    init_soc = resolve_env(problem.vehicle, cyc, problem.score_env_cfg,
                                           problem.reward_cfg).init_soc
                    dp_cache[key] = optimal(problem.vehicle, cyc, method, init_soc=init_soc,
                                            **settings)
                kept[name] = dp_cache[key]

    def score(self, policy) -> list[dict]:
        """One row per cycle: the policy's metrics, DP's, and the share of DP (scored fuel: the
        SOC-corrected fuel plus the start cost, `hev_rl.sim.drive.scored_fuel_kwh`)."""
        from hev_rl.controllers.policy import evaluate_policy
        from hev_rl.resolve import resolve_env
        from hev_rl.sim.drive import scored_fuel_kwh
        from hev_rl.transfer import add_share_of_optimum

        rows = []
        for name, cyc in self.cycles.items():
            res = evaluate_policy(policy, resolve_env(self.problem.vehicle, cyc,
                                                      self.problem.score_env_cfg,
                                                      self.problem.reward_cfg)).result
            dp, aecms = self.dp[name], self.aecms[name]
            scored = {k: scored_fuel_kwh(r, self.start_cost_kj)
                      for k, r in (("policy", res), ("dp", dp), ("aecms", aecms))}
            frame = pd.DataFrame([
                {"cycle": name, "strategy": "policy", "scored_fuel_kwh": scored["policy"],
                 "max_speed_miss_mps": res.max_speed_miss_mps},
                {"cycle": name, "strategy": "dp", "scored_fuel_kwh": scored["dp"],
                 "max_speed_miss_mps": dp.max_speed_miss_mps}])
            shared = add_share_of_optimum(frame, charge_sustaining=True).iloc[0]
            rows.append({"cycle": name, "soc_corrected_fuel_kwh": res.soc_corrected_fuel_kwh,
                         "dp_soc_corrected_fuel_kwh": dp.soc_corrected_fuel_kwh,
                         "scored_fuel_kwh": scored["policy"],
                         "dp_scored_fuel_kwh": scored["dp"],
                         "engine_starts": res.engine_starts,
                         "dp_engine_starts": dp.engine_starts,
                         "share_of_dp_pct": shared.optimum_share_pct,
                         "on_dp_trace": bool(shared.on_dp_trace),
                         "max_speed_miss_mps": res.max_speed_miss_mps,
                         "dp_max_speed_miss_mps": dp.max_speed_miss_mps,
                         "init_soc": res.metrics["init_soc"], "final_soc": res.final_soc,
                         # causal adaptive ECMS from the same start: the best control here that
                         # needs no training (hev_rl/controllers/aecms.py)
                         "aecms_share_of_dp_pct": 100 * scored["dp"] / scored["aecms"],
                         "aecms_engine_starts": aecms.engine_starts})
        return rows


# ---------------------------------------------------------------------------------------------
# Learners. Each trains on the problem for its env_steps and calls on_episode(env_steps, policy)
# after every training episode; returns the steps taken and the time spent in on_episode.
# ---------------------------------------------------------------------------------------------

EpisodeHook = Callable[[int, Any], None]


def train_ours(problem: Problem, on_episode: EpisodeHook) -> int:
    """hev_rl.train.train on the composed config itself (its run folder is thrown away)."""
    from hev_rl.train import train

    steps_per_episode = len(problem.train_cycle) - 1
    with tempfile.TemporaryDirectory(prefix="peers_ours_") as tmp:
        cfg = problem.cfg.copy()
        cfg.run_dir = str(Path(tmp) / "run")
        # The scorer evaluates every learner after every episode (not timed); the trainer's own
        # evaluation of the same policy on the training cycle would be counted, so only the
        # last episode's is kept (the run's metrics.csv and figures need one).
        cfg.train.eval_every_episodes = int(cfg.train.episodes)
        # With cycle augmentation the episodes vary in length; the plain cycle is the budget.
        train(cfg, episode_callback=lambda episode, agent: on_episode(
            episode * steps_per_episode, agent))
    return problem.env_steps


class SB3Policy:
    """An SB3 model seen through the interface `evaluate_policy` expects of our agent."""

    def __init__(self, model):
        self.model = model
        self._layers = None

    def act(self, obs: np.ndarray) -> np.ndarray:
        """model.predict(obs, deterministic=True), in numpy: torch's per-call overhead on a
        single observation was most of the scoring time. The actor's weights are taken when the
        adapter is made; the output needs no rescaling for our action space [-1, 1]."""
        if self._layers is None:
            self._layers = _numpy_actor(self.model)
        x = np.atleast_2d(np.asarray(obs, dtype=np.float32))
        for kind, weight, bias in self._layers:
            if kind == "linear":
                x = x @ weight + bias
            elif kind == "relu":
                x = np.maximum(x, 0.0)
            else:
                x = np.tanh(x)
        return x

    def q_estimate(self, obs: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The (first) critic's Q; SB3's critics have no dropout, so the spread is 0."""
        import torch

        with torch.no_grad():
            q = self.model.critic(torch.as_tensor(obs, dtype=torch.float32),
                                  torch.as_tensor(action, dtype=torch.float32))[0]
        q = q.numpy().reshape(-1)
        return q, np.zeros_like(q)


def _numpy_actor(model) -> list[tuple[str, Any, Any]]:
    """The deterministic actor of an SB3 SAC, TD3 or DDPG MlpPolicy as (kind, weight, bias)
    layers: SAC's is latent_pi, then mu, squashed by tanh; TD3's and DDPG's is mu (tanh last)."""
    from torch import nn

    actor = model.actor
    modules = ([*actor.latent_pi, actor.mu, nn.Tanh()] if model.__class__.__name__ == "SAC"
               else list(actor.mu))
    layers = []
    for module in modules:
        if isinstance(module, nn.Linear):
            layers.append(("linear", module.weight.detach().numpy().T.copy(),
                           module.bias.detach().numpy().copy()))
        elif isinstance(module, (nn.ReLU, nn.Tanh)):
            layers.append((type(module).__name__.lower(), None, None))
        else:
            raise TypeError(f"unexpected layer {module!r} in the SB3 actor")
    return layers


def sb3_kwargs(algo: str, settings: str, problem: Problem) -> dict[str, Any]:
    """Constructor arguments from conf/peers.yaml, "ours" replaced by the composed config's."""
    from omegaconf import OmegaConf

    from hev_rl.config import conf_dir

    given = OmegaConf.to_container(OmegaConf.load(conf_dir() / "peers.yaml").sb3[algo][settings])
    agent = problem.cfg.agent
    ours = {"learning_starts": int(agent.learning_starts), "gamma": float(agent.gamma),
            "batch_size": int(agent.batch_size), "gradient_steps": int(agent.updates_per_step),
            "net_arch": {"pi": list(agent.actor_hidden), "qf": list(agent.critic_hidden)},
            "action_noise_sigma": float(agent.noise.sigma)}
    kwargs = {key: ours[key] if value == "ours" else value for key, value in given.items()}
    if "net_arch" in kwargs:
        kwargs["policy_kwargs"] = {"net_arch": kwargs.pop("net_arch")}
    if "action_noise_sigma" in kwargs:
        from stable_baselines3.common.noise import NormalActionNoise

        sigma = kwargs.pop("action_noise_sigma")
        kwargs["action_noise"] = NormalActionNoise(np.zeros(1), sigma * np.ones(1))
    return kwargs


class TrainingStarts:
    """Reset options for SB3's episodes: the start SOC drawn as hev_rl.train draws it
    (train.init_soc_spread around env.init_soc), from a generator seeded from cfg.seed."""

    def __init__(self, problem: Problem):
        # The same child of the seed that hev_rl.train uses for its episodes' start SOCs.
        self.rng = np.random.default_rng(np.random.SeedSequence(int(problem.cfg.seed)).spawn(4)[3])
        self.cfg = problem.cfg

    def wrap(self, env):
        import gymnasium as gym

        from hev_rl.train import episode_start

        starts = self

        class _Starts(gym.Wrapper):
            def reset(self, *, seed=None, options=None):
                drawn = episode_start(starts.cfg, self.env.unwrapped, starts.rng)
                return self.env.reset(seed=seed, options={**(options or {}), **(drawn or {})})

        return _Starts(env)


def make_training_env(problem: Problem):
    """The registered environment, built from the composed config as hev_rl.train builds it."""
    import gymnasium as gym
    from omegaconf import OmegaConf

    import hev_rl  # noqa: F401  (registers hev_rl/PowerSplit-v0)
    from hev_rl.env import ENV_ID
    from hev_rl.sim.augment import make_cycle_sampler

    sampler = make_cycle_sampler(problem.train_cycle,
                                 OmegaConf.to_container(problem.cfg.train.cycle_augment))
    env = gym.make(ENV_ID, vehicle=problem.vehicle, cycle=problem.train_cycle,
                   env_cfg=problem.env_cfg, reward_cfg=problem.reward_cfg, cycle_sampler=sampler)
    return TrainingStarts(problem).wrap(env)


def make_sb3_model(algo: str, settings: str, problem: Problem):
    import stable_baselines3

    cls = {"sac": stable_baselines3.SAC, "td3": stable_baselines3.TD3,
           "ddpg": stable_baselines3.DDPG}[algo]
    return cls("MlpPolicy", make_training_env(problem), seed=int(problem.cfg.seed), verbose=0,
               device="cpu", **sb3_kwargs(algo, settings, problem))


def train_sb3(algo: str, settings: str, problem: Problem, on_episode: EpisodeHook) -> int:
    from stable_baselines3.common.callbacks import BaseCallback

    model = make_sb3_model(algo, settings, problem)

    class EpisodeEnd(BaseCallback):
        def _on_step(self) -> bool:
            if self.locals["dones"][0]:
                on_episode(self.num_timesteps, SB3Policy(self.model))
            return True

    model.learn(total_timesteps=problem.env_steps, callback=EpisodeEnd(), progress_bar=False)
    return int(model.num_timesteps)


# ---------------------------------------------------------------------------------------------
# One cell: a learner on one vehicle and seed, scored after every episode
# ---------------------------------------------------------------------------------------------

def run_cell(algo: str, settings: str, problem: Problem, scorer: Scorer,
             score_every: int = 1) -> pd.DataFrame:
    """Rows of every scored checkpoint (every `score_every`-th episode and the last); the last
    episode's are the result. frame.attrs["scoring_s"]: the time spent scoring."""
    import torch

    torch.set_num_threads(int(problem.cfg.train.torch_threads))
    rows: list[dict] = []
    scoring_s = 0.0
    episodes_done = 0
    start = time.perf_counter()

    def on_episode(env_steps: int, policy) -> None:
        nonlocal scoring_s, episodes_done
        began = time.perf_counter()
        episodes_done += 1
        if episodes_done % score_every and episodes_done != problem.episodes:
            return
        wall_s = began - start - scoring_s
        for row in scorer.score(policy):
            rows.append({"episode": episodes_done, "env_steps": env_steps, "wall_s": wall_s,
                         **row})
        scoring_s += time.perf_counter() - began

    # wall_s of a checkpoint: training time up to it (the last one's: all of training; what
    # hev_rl.train does after its last episode, figures and a checkpoint copy, is not counted).
    if algo == "ours":
        env_steps = train_ours(problem, on_episode)
    else:
        env_steps = train_sb3(algo, settings, problem, on_episode)
    frame = pd.DataFrame(rows)
    frame["env_steps_per_s"] = frame.env_steps / frame.wall_s
    cell = {"experiment": problem.cfg.experiment_name, "algo": algo, "settings": settings,
            "seed": int(problem.cfg.seed), "vehicle": problem.cfg.vehicle.name}
    for key, value in cell.items():
        frame[key] = value
    if env_steps != problem.env_steps:
        print(f"note: {algo} took {env_steps} steps, budget {problem.env_steps}", file=sys.stderr)
    frame = frame[RESULT_COLUMNS]
    frame.attrs["scoring_s"] = scoring_s
    return frame


# ---------------------------------------------------------------------------------------------
# Tables and figure
# ---------------------------------------------------------------------------------------------

def merge(path: Path, new: pd.DataFrame) -> pd.DataFrame:
    """The CSV at path with the cells in `new` replaced by `new`'s rows."""
    if not path.is_file():
        return new
    old = pd.read_csv(path)
    cells = set(map(tuple, new[CELL_KEYS].astype(str).to_numpy()))
    keep = [tuple(r) not in cells for r in old[CELL_KEYS].astype(str).to_numpy()]
    return pd.concat([old[keep], new], ignore_index=True)[RESULT_COLUMNS]


def on_trace_share(frame: pd.DataFrame) -> pd.Series:
    """share_of_dp_pct where the policy kept to the trace (else NaN): what the tables rank."""
    on_trace = frame.on_dp_trace.astype(str).str.lower() == "true"  # bool, or text from a CSV
    return frame.share_of_dp_pct.where(on_trace)


def learner_label(algo: str, settings: str) -> str:
    return "ours" if algo == "ours" else f"{algo} ({settings})"


def _median_range(values: pd.Series, fmt: str) -> str:
    values = values.dropna()
    if values.empty:
        return "off trace"
    if len(values) == 1:
        return format(values.iloc[0], fmt)
    return f"{format(values.median(), fmt)} [{format(values.min(), fmt)}-{format(values.max(), fmt)}]"


def markdown(final: pd.DataFrame, experiment: str) -> str:
    lines = [f"# Peers on `experiment={experiment}`: share of DP (%)", "",
             "Median [range] over seeds of 100 x DP / policy SOC-corrected fuel, after the last "
             "training episode, scored deterministically from the charge-sustaining start "
             "(`hev_rl.controllers.policy.evaluate_policy`, DP from the same start). \"off trace\": every "
             "seed fell behind the trace by more than DP + 0.1 m/s; n/N: seeds on trace. "
             "wall_s: training time (scoring excluded).", ""]
    for vehicle, by_vehicle in final.groupby("vehicle", sort=False):
        cycles = list(dict.fromkeys(by_vehicle.cycle))
        steps = int(by_vehicle.env_steps.max())
        lines += [f"## {vehicle} ({steps} environment steps)", "",
                  "| learner | " + " | ".join(cycles) + " | max miss (m/s) | wall_s | steps/s |",
                  "|---" * (len(cycles) + 4) + "|"]
        for (algo, settings), group in by_vehicle.groupby(["algo", "settings"], sort=False):
            cells = []
            for cycle in cycles:
                shares = on_trace_share(group[group.cycle == cycle])
                on = int(shares.notna().sum())
                partly = 0 < on < len(shares)
                cells.append(_median_range(shares, ".1f") + (f" ({on}/{len(shares)})"
                                                             if partly else ""))
            per_seed = group.groupby("seed")
            lines.append(f"| {learner_label(algo, settings)} | " + " | ".join(cells)
                         + f" | {_median_range(per_seed.max_speed_miss_mps.max(), '.2f')}"
                         + f" | {_median_range(per_seed.wall_s.first(), '.0f')}"
                         + f" | {_median_range(per_seed.env_steps_per_s.first(), '.0f')} |")
        if "aecms_share_of_dp_pct" in by_vehicle and by_vehicle.aecms_share_of_dp_pct.notna().any():
            aecms = [f"{by_vehicle[by_vehicle.cycle == c].aecms_share_of_dp_pct.iloc[0]:.1f}"
                     for c in cycles]
            lines.append("| A-ECMS (causal, no training) | " + " | ".join(aecms) + " | | | |")
        lines += ["", *verdict(by_vehicle), ""]
    return "\n".join(lines)


def _pct(value: float) -> str:
    return "off trace" if np.isnan(value) else f"{value:.1f} %"


def verdict(final: pd.DataFrame) -> list[str]:
    """Issue 13's criteria on one vehicle: our median share of DP at least the best SB3
    learner's on every cycle, and our training time at most half the fastest SB3 learner's."""
    ours, peers = final[final.algo == "ours"], final[final.algo != "ours"]
    if ours.empty or peers.empty:
        return []
    lines = []
    medians = final.assign(share=on_trace_share(final)).groupby(
        ["algo", "settings", "cycle"]).share.median()
    for cycle in dict.fromkeys(final.cycle):
        mine = medians.get(("ours", OURS_SETTINGS, cycle), float("nan"))
        theirs = medians[medians.index.get_level_values("cycle") == cycle].drop(
            ("ours", OURS_SETTINGS, cycle), errors="ignore")
        best = theirs.max() if theirs.notna().any() else float("nan")
        who = learner_label(*theirs.idxmax()[:2]) if theirs.notna().any() else "none on trace"
        ok = (np.isnan(best) and not np.isnan(mine)) or mine >= best
        lines.append(f"- {cycle}: ours {_pct(mine)}, best SB3 {_pct(best)} ({who}): "
                     f"{'met' if ok else 'NOT met'}")
    wall = final.groupby(["algo", "settings", "seed"]).wall_s.first().groupby(
        level=[0, 1]).median()
    mine_s = wall.xs("ours").iloc[0]
    fastest = wall.drop("ours", level=0)
    ratio = mine_s / fastest.min()
    lines.append(f"- training time: ours {mine_s:.0f} s, fastest SB3 {fastest.min():.0f} s "
                 f"({learner_label(*fastest.idxmin())}), ratio {ratio:.2f}: "
                 f"{'met' if ratio <= 0.5 else 'NOT met'} (at most 0.5)")
    return ["Criteria (medians over seeds):", *lines]


def figure(curve: pd.DataFrame, experiment: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vehicles = list(dict.fromkeys(curve.vehicle))
    cycles = list(dict.fromkeys(curve.cycle))
    fig, axes = plt.subplots(len(vehicles), len(cycles), figsize=(3.2 * len(cycles),
                             2.8 * len(vehicles)), squeeze=False, sharex=True)
    for i, vehicle in enumerate(vehicles):
        for j, cycle in enumerate(cycles):
            ax = axes[i][j]
            cell = curve[(curve.vehicle == vehicle) & (curve.cycle == cycle)]
            for (algo, settings), group in cell.groupby(["algo", "settings"], sort=False):
                stats = group.assign(share=on_trace_share(group)).groupby(
                    "env_steps").share.agg(["median", "min", "max"])
                (line,) = ax.plot(stats.index, stats["median"], marker=".",
                                  label=learner_label(algo, settings))
                ax.fill_between(stats.index, stats["min"], stats["max"], alpha=0.2,
                                color=line.get_color())
            ax.axhline(100.0, color="k", lw=0.8, ls="--")
            ax.set_title(f"{vehicle}, {cycle}", fontsize=9)
            ax.grid(alpha=0.3)
            if i == len(vehicles) - 1:
                ax.set_xlabel("environment steps")
            if j == 0:
                ax.set_ylabel("share of DP (%)")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"experiment={experiment}: share of DP against training steps "
                 "(median and range over seeds; gaps: off trace)")
    fig.tight_layout()
    return fig


def write_outputs(out: Path, curve_new: pd.DataFrame, experiment: str) -> Path:
    from hev_rl import runs

    curve = merge(out / "peers_curve.csv", curve_new)
    last = curve.groupby(CELL_KEYS).episode.transform("max") == curve.episode
    final = curve[last].reset_index(drop=True)
    runs.write_frame(out / "peers_curve.csv", curve)
    runs.write_frame(out / "peers.csv", final)
    runs.write_atomic(out / "peers.md", markdown(final, experiment) + "\n")
    runs.save_figure(figure(curve, experiment), out / "peers.png")
    return out / "peers.csv"


# ---------------------------------------------------------------------------------------------

_DP_CACHE: dict = {}  # per process: DP once per (vehicle, cycle)


def _run_one_cell(cell: tuple) -> pd.DataFrame:
    """One learner on one (vehicle, seed), composed and scored in the calling process."""
    experiment, vehicle, seed, episodes, algo, settings, cycles, score_every = cell
    problem = compose_problem(experiment, vehicle, seed, episodes)
    frame = run_cell(algo, settings, problem, Scorer(problem, list(cycles), _DP_CACHE),
                     score_every)
    return frame


def main(argv: list[str] | None = None) -> int:
    from hev_rl.errors import HevRlError

    try:
        args = parse_args(argv)
        # Compose and build every problem before training anything, so that a bad vehicle or
        # config fails at once and writes nothing.
        problems = {(v, s): compose_problem(args.experiment, v, s, args.episodes)
                    for v in args.vehicles for s in args.seeds}
        from hev_rl.env import PowerSplitEnv

        for problem in problems.values():
            PowerSplitEnv(problem.vehicle, problem.train_cycle, problem.env_cfg,
                          problem.reward_cfg)
    except (InputError, HevRlError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    # Our agent has one set of settings: the experiment's config.
    learners = [(a, s) for a in args.algos
                for s in ([OURS_SETTINGS] if a == "ours" else args.settings)]
    cells = [(args.experiment, v, s, args.episodes, algo, settings, tuple(args.cycles),
              args.score_every) for v in args.vehicles for s in args.seeds
             for algo, settings in learners]
    frames = []
    if args.jobs == 1:
        done = map(_run_one_cell, cells)
    else:
        import multiprocessing

        from _bench import worker_pool

        # Spawned workers: no torch or numba state forked from this process.
        pool = worker_pool(args.jobs, multiprocessing.get_context("spawn"))
        done = pool.map(_run_one_cell, cells)
    for (_, vehicle, seed, _, algo, settings, _, _), frame in zip(cells, done, strict=True):
        frames.append(frame)
        final = frame[frame.episode == frame.episode.max()]
        shares = " ".join(f"{r.cycle} {r.share_of_dp_pct:.1f}%{'' if r.on_dp_trace else '*'}"
                          for r in final.itertuples())
        print(f"{learner_label(algo, settings):16s} {vehicle} s{seed}: "
              f"{final.wall_s.iloc[0]:.1f} s, {final.env_steps_per_s.iloc[0]:.0f} steps/s, "
              f"{shares} (*: off DP's trace; scoring {frame.attrs['scoring_s']:.0f} s)",
              flush=True)
    print(write_outputs(args.out, pd.concat(frames, ignore_index=True), args.experiment))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
