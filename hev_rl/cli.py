"""The `hev-rl` command line: each command composes a config from overrides and calls one function.

Overrides are Hydra's `key=value` (e.g. `vehicle=prius cycle=udds init_soc=0.3`); `--cfg`
prints the composed config instead of running.
"""

from __future__ import annotations

import functools
import json
import sys
from pathlib import Path

import typer

from hev_rl.config import PAPER_TRANSFER_CYCLES
from hev_rl.errors import HevRlError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
    help="Reinforcement-learning energy management for hybrid vehicles on a re-coded FASTSim loop.",
)

OVERRIDES = typer.Argument(None, help="Hydra overrides key=value, e.g. vehicle=prius cycle=udds",
                           show_default=False)
CFG = typer.Option(False, "--cfg", help="Print the composed config and exit.")
MULTIRUN = typer.Option(False, "--multirun", "-m",
                        help="Sweep: run every combination of comma-separated values "
                             "(Hydra's sweeper syntax; hydra/launcher=basic|joblib|submitit_local|"
                             "submitit_slurm). The sweep folder is the last line.")


def user_errors(func):
    """Bad input ends the command with a one-line message and exit status 2, no traceback."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except HevRlError as exc:
            _end_bars()
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(2) from None
        except KeyboardInterrupt:
            _end_bars()
            typer.echo("interrupted", err=True)
            raise typer.Exit(130) from None

    return wrapper


def _end_bars() -> None:
    from hev_rl.progress import close_all

    close_all()


def _compose(name: str, overrides: list[str] | None, show: bool):
    from hev_rl.config import compose, to_yaml
    from hev_rl.sweep import is_hydra_override, sweep_overrides

    hydra_keys = [o for o in overrides or [] if is_hydra_override(o)]
    if hydra_keys:
        raise HevRlError(f"{hydra_keys[0]!r} sets up a multirun: add -m (--multirun)")
    sweeps = sweep_overrides(overrides or [])
    if sweeps:
        raise HevRlError(f"{sweeps[0]!r} is a sweep: add -m (--multirun) to run each value")
    cfg = compose(name, overrides or [])
    if show:
        typer.echo(to_yaml(cfg))
        raise typer.Exit(0)
    return cfg


def _multirun(command: str, overrides: list[str] | None, show_cfg: bool = False) -> None:
    """Every job checked, then launched; a table of the jobs, the sweep folder last. Exit 1 if
    a job failed (the others ran)."""
    from hev_rl.report import format_table
    from hev_rl.sweep import multirun

    if show_cfg:
        raise HevRlError("--cfg prints one run's config: drop -m and give one value per key")

    sweep_dir, rows = multirun(command, overrides or [], echo=lambda line: typer.echo(line, err=True))
    typer.echo(format_table(rows, ["job", "status", "overrides", "run_dir"]))
    for row in rows:
        if row["status"] == "failed":
            typer.echo(f"job {row['job']} failed: {row['error']}", err=True)
    typer.echo(str(sweep_dir))
    if any(row["status"] != "done" for row in rows):
        raise typer.Exit(1)


@app.command()
@user_errors
def simulate(overrides: list[str] | None = OVERRIDES,
             as_json: bool = typer.Option(False, "--json", help="Print the metrics as JSON."),
             show_cfg: bool = CFG,
             multirun: bool = MULTIRUN) -> None:
    """Run one strategy over one drive cycle; print its energy metrics, write a run folder.

    Examples: hev-rl simulate vehicle=prius cycle=udds;
    hev-rl simulate vehicle=volt cycle=us06 init_soc=0.2 strategy=0.5 --json
    """
    from hev_rl.report import metrics_table
    from hev_rl.simulate import simulate_from_config

    if multirun:
        return _multirun("simulate", overrides, show_cfg)
    cfg = _compose("simulate", overrides, show_cfg)
    result, run_dir = simulate_from_config(cfg)
    if as_json:
        typer.echo(json.dumps({**result.summary(), "run_dir": str(run_dir)}, indent=2))
        return
    typer.echo(f"{result.vehicle.scenario_name} on {result.cycle.name}, strategy {result.strategy}")
    typer.echo(metrics_table(result))
    typer.echo(str(run_dir))


@app.command()
@user_errors
def optimal(overrides: list[str] | None = OVERRIDES,
            as_json: bool = typer.Option(False, "--json", help="Print the metrics as JSON."),
            show_cfg: bool = CFG,
            multirun: bool = MULTIRUN) -> None:
    """Benchmarks on the same loop: DP (the optimum), ECMS (s bisected on the cycle it drives)
    or A-ECMS (causal adaptive ECMS, calibrated on training data: the best control that needs
    no learning).

    Examples: hev-rl optimal vehicle=prius cycle=wltp_c3;
    hev-rl optimal method=ecms init_soc=cs --json (charge sustaining);
    hev-rl optimal method=aecms init_soc=cs cycle=udds
    """
    from hev_rl.benchmarks import optimal_from_config
    from hev_rl.report import metrics_table

    if multirun:
        return _multirun("optimal", overrides, show_cfg)
    cfg = _compose("optimal", overrides, show_cfg)
    result, run_dir = optimal_from_config(cfg)
    if as_json:
        typer.echo(json.dumps({**result.summary(), "run_dir": str(run_dir)}, indent=2))
        return
    charge = "charge sustaining" if result.charge_sustaining else "charge depleting"
    typer.echo(f"{result.vehicle.scenario_name} on {result.cycle.name}, {result.strategy}, "
               f"{charge} (minimising {result.objective})")
    typer.echo(metrics_table(result))
    if result.estimate_kwh is not None:
        gap = "" if result.estimate_gap is None else f" ({100 * result.estimate_gap:+.3f} %)"
        passes = ("" if not result.backward_passes or result.backward_passes == 1 else
                  f" (pass {result.kept_pass} of {result.backward_passes} kept, the cheapest; "
                  f"the relaxed first pass's bound {result.bound_kwh:.4f} kWh)")
        typer.echo(f"DP estimate {result.estimate_kwh:.4f} kWh{passes}; simulated "
                   f"{result.objective_kwh + result.penalty_kwh:.4f} kWh{gap}; solved in "
                   f"{result.solve_s:.1f} s")
    if result.aecms is not None:
        a = result.aecms
        typer.echo(f"A-ECMS (causal; calibrated on {a['fit_cycle']}"
                   + (f" and {a['variants']} generated variants" if a["variants"] else "")
                   + f"): s0 = {a['equivalence_factor']:.4f} (fit: {a['fit']}), k = "
                   f"{a['soc_feedback']:g}" + ("" if a["trip"] else
                                             f", kinetic share {a['soc_ref_kinetic']:g}"))
    elif result.equivalence_factor is not None:
        typer.echo(f"ECMS equivalence factor s = {result.equivalence_factor:.4f}, bisected on "
                   f"this cycle" + ("" if result.ecms_on_target
                                    else "; the SOC target was not reached"))
    if result.charge_sustaining:
        from hev_rl.optimal import balance_note

        dp = result if result.strategy == "dp" else None
        if dp is None and not result.balanced:
            # ECMS missed: DP tells whether any strategy could have ended balanced
            from hev_rl.benchmarks import optimal as solve_optimal

            dp = solve_optimal(result.vehicle, result.cycle, "dp", result.init_soc)
        note = balance_note(dp) if dp is not None else None
        if note:
            typer.echo(f"note: {note}")
    typer.echo(str(run_dir))


@app.command()
@user_errors
def train(overrides: list[str] | None = OVERRIDES, show_cfg: bool = CFG,
          multirun: bool = MULTIRUN) -> None:
    """Train a DDPG agent (prioritized replay, MC-dropout critic) on one vehicle and cycle.

    Defaults are the paper's set-up: vehicle=prius cycle=wltp_c3 train.episodes=10 seed=0.
    agent=sac trains soft actor-critic on the same critics and replay (conf/agent/sac.yaml).
    Ctrl-C saves a checkpoint; train.resume=DIR continues. The run folder is the last line.
    """
    from hev_rl.report import format_table
    from hev_rl.train import TrainingInterrupted
    from hev_rl.train import train as run_training

    if multirun:
        return _multirun("train", overrides, show_cfg)
    cfg = _compose("train", overrides, show_cfg)
    try:
        run_dir = run_training(cfg, overrides or [])
    except TrainingInterrupted as stop:
        saved = ("checkpoint and metrics saved" if (Path(stop.run_dir) / "metrics.csv").is_file()
                 else "checkpoint saved (no episode finished yet, so no metrics.csv)")
        typer.echo(f"{stop}; {saved}. Continue with: "
                   f"hev-rl train train.resume={stop.run_dir}", err=True)
        typer.echo(str(stop.run_dir))
        raise typer.Exit(130) from None
    import pandas as pd

    metrics = pd.read_csv(run_dir / "metrics.csv")
    columns = ["episode", "total_kwh", "fuel_kwh", "ess_kwh", "final_soc", "max_speed_miss_mps",
               "wall_s"]
    typer.echo(format_table(metrics[columns].to_dict("records"), columns))
    typer.echo(str(run_dir))


@app.command()
@user_errors
def transfer(
    cycles: str = typer.Option(",".join(PAPER_TRANSFER_CYCLES), "--cycles",
                               help="Comma-separated cycles: config names, FASTSim files, CSVs or "
                               "trips (udds+hwfet+us06, 'wltp_c3*4')."),
    run: Path | None = typer.Option(None, "--run", help="Training run folder (default: the "
                                    "latest finished run under outputs/train)."),
    optimal: bool = typer.Option(False, "--optimal/--no-optimal",
                                 help="Also DP, ECMS (s bisected on each cycle) and A-ECMS (causal,"
                                 " no training) on each cycle, and RL's share of the optimum; from"
                                 " full, the utility-factor-weighted fuel (SAE J2841)."),
) -> None:
    """Transfer test: a trained run's policies and the rule-based strategy on other cycles.

    Evaluates the episode-1 and final checkpoints and the rule-based strategy on the training
    cycle and each listed cycle; writes transfer.csv and transfer.png into the run folder (an
    earlier transfer's pair is kept there, renamed transfer_<time>.csv and .png).
    """
    from hev_rl.optimal import balance_note
    from hev_rl.report import format_table
    from hev_rl.transfer import latest_run, missing_policies
    from hev_rl.transfer import transfer as run_transfer

    names = [c.strip() for c in cycles.split(",") if c.strip()]
    if not names:
        raise HevRlError(f"--cycles {cycles!r} names no cycle: give cycle names, files or trips "
                         f"separated by commas, e.g. --cycles {','.join(PAPER_TRANSFER_CYCLES)}")
    run_dir = run or latest_run()
    frame, results = run_transfer(run_dir, names, optimal=optimal)
    missing = missing_policies(run_dir)
    if missing:
        finished = (Path(run_dir) / "checkpoints" / "final.pt").is_file()
        why = ("the run is unfinished: resume it with hev-rl train train.resume="
               f"{run_dir}" if not finished else "their checkpoints are gone")
        typer.echo(f"note: no {', '.join(missing)} rows: {why}", err=True)
    # q_std stays in transfer.csv: the spread does not predict the loss (docs/ablations.md)
    shown = [c for c in frame.columns if c != "q_std"]
    typer.echo(format_table(frame.to_dict("records"), shown))
    for per_cycle in results.values():
        note = balance_note(per_cycle["dp"]) if "dp" in per_cycle else None
        if note:
            typer.echo(f"note: {note}")
    typer.echo(str(Path(run_dir) / "transfer.csv"))


@app.command()
@user_errors
def report(
    args: list[str] | None = typer.Argument(None, help="Run or sweep folders, and overrides of "
                                     "conf/report.yaml (bootstrap_reps=N seed=S out_dir=DIR)",
                                     show_default=False),
    show_cfg: bool = CFG,
) -> None:
    """Seed statistics over run folders: mean, std, IQM and 95 % stratified-bootstrap intervals.

    Groups by experiment, vehicle, set-up (the settings in which runs differ beyond their seed),
    cycle and strategy; writes report.csv, report.md and figures
    (learning curves with bands over seeds, share of DP) into the folder (out_dir=DIR, else the
    one folder given, else outputs/report/<time>), the last line printed. Unfinished or broken
    runs are skipped and listed. Example: hev-rl report outputs/multirun/<time>
    """
    from hev_rl.aggregate import report as run_report
    from hev_rl.report import format_table

    overrides = [a for a in args or [] if "=" in a]
    folders = [Path(a) for a in args or [] if "=" not in a]
    cfg = _compose("report", overrides, show_cfg)
    table, collected, out_dir = run_report(folders, cfg)
    for folder, reason in collected.skipped:
        typer.echo(f"skipped {folder}: {reason}", err=True)
    from hev_rl.aggregate import repeated_seeds

    for note in repeated_seeds(collected.rows):
        typer.echo(f"note: {note} (each run counts; n_seeds counts distinct seeds)", err=True)
    shown = table[table.metric.isin(["soc_corrected_fuel_kwh", "total_kwh", "optimum_share_pct",
                                     "max_speed_miss_mps"])]
    columns = ["experiment", "vehicle", "cycle", "strategy", "metric", "n_seeds", "mean", "std",
               "iqm", "ci_low", "ci_high"]
    if (shown.setup != "").any():
        columns.insert(2, "setup")
    typer.echo(format_table(shown.to_dict("records"), columns, digits=4))
    typer.echo(str(out_dir))


@app.command()
@user_errors
def tune(overrides: list[str] | None = OVERRIDES, show_cfg: bool = CFG) -> None:
    """Bayesian optimisation (Optuna TPE) of the reward coefficients a1, a2, a3, beta.

    Each trial trains as `hev-rl train` would and is scored on the validation cycles.
    Examples: hev-rl tune tune.n_trials=20; hev-rl tune tune.n_jobs=2;
    hev-rl tune tune.storage=postgresql://user:pw@host/db (several machines, one study).
    The study folder (trials.csv, best_reward.yaml, figures) is the last line printed.
    """
    import optuna

    from hev_rl.tune import load_study, run_folder, trials_frame
    from hev_rl.tune import tune as run_tune

    cfg = _compose("tune", overrides, show_cfg)
    folder = run_tune(cfg)
    study = load_study(cfg)
    frame = trials_frame(study)
    counts = frame.state.value_counts().to_dict() if len(frame) else {}
    typer.echo(f"study {cfg.tune.study_name!r}: {len(frame)} trials: "
               + ", ".join(f"{n} {s.lower()}" for s, n in counts.items()))
    complete = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    if complete and len(study.directions) == 1:
        best = study.best_trial
        typer.echo(f"best: trial {best.number}, objective {best.value:.4f}, "
                   + ", ".join(f"{k}={v:.4g}" for k, v in best.params.items())
                   + "; train with: hev-rl train "
                   + ("" if cfg.experiment_name == "default" else
                      f"experiment={cfg.experiment_name} ")
                   + f"reward={run_folder(cfg) / 'best_reward.yaml'}")
    typer.echo(str(folder))


@app.command()
@user_errors
def vehicles(all_rows: bool = typer.Option(False, "--all", help="List every FASTSim DB row.")):
    """List the vehicle configs (and, with --all, FASTSim's whole vehicle DB)."""
    from hev_rl.config import load_group_config, vehicle_names
    from hev_rl.sim.vehicle import vehicle_db

    db = vehicle_db()
    typer.echo("configs (vehicle=NAME):")
    width = max(len(name) for name in vehicle_names())
    for name in vehicle_names():
        row = db.loc[int(load_group_config("vehicle", name).db_id)]
        scenario, kind = str(row["Scenario name"]), str(row["veh_pt_type"])
        # some DB names already end in their type ("2016 FORD C-MAX (PHEV)")
        shown = scenario if scenario.endswith(f"({kind})") else f"{scenario} ({kind})"
        typer.echo(f"  {name:{width}s} db_id={int(row['selection']):<3d} {shown}")
    if all_rows:
        typer.echo("FASTSim DB rows (vehicle.db_id=N):")
        for _, row in db.iterrows():
            typer.echo(f"  {int(row['selection']):3d}  {row['veh_pt_type']:5s} {row['Scenario name']}")


@app.command()
@user_errors
def cycles() -> None:
    """List the drive cycles: configs, FASTSim's bundled files, and how to use a CSV."""
    from hev_rl.config import cycle_names
    from hev_rl.sim.cycle import fastsim_cycle_names, load_cycle

    typer.echo("configs (cycle=NAME):")
    width = max(len(name) for name in cycle_names())
    for name in cycle_names():
        cyc = load_cycle(name)
        typer.echo(f"  {name:{width}s} {cyc.duration_s:6.0f} s {cyc.distance_km:6.2f} km "
                   f"max {cyc.max_speed_kmh:5.1f} km/h")
    typer.echo(f"FASTSim bundled (cycle=FILE): {', '.join(fastsim_cycle_names())}")
    _list_real_cycles()
    typer.echo("your own: cycle=path/to/file.csv (columns time_s in s, speed_mps in m/s, and "
               "optionally grade as rise over run, e.g. 0.05 for 5 %)")
    typer.echo("trips: cycle=udds+hwfet+us06 (parts in order), cycle='wltp_c3*4' or "
               "cycle.repeat=4 (driven N times), cycle=trip cycle.parts=[udds,hwfet,us06]")


def _list_real_cycles() -> None:
    """Real driving (hev_rl/sim/real.py): each trace with its split and what reading it
    repaired."""
    from hev_rl.sim.cycle import real_cycle
    from hev_rl.sim.real import SPLITS, gps_repairs, real_cycle_names, split_config

    split = split_config()
    split_of = {day: name for name in SPLITS for day in split[name]}
    names = real_cycle_names()
    width = max(len(name) for name in names)
    typer.echo("real driving (cycle=NAME; the GPS days split by vehicle in conf/real_split.yaml, "
               "read by the rules of conf/cycle/real.yaml):")
    for name in names:
        cyc = real_cycle(name)
        line = (f"  {name:{width}s} {cyc.duration_s / 3600:5.2f} h {cyc.distance_km:6.1f} km "
                f"mean {cyc.distance_km / (cyc.duration_s / 3600):5.1f} km/h")
        if name in split_of:
            rep = gps_repairs(name)
            line += (f"  {split_of[name]:10s} {rep.key_offs:3d} key-offs, {rep.moving_gaps} "
                     f"dropouts, {rep.spikes} spikes, {rep.limited} limited")
        typer.echo(line)


def main() -> None:
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
