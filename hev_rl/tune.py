"""`hev-rl tune`: Bayesian optimisation (Optuna, TPE) of the reward coefficients a1, a2, a3, beta.

Each trial is a training run composed from the same config as `hev-rl train`, with the reward
coefficients drawn from the search space in `conf/tune/`. After every episode the policy is
evaluated deterministically on the validation cycles (default: the paper's transfer cycles) and
scored; a median pruner stops hopeless trials early.

Objective (`tune.objective`):
  energy  minimise  sum over validation cycles of total_kwh
                    + miss_penalty_kwh_per_mps * sum of max(0, max speed miss - miss_tolerance_mps)
          A trace miss is a penalty, not a hard constraint: a constraint would give TPE nothing
          to learn from in the (early, common) trials that miss the trace somewhere, while a
          penalty of 10 kWh per m/s dwarfs any energy a miss could save.
  pareto  minimise (sum of total_kwh, sum of max speed miss) jointly; the study keeps the
          Pareto front (multi-objective TPE; Optuna cannot prune multi-objective trials).
  vs_dp   minimise  mean over validation cycles of 100 x (SOC-corrected fuel / DP's - 1)
                    + miss_penalty_pct_per_mps * sum of max(0, max speed miss - miss_tolerance_mps)
          the charge-sustaining score: % above the optimum, what `transfer --optimal` reports.
          DP runs once per validation cycle from the run's start SOC (cached per worker).
  auto    vs_dp where the run starts charge-sustaining (env.init_soc set), else energy.
The space searched is `tune.space.<reward.type>`: the paper's a1, a2, a3, beta, or the
equivalent-fuel reward's coefficients.

The study lives in a storage (default: SQLite `study.db` in the run folder; a PostgreSQL URL lets
several machines share it). A second call with the same storage and study name adds trials;
`tune.n_jobs` worker processes share the study on one machine. Each trial sends a heartbeat; a
trial whose worker died is marked failed by the next worker and retried with the same
coefficients. A trial that crashes or scores NaN is recorded as failed and the study goes on.

The run folder (default outputs/tune/<study_name>, shared by every call on that study) holds
trials.csv, best_reward.yaml (usable as `hev-rl train reward=<path>`), optimisation_history.png,
param_importances.png (or pareto_front.png), and trials/trial_<n>/ with each trial's training run.
"""

from __future__ import annotations

import math
import multiprocessing
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from hev_rl import runs
from hev_rl.errors import HevRlError

SPACE_KEYS = {"paper": ("a1", "a2", "a3", "beta"),
              "equivalent_fuel": ("a1", "soc_feedback", "a2", "a2_per_mps")}
OBJECTIVES = ("auto", "energy", "pareto", "vs_dp")


def resolved_objective(cfg: DictConfig) -> str:
    """tune.objective with auto resolved: vs_dp for a charge-sustaining start, else energy."""
    if cfg.tune.objective == "auto":
        return "vs_dp" if cfg.env.init_soc is not None else "energy"
    return str(cfg.tune.objective)


def search_space(cfg: DictConfig):
    """The part of tune.space for the run's reward type."""
    from hev_rl.powersplit.reward import reward_type

    kind = reward_type(cfg.reward)
    if kind not in cfg.tune.space:
        raise HevRlError(f"tune.space has no space for reward.type={kind!r}: add tune.space.{kind}")
    return kind, cfg.tune.space[kind]


def run_folder(cfg: DictConfig) -> Path:
    return Path(cfg.run_dir) if cfg.run_dir else runs.OUTPUT_ROOT / "tune" / cfg.tune.study_name


def storage_url(cfg: DictConfig) -> str:
    if cfg.tune.storage:
        return str(cfg.tune.storage)
    return f"sqlite:///{(run_folder(cfg) / 'study.db').resolve()}"


def check_tune_config(cfg: DictConfig) -> None:
    t = cfg.tune
    if t.objective not in OBJECTIVES:
        raise HevRlError(f"tune.objective={t.objective!r}: allowed {', '.join(OBJECTIVES)}")
    for key in ("n_trials", "n_jobs"):
        if not (isinstance(t[key], int) and t[key] >= 1):
            raise HevRlError(f"tune.{key}={t[key]!r}: must be an integer >= 1")
    kind, space = search_space(cfg)
    unknown = set(space) - set(SPACE_KEYS[kind])
    if unknown:
        raise HevRlError(f"tune.space.{kind} has unknown key(s) {sorted(unknown)}; allowed "
                         f"{', '.join(SPACE_KEYS[kind])}")
    for name, spec in space.items():
        low, high = float(spec.low), float(spec.high)
        if not (0 <= low < high) or (spec.get("log") and low <= 0):
            raise HevRlError(f"tune.space.{kind}.{name}: need 0 <= low < high (low > 0 with "
                             "log: true)")
    if resolved_objective(cfg) == "vs_dp" and cfg.env.init_soc is None:
        raise HevRlError("tune.objective=vs_dp scores against the charge-sustaining DP: set "
                         "env.init_soc (e.g. experiment=cs or env.init_soc=cs)")
    if not t.validation_cycles:
        raise HevRlError("tune.validation_cycles is empty: give at least one cycle")
    from hev_rl.resolve import check_train_config, resolve_cycle

    for name in t.validation_cycles:  # a bad name fails here, not in every trial
        resolve_cycle(name)
    check_train_config(cfg)
    for key in ("n_startup_trials", "max_retry"):
        if isinstance(t[key], bool) or not isinstance(t[key], int) or t[key] < 0:
            raise HevRlError(f"tune.{key}={t[key]!r}: must be an integer >= 0")
    for key in ("n_startup_trials", "n_warmup_steps"):
        value = t.pruner[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise HevRlError(f"tune.pruner.{key}={value!r}: must be an integer >= 0")
    for key in ("miss_tolerance_mps", "miss_penalty_kwh_per_mps", "miss_penalty_pct_per_mps"):
        if not t[key] >= 0:
            raise HevRlError(f"tune.{key}={t[key]!r}: must be a number >= 0")
    if not (isinstance(t.heartbeat_interval_s, int) and t.heartbeat_interval_s >= 1):
        raise HevRlError(f"tune.heartbeat_interval_s={t.heartbeat_interval_s!r}: must be a whole "
                         "number of seconds >= 1")
    if not (isinstance(t.grace_period_s, int) and t.grace_period_s > t.heartbeat_interval_s):
        raise HevRlError(f"tune.grace_period_s={t.grace_period_s!r}: must be a whole number of "
                         f"seconds above tune.heartbeat_interval_s ({t.heartbeat_interval_s})")
    if not str(t.study_name).strip():
        raise HevRlError("tune.study_name is empty: give the study a name")
    runs.check_creatable(run_folder(cfg), "run_dir")
    check_storage_url(cfg)


STORAGE_SCHEMES = ("sqlite", "postgresql", "mysql")


def check_storage_url(cfg: DictConfig) -> None:
    """tune.storage: an SQLAlchemy URL of a scheme Optuna's RDB storage takes, and for SQLite a
    file whose folder can be made, checked before anything is written."""
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError

    url = storage_url(cfg)
    try:
        parsed = make_url(url)
    except ArgumentError:
        raise HevRlError(f"tune.storage={url!r} is not a database URL; e.g. "
                         "sqlite:////abs/path/study.db or postgresql://user:pw@host/db") from None
    backend = parsed.get_backend_name()
    if backend not in STORAGE_SCHEMES:
        raise HevRlError(f"tune.storage={url}: database {backend!r}; allowed "
                         f"{', '.join(STORAGE_SCHEMES)} (e.g. sqlite:////abs/path/study.db)")
    if backend == "sqlite":
        if not parsed.database or parsed.database == ":memory:":
            raise HevRlError(f"tune.storage={url}: an SQLite storage needs a file, e.g. "
                             "sqlite:////abs/path/study.db (in memory, the workers share nothing)")
        database = Path(parsed.database)
        try:
            runs.check_creatable(database.parent, "folder")
        except HevRlError as exc:
            raise HevRlError(f"tune.storage={url}: its {str(exc).replace('folder=', 'folder ', 1)}"
                             ) from None
        if database.exists() and not database.is_file():
            raise HevRlError(f"tune.storage={url}: {database} is not a file")


def make_storage(cfg: DictConfig):
    import warnings

    import optuna
    from optuna.storages import RDBStorage, RetryHeartbeatStaleTrialCallback

    # Heartbeats and their retry callback are flagged experimental on every use.
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)

    url = storage_url(cfg)
    if url.startswith("sqlite:///"):
        try:
            Path(url[len("sqlite:///"):]).parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise HevRlError(f"tune.storage={url}: its folder cannot be made "
                             f"({exc.strerror})") from None
    last_error: Exception | None = None
    # Two workers opening a new storage at once race to create its tables; the loser sees an
    # integrity or operational error, and on a second look finds the tables there.
    for attempt in range(6):
        try:
            return RDBStorage(
                url,
                heartbeat_interval=int(cfg.tune.heartbeat_interval_s),
                grace_period=int(cfg.tune.grace_period_s),
                heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(
                    max_retry=int(cfg.tune.max_retry)),
                engine_kwargs={"pool_pre_ping": True} if not url.startswith("sqlite") else None,
            )
        except (ImportError, ModuleNotFoundError) as exc:
            raise HevRlError(f"tune.storage={url}: its database driver is missing ({exc}); for "
                             'PostgreSQL: pip install "psycopg[binary]"') from None
        except optuna.exceptions.OptunaError as exc:
            raise HevRlError(f"tune.storage={url}: {exc}") from None
        except Exception as exc:  # sqlalchemy's errors: a creation race, or no server there
            last_error = exc
            text = str(exc).lower()
            if not any(word in text for word in ("unique", "already exists", "locked")):
                break  # not a race (e.g. the server is unreachable): say so at once
            time.sleep(0.2 * 2**attempt)
    raise HevRlError(f"tune.storage={url}: cannot open it ({type(last_error).__name__}: "
                     f"{str(last_error).splitlines()[0]})") from None


def trial_seeded_tpe(seed: int, n_startup_trials: int):
    """TPE whose random draws in trial n are seeded by (seed, n).

    A sampler seeded once would make every worker of a study draw the same random start-up
    trials (two workers, one seed: the same coefficients twice). Trial numbers are unique in a
    study, so seeding per trial gives distinct draws across workers and machines, and the same
    draws for the same trial number on a rerun. `constant_liar` keeps concurrent TPE
    suggestions apart once the start-up trials are done.
    """
    import optuna

    class TrialSeededTPESampler(optuna.samplers.TPESampler):
        def before_trial(self, study, trial) -> None:
            state = np.random.SeedSequence([seed, trial.number]).generate_state(2)
            # Optuna keeps its generators in LazyRandomState objects (TPE and its random
            # start-up sampler); reseed both where this Optuna has them.
            for holder, value in ((self, state[0]), (getattr(self, "_random_sampler", None),
                                                     state[1])):
                rng = getattr(getattr(holder, "_rng", None), "rng", None)
                if rng is not None:
                    rng.seed(int(value))
            super().before_trial(study, trial)

    return TrialSeededTPESampler(seed=seed, multivariate=True, constant_liar=True,
                                 n_startup_trials=n_startup_trials)


def load_study(cfg: DictConfig):
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    directions = (["minimize", "minimize"] if resolved_objective(cfg) == "pareto"
                  else ["minimize"])
    sampler = trial_seeded_tpe(int(cfg.seed), int(cfg.tune.n_startup_trials))
    pruner = optuna.pruners.MedianPruner(n_startup_trials=int(cfg.tune.pruner.n_startup_trials),
                                         n_warmup_steps=int(cfg.tune.pruner.n_warmup_steps))
    return optuna.create_study(study_name=str(cfg.tune.study_name), storage=make_storage(cfg),
                               directions=directions, sampler=sampler, pruner=pruner,
                               load_if_exists=True)


# What a call may change on a study it shares with others: how many trials it adds and where, how
# it shows them. Everything else defines the objective, and trials scored on different ones
# cannot be ranked together.
_CALL_ONLY = {"seed", "run_dir", "tune.study_name", "tune.storage", "tune.n_trials",
              "tune.n_jobs", "tune.heartbeat_interval_s", "tune.grace_period_s", "tune.max_retry",
              "tune.n_startup_trials", "tune.pruner.n_startup_trials",
              "tune.pruner.n_warmup_steps",
              "train.progress", "train.tensorboard", "train.resume", "train.interrupt_at_step"}
SETUP_ATTR = "hev_rl_setup"
# Config keys added since set-ups were first recorded, with the value a study made before them
# trained with (agent=sac came with agent.algorithm; every earlier study is DDPG).
_ADDED_SINCE = {"agent.algorithm": "ddpg"}


def study_setup(cfg: DictConfig) -> dict[str, Any]:
    """The settings that define a study's objective: the composed config, flattened to dotted
    keys, less what a call may change (_CALL_ONLY)."""
    from hev_rl.config import flat_config

    return flat_config(cfg, _CALL_ONLY)


def check_study_setup(study, cfg: DictConfig) -> None:
    """Refuse a call whose set-up differs from the one the study's trials were scored on (their
    objectives would be ranked together, and best_reward.yaml mix the two); a new study, or one
    made before set-ups were recorded, takes this call's."""
    import json

    mine = study_setup(cfg)
    recorded = study.user_attrs.get(SETUP_ATTR)
    if recorded is None:
        study.set_user_attr(SETUP_ATTR, json.dumps(mine, sort_keys=True, default=str))
        return
    # a key added to the config after the study was recorded reads as the value that
    # reproduces what it had then
    theirs = {**_ADDED_SINCE, **json.loads(recorded)}
    mine = json.loads(json.dumps(mine, sort_keys=True, default=str))
    # what names a set-up first (the preset, the vehicle, the cycle), then the rest
    first = ("experiment_name", "vehicle.", "cycle.", "reward.type", "tune.objective")
    differ = sorted((k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k)),
                    key=lambda k: (next((n for n, p in enumerate(first) if k.startswith(p)),
                                        len(first)), k))
    if not differ:
        return
    shown = ", ".join(f"{k}: {theirs.get(k, '(absent)')!r} there, {mine.get(k, '(absent)')!r} here"
                      for k in differ[:3])
    more = f" and {len(differ) - 3} more" if len(differ) > 3 else ""
    raise HevRlError(f"tune.study_name={cfg.tune.study_name!r} holds trials of another set-up "
                     f"({shown}{more}); give this one its own tune.study_name=NAME, or repeat the "
                     "study's settings")


def sample_reward(trial, cfg: DictConfig) -> dict[str, float]:
    """The reward config of a trial: the base reward with the searched coefficients drawn."""
    reward = OmegaConf.to_container(cfg.reward, resolve=True)
    for name, spec in search_space(cfg)[1].items():
        reward[name] = trial.suggest_float(name, float(spec.low), float(spec.high),
                                           log=bool(spec.get("log", False)))
    return reward


def score(evaluations: dict[str, Any], cfg: DictConfig,
          dp_fuel_kwh: dict[str, float] | None = None) -> tuple[float, float]:
    """(objective value, sum of max speed miss) over the validation cycles; see the module
    docstring. vs_dp needs `dp_fuel_kwh`: DP's SOC-corrected fuel per validation cycle."""
    objective = resolved_objective(cfg)
    miss = sum(ev.result.max_speed_miss_mps for ev in evaluations.values())
    excess = sum(max(0.0, ev.result.max_speed_miss_mps - float(cfg.tune.miss_tolerance_mps))
                 for ev in evaluations.values())
    if objective == "vs_dp":
        above_pct = [100.0 * (ev.result.soc_corrected_fuel_kwh / dp_fuel_kwh[name] - 1.0)
                     for name, ev in evaluations.items()]
        return (float(np.mean(above_pct)) + float(cfg.tune.miss_penalty_pct_per_mps) * excess,
                miss)
    energy = sum(ev.result.total_kwh for ev in evaluations.values())
    penalised = energy + float(cfg.tune.miss_penalty_kwh_per_mps) * excess
    return (penalised, miss) if objective == "energy" else (energy, miss)


_DP_CACHE: dict[tuple, float] = {}


def dp_references(veh, cycles: dict, env_cfg: dict) -> dict[str, float]:
    """DP's SOC-corrected fuel per cycle from the run's start SOC (charge sustaining), at the
    run's a_max; computed once per worker process and reused by its trials."""
    from hev_rl.benchmarks import optimal
    from hev_rl.powersplit.setup import start_soc
    from hev_rl.resolve import env_settings

    out = {}
    env = env_settings(env_cfg)
    for name, cyc in cycles.items():
        init_soc = start_soc(veh, cyc, env)
        key = (repr(veh.describe()), name, init_soc, float(env_cfg["a_max"]))
        if key not in _DP_CACHE:
            _DP_CACHE[key] = float(optimal(veh, cyc, "dp", init_soc=init_soc,
                                           a_max=float(env_cfg["a_max"])).soc_corrected_fuel_kwh)
        out[name] = _DP_CACHE[key]
    return out


def trial_config(cfg: DictConfig, reward: dict[str, float], trial_dir: Path) -> DictConfig:
    """The training config of a trial: the tune config without its `tune` node."""
    train_cfg = OmegaConf.masked_copy(cfg, [k for k in cfg if k != "tune"])
    train_cfg.reward = OmegaConf.create(reward)
    train_cfg.run_dir = str(trial_dir)
    train_cfg.train.progress = False
    train_cfg.train.resume = None
    return train_cfg


def objective(trial, cfg: DictConfig):
    import optuna

    from hev_rl.controllers.policy import evaluate_policy
    from hev_rl.resolve import resolve_cycle, resolve_training
    from hev_rl.train import TrainingInterrupted, train_resolved

    reward = sample_reward(trial, cfg)
    trial_dir = run_folder(cfg) / "trials" / f"trial_{trial.number:04d}"
    if trial_dir.exists():  # a retried trial: keep the failed attempt's folder beside it
        trial_dir = trial_dir.with_name(f"{trial_dir.name}_retry_{int(time.time())}")
    # Resolved once, as `hev-rl train` resolves it: the validation environments price charge
    # at the training cycle's fitted (or A-ECMS's) s0, as every later evaluation of the run.
    training = resolve_training(trial_config(cfg, reward, trial_dir))
    veh = training.setup.vehicle
    cycles = {name: resolve_cycle(name) for name in cfg.tune.validation_cycles}
    setups = {name: training.setup.on(cyc) for name, cyc in cycles.items()}
    scores: list[tuple[float, float]] = []
    objective_name = resolved_objective(cfg)
    env_cfg = OmegaConf.to_container(training.cfg.env, resolve=True)
    dp = dp_references(veh, cycles, env_cfg) if objective_name == "vs_dp" else None

    def after_episode(episode: int, agent) -> None:
        evaluations = {name: evaluate_policy(agent, setup) for name, setup in setups.items()}
        scores.append(score(evaluations, cfg, dp))
        trial.set_user_attr("episodes_done", episode)
        if objective_name != "pareto":
            trial.report(scores[-1][0], step=episode)
            if trial.should_prune():
                raise optuna.TrialPruned(f"pruned after episode {episode}")

    trial.set_user_attr("run_dir", str(trial_dir))
    try:
        train_resolved(training, episode_callback=after_episode)
    except TrainingInterrupted:
        # Ctrl-C stops the study: as an Exception it would be one failed trial, and the study
        # would go on to the next (Optuna records a KeyboardInterrupt as failed and re-raises it).
        raise KeyboardInterrupt from None
    energy, miss = scores[-1]
    trial.set_user_attr("validation_miss_mps", miss)
    if not all(math.isfinite(v) for v in (energy, miss)):
        return float("nan")  # Optuna records a NaN objective as a failed trial
    return (energy, miss) if objective_name == "pareto" else energy


def _optimize(cfg: DictConfig, n_trials: int, progress: bool) -> None:
    """One worker: run `n_trials` trials of the study (failures recorded, not raised)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = load_study(cfg)
    bar = _bar(n_trials, progress)

    def tick(study_, frozen) -> None:
        bar.update(1)
        bar.set_postfix_str(f"trial {frozen.number}: {frozen.state.name.lower()}")

    try:
        study.optimize(lambda t: objective(t, cfg), n_trials=n_trials, callbacks=[tick],
                       catch=(Exception,), gc_after_trial=True)
    finally:
        bar.close()


def _worker(cfg_yaml: str, n_trials: int) -> None:
    _optimize(OmegaConf.create(cfg_yaml), n_trials, progress=False)


def _bar(total: int, enabled: bool):
    from hev_rl.progress import progress_bar

    return progress_bar(total, "tune", unit="trial", disable=not enabled)


def split_trials(n_trials: int, n_jobs: int) -> list[int]:
    """n_trials over n_jobs workers, as evenly as possible (workers with none are not started)."""
    base, extra = divmod(n_trials, n_jobs)
    return [base + (1 if k < extra else 0) for k in range(n_jobs) if base + (k < extra) > 0]


def tune(cfg: DictConfig) -> Path:
    """Run `tune.n_trials` more trials of the study; write the study's outputs; return the folder."""
    check_tune_config(cfg)
    folder = run_folder(cfg)
    # create (or check) the study before any worker starts, or anything is made
    check_study_setup(load_study(cfg), cfg)
    folder.mkdir(parents=True, exist_ok=True)
    shares = split_trials(int(cfg.tune.n_trials), int(cfg.tune.n_jobs))
    if len(shares) == 1:
        _optimize(cfg, shares[0], progress=bool(cfg.train.progress))
    else:
        _run_workers(cfg, shares)
    write_outputs(cfg)
    return folder


def _run_workers(cfg: DictConfig, shares: list[int]) -> None:
    """Worker processes (spawned: no forked torch/numba state) sharing the study's storage."""
    ctx = multiprocessing.get_context("spawn")
    cfg_yaml = OmegaConf.to_yaml(cfg, resolve=True)
    study = load_study(cfg)
    done_before = len(study.get_trials(deepcopy=False))
    workers = [ctx.Process(target=_worker, args=(cfg_yaml, n), daemon=False) for n in shares]
    for proc in workers:
        proc.start()
    bar = _bar(sum(shares), bool(cfg.train.progress))
    try:
        while any(p.is_alive() for p in workers):
            time.sleep(2.0)
            finished = [t for t in study.get_trials(deepcopy=False)[done_before:]
                        if t.state.is_finished()]
            if min(len(finished), bar.total) != bar.n:
                bar.n = min(len(finished), bar.total)
                bar.refresh()
    except KeyboardInterrupt:
        for proc in workers:
            proc.terminate()
        raise
    finally:
        for proc in workers:
            proc.join()
        bar.close()


def trials_frame(study) -> pd.DataFrame:
    rows = []
    for t in study.get_trials(deepcopy=False):
        row = {"number": t.number, "state": t.state.name, **{f"param_{k}": v for k, v in
                                                             t.params.items()}}
        values = t.values or []
        names = ["value"] if len(study.directions) == 1 else ["energy_kwh", "miss_mps"]
        row.update({name: (values[k] if k < len(values) else np.nan)
                    for k, name in enumerate(names)})
        row["episodes_done"] = t.user_attrs.get("episodes_done")
        row["duration_s"] = t.duration.total_seconds() if t.duration else np.nan
        row["run_dir"] = t.user_attrs.get("run_dir")
        rows.append(row)
    return pd.DataFrame(rows)


def write_outputs(cfg: DictConfig) -> None:
    """trials.csv, best_reward.yaml and the figures, from everything in the study so far."""
    import warnings

    import matplotlib

    matplotlib.use("Agg")
    import optuna
    from optuna.visualization import matplotlib as ovm

    # Optuna flags its matplotlib plots as experimental on every call.
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)

    folder = run_folder(cfg)
    study = load_study(cfg)
    runs.write_frame(folder / "trials.csv", trials_frame(study))
    runs.write_atomic(folder / "dashboard.txt", dashboard_notes(cfg))
    complete = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    if not complete:
        return
    if len(study.directions) == 1:
        best = study.best_trial
        reward = {**OmegaConf.to_container(cfg.reward, resolve=True), **best.params}
        header = (f"# Tuned by hev-rl tune: study {cfg.tune.study_name!r}, trial {best.number}, "
                  f"objective {best.value:.4f}\n")
        runs.write_atomic(folder / "best_reward.yaml",
                          header + OmegaConf.to_yaml(OmegaConf.create(reward)))
        _save_plot(ovm.plot_optimization_history(study), folder / "optimisation_history.png")
        if len(complete) >= 2 and len(study.best_trial.params) > 1:
            try:
                with warnings.catch_warnings():
                    # With few trials Optuna warns that every importance is equal (a UserWarning
                    # with its own file path); the figure shows it, so the warning is noise.
                    warnings.simplefilter("ignore", UserWarning)
                    figure = ovm.plot_param_importances(study)
                _save_plot(figure, folder / "param_importances.png")
            except (RuntimeError, ValueError):
                pass  # importances need variation in the completed trials
    else:
        _save_plot(ovm.plot_pareto_front(study, target_names=["energy (kWh)", "miss (m/s)"]),
                   folder / "pareto_front.png")


def dashboard_notes(cfg: DictConfig) -> str:
    """How to watch the study live in a browser (optuna-dashboard reads the same storage)."""
    return (f"Study {cfg.tune.study_name!r}: watch it, while it runs or after, with\n"
            f"    pip install -e '.[dashboard]'\n"
            f"    optuna-dashboard {storage_url(cfg)}\n"
            "and open http://127.0.0.1:8080/ (options: --host, --port).\n")


def _save_plot(ax, path: Path) -> None:
    fig = ax.figure if hasattr(ax, "figure") else ax[0].figure
    runs.save_figure(fig, path)

