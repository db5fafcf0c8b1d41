"""Multirun: `hev-rl train -m vehicle=prius,volt seed=0,1,2`, on Hydra's sweeper and launchers.

The overrides are expanded with Hydra's own sweeper syntax (lists `a,b`, `range(0,3)`,
`glob(*)` over a config group) into the cross product of jobs. Every job is composed and checked
before the first one starts, so a bad value anywhere in the sweep ends the command with one line
and nothing written. Then Hydra's launcher chosen with `hydra/launcher=NAME` runs the jobs:
`basic` (default, one after another, in this process), `joblib` (local worker processes,
`hydra.launcher.n_jobs`) or `submitit_slurm` / `submitit_local` (a Slurm cluster, or the same
executor on this machine).

The sweep folder `outputs/multirun/<time>/` (or `hydra.sweep.dir=DIR`) holds one normal run
folder per job (`<job number>/`) and the index `sweep.csv`: job, overrides, run_dir, status
(pending, running, done, failed) and the error of a failed job. Each job updates its own row
under a file lock as it starts and ends, so an index of a sweep killed mid-way says which jobs
finished; a failed job is marked failed and the others go on.
"""

from __future__ import annotations

import csv
import fcntl
import functools
import io
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from hev_rl import runs
from hev_rl.errors import HevRlError

COMMANDS = ("train", "simulate", "optimal")
INDEX_COLUMNS = ["job", "overrides", "run_dir", "status", "error"]
# Keys a sweep sets itself, per job, or that make no sense in a grid.
_REFUSED_KEYS = {"run_dir": "each job's run folder is <sweep folder>/<job number>",
                 "train.resume": "resume one run at a time: hev-rl train train.resume=DIR"}


def is_hydra_override(override: str) -> bool:
    key = override.split("=", 1)[0].lstrip("+~")
    return key == "hydra" or key.startswith(("hydra.", "hydra/"))


def sweep_overrides(overrides: Sequence[str]) -> list[str]:
    """The overrides that give several values (`seed=0,1`, `range(..)`, `glob(..)`)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    found = []
    parser = OverridesParser.create()
    for override in overrides:
        try:
            if parser.parse_override(override).is_sweep_override():
                found.append(override)
        except HydraException:
            pass  # not Hydra's syntax: composing the config says what is wrong
    return found


def _raise_one_line(exc: Exception) -> None:
    from hev_rl.config import _one_line

    raise HevRlError(_one_line(exc)) from None


def expand(overrides: Sequence[str], config_loader=None) -> list[list[str]]:
    """The jobs of a sweep: Hydra's BasicSweeper expansion of `overrides` (cross product, in
    the order given), each job a list of plain `key=value` overrides."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    for override in overrides:
        if "=" not in override:
            raise HevRlError(f"override {override!r} is not of the form key=value")
        key = override.split("=", 1)[0].lstrip("+~")
        if key in _REFUSED_KEYS:
            raise HevRlError(f"{key} cannot be set in a multirun: {_REFUSED_KEYS[key]}")
    try:
        parsed = OverridesParser.create(config_loader=config_loader).parse_overrides(list(overrides))
        batches = BasicSweeper.split_arguments(parsed, max_batch_size=None)
    except HydraException as exc:
        _raise_one_line(exc)
    return [list(job) for batch in batches for job in batch]


# --- checking a job without running it --------------------------------------------------------

def check_job(command: str, cfg: DictConfig) -> None:
    """Everything the command would refuse, short of doing its work."""
    from hev_rl.config import vehicle_from_config
    from hev_rl.sim.cycle import cycle_from_config

    veh = vehicle_from_config(cfg.vehicle)
    cyc = cycle_from_config(cfg.cycle)
    if command == "train":
        from hev_rl.resolve import resolve_training

        resolve_training(cfg)  # every check the training makes before it starts
    elif command == "simulate":
        from hev_rl.sim.drive import check_init_soc, shield_mode

        shield_mode(cfg.shield, "shield")
        if cfg.init_soc is not None:
            check_init_soc(veh, cfg.init_soc)
        if cfg.strategy != "rule":
            try:
                share = float(cfg.strategy)
            except ValueError:
                raise HevRlError(f"strategy={cfg.strategy!r}: allowed 'rule' or a number >= 0 "
                                 "(the engine's share of the cycle power)") from None
            if not share >= 0 or share == float("inf"):
                raise HevRlError(f"strategy={cfg.strategy}: the engine's share must be a finite "
                                 "number >= 0")
    elif command == "optimal":
        from hev_rl.benchmarks import check_method
        from hev_rl.optimal.problem import make_problem, settings_from_config

        check_method(cfg.method)
        make_problem(veh, cyc, cfg.init_soc, settings_from_config(cfg))


# --- the index ------------------------------------------------------------------------------

def index_path(sweep_dir: Path) -> Path:
    return Path(sweep_dir) / "sweep.csv"


def read_index(sweep_dir: Path) -> list[dict[str, str]]:
    with open(index_path(sweep_dir), newline="") as handle:
        return list(csv.DictReader(handle))


def _write_index(sweep_dir: Path, rows: list[dict[str, Any]]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=INDEX_COLUMNS)
    writer.writeheader()
    writer.writerows(rows)
    runs.write_atomic(index_path(sweep_dir), buffer.getvalue())


def update_index(sweep_dir: Path, job: int, **fields: Any) -> None:
    """Set fields of one job's row; jobs in other processes do the same, so under a lock."""
    sweep_dir = Path(sweep_dir)
    with open(sweep_dir / ".sweep.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            rows = read_index(sweep_dir)
            for row in rows:
                if int(row["job"]) == job:
                    row.update({k: "" if v is None else str(v) for k, v in fields.items()})
            _write_index(sweep_dir, rows)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


# --- running --------------------------------------------------------------------------------

def _run_command(command: str, cfg: DictConfig) -> Path:
    if command == "train":
        from hev_rl.train import train

        return train(cfg, [])
    if command == "simulate":
        from hev_rl.simulate import simulate_from_config

        return simulate_from_config(cfg)[1]
    from hev_rl.benchmarks import optimal_from_config

    return optimal_from_config(cfg)[1]


def run_job(command: str, sweep_dir: str, cfg: DictConfig) -> str:
    """One job, as the launcher calls it (in this process or a worker): the command on the
    launcher's composed config, with the run folder the launcher made for it."""
    from hydra.core.hydra_config import HydraConfig

    job = int(HydraConfig.get().job.num)
    job_dir = Path(HydraConfig.get().runtime.output_dir)
    cfg = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    cfg.run_dir = str(job_dir)
    update_index(Path(sweep_dir), job, status="running")
    try:
        run_dir = _run_command(command, cfg)
    except BaseException as exc:
        update_index(Path(sweep_dir), job, status="failed",
                     error=f"{type(exc).__name__}: {exc}".splitlines()[0][:300])
        raise
    update_index(Path(sweep_dir), job, status="done", error="")
    return str(run_dir)


def default_sweep_dir() -> Path:
    """outputs/multirun/<time> (a suffix if taken is chosen by `runs.claim_dir`, which makes it
    this sweep's own)."""
    return runs.OUTPUT_ROOT / "multirun" / runs.timestamp()


def multirun(command: str, overrides: Sequence[str],
             echo: Callable[[str], None] = print) -> tuple[Path, list[dict[str, str]]]:
    """Check every job, then launch them all; returns the sweep folder and its index rows."""
    from hydra import initialize_config_dir
    from hydra._internal.callbacks import Callbacks
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.plugins import Plugins
    from hydra.errors import HydraException
    from hydra.types import HydraContext, RunMode
    from omegaconf.errors import OmegaConfBaseException

    from hev_rl.config import compose, conf_dir, rewrite_overrides

    if command not in COMMANDS:
        raise HevRlError(f"{command} has no multirun; allowed: {', '.join(COMMANDS)}")
    hydra_overrides = [o for o in overrides if is_hydra_override(o)]
    if any(o.lstrip("+~").startswith("hydra.sweep.subdir") for o in hydra_overrides):
        raise HevRlError("hydra.sweep.subdir cannot be set: each job's run folder is <sweep "
                         "folder>/<job number>, as sweep.csv lists it")
    job_args = [o for o in overrides if not is_hydra_override(o)]
    given_dir = [o.split("=", 1)[1] for o in hydra_overrides if o.startswith("hydra.sweep.dir=")]
    sweep_dir = Path(given_dir[-1]) if given_dir else default_sweep_dir()
    (runs.check_new_run_dir if given_dir else runs.check_creatable)(sweep_dir, "hydra.sweep.dir")

    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        jobs = expand(job_args, GlobalHydra.instance().config_loader()) if job_args else [[]]
    for number, job in enumerate(jobs):  # every job checked before any starts
        try:
            check_job(command, compose(command, job))
        except HevRlError as exc:
            raise HevRlError(f"job {number} ({' '.join(job) or 'defaults'}): {exc}") from None
    plain_jobs = [rewrite_overrides(job) for job in jobs]
    # Claimed now, every job checked (a sweep started in the same second moves to <time>-2);
    # removed again if the launcher cannot be set up.
    made_from = runs.first_missing(sweep_dir)
    sweep_dir = runs.claim_dir(sweep_dir, unique=not given_dir, key="hydra.sweep.dir")
    settings = [*hydra_overrides,
                f"hydra.sweep.dir={sweep_dir.resolve()}",
                "hydra.output_subdir=null",      # run folders hold only what the command writes
                "hydra/job_logging=none", "hydra/hydra_logging=none"]

    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        loader = GlobalHydra.instance().config_loader()
        try:
            sweep_cfg = loader.load_configuration(config_name=command, overrides=settings,
                                                  run_mode=RunMode.MULTIRUN)
            context = HydraContext(config_loader=loader, callbacks=Callbacks(sweep_cfg))
            launcher = Plugins.instance().instantiate_launcher(
                hydra_context=context, task_function=functools.partial(run_job, command,
                                                                       str(sweep_dir.resolve())),
                config=sweep_cfg)
        except (HydraException, OmegaConfBaseException, ImportError) as exc:
            runs.remove_unused(sweep_dir, made_from)
            _raise_one_line(exc)
        _write_index(sweep_dir, [{"job": k, "overrides": " ".join(job),
                                  "run_dir": str(sweep_dir / str(k)), "status": "pending",
                                  "error": ""} for k, job in enumerate(jobs)])
        launcher_name = OmegaConf.select(sweep_cfg, "hydra.runtime.choices")["hydra/launcher"]
        echo(f"{command}: {len(jobs)} job(s), launcher {launcher_name}, in {sweep_dir}")
        try:
            results = launcher.launch([list(job) for job in plain_jobs], initial_job_idx=0)
        except Exception as exc:  # a launcher that lost its workers: the index says which
            results = []
            echo(f"the launcher stopped: {type(exc).__name__}: {exc}".splitlines()[0])
    from hydra.core.utils import JobStatus

    for number, result in enumerate(results):
        if result.status == JobStatus.FAILED:
            error = result._return_value
            row = next(r for r in read_index(sweep_dir) if int(r["job"]) == number)
            if row["status"] != "failed":
                update_index(sweep_dir, number, status="failed",
                             error=f"{type(error).__name__}: {error}".splitlines()[0][:300])
    rows = read_index(sweep_dir)
    for row in rows:  # a job whose worker died never wrote its end
        if row["status"] in ("pending", "running"):
            update_index(sweep_dir, int(row["job"]), status="failed",
                         error="the job did not finish (its worker stopped)")
    return sweep_dir, read_index(sweep_dir)
