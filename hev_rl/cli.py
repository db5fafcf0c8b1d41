"""The `hev-rl` command line: each command composes a config from overrides and calls one function.

Overrides are Hydra's `key=value` (e.g. `vehicle=prius cycle=udds init_soc=0.3`); `--cfg`
prints the composed config instead of running.
"""

from __future__ import annotations

import functools
import json
import sys

import typer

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


def user_errors(func):
    """Bad input ends the command with a one-line message and exit status 2, no traceback."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except HevRlError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(2) from None
        except KeyboardInterrupt:
            typer.echo("interrupted", err=True)
            raise typer.Exit(130) from None

    return wrapper


def _compose(name: str, overrides: list[str] | None, show: bool):
    from hev_rl.config import compose, to_yaml

    cfg = compose(name, overrides or [])
    if show:
        typer.echo(to_yaml(cfg))
        raise typer.Exit(0)
    return cfg


@app.command()
@user_errors
def simulate(overrides: list[str] | None = OVERRIDES,
             as_json: bool = typer.Option(False, "--json", help="Print the metrics as JSON."),
             show_cfg: bool = CFG) -> None:
    """Run one strategy over one drive cycle; print its energy metrics, write a run folder.

    Examples: hev-rl simulate vehicle=prius cycle=udds;
    hev-rl simulate vehicle=volt cycle=us06 init_soc=0.2 strategy=0.5 --json
    """
    from hev_rl.report import metrics_table
    from hev_rl.simulate import simulate_from_config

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
def train(overrides: list[str] | None = OVERRIDES, show_cfg: bool = CFG) -> None:
    """Train a DDPG agent (prioritized replay, MC-dropout critic) on one vehicle and cycle.

    Defaults are the paper's set-up: vehicle=prius cycle=wltp_c3 train.episodes=10 seed=0.
    Ctrl-C saves a checkpoint; train.resume=DIR continues. The run folder is the last line.
    """
    from hev_rl.report import format_table
    from hev_rl.train import TrainingInterrupted
    from hev_rl.train import train as run_training

    cfg = _compose("train", overrides, show_cfg)
    try:
        run_dir = run_training(cfg, overrides or [])
    except TrainingInterrupted as stop:
        typer.echo(f"{stop}; checkpoint and metrics saved. Continue with: "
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
def vehicles(all_rows: bool = typer.Option(False, "--all", help="List every FASTSim DB row.")):
    """List the vehicle configs (and, with --all, FASTSim's whole vehicle DB)."""
    from hev_rl.config import load_group_config, vehicle_names
    from hev_rl.sim.vehicle import vehicle_db

    db = vehicle_db()
    typer.echo("configs (vehicle=NAME):")
    for name in vehicle_names():
        row = db.loc[int(load_group_config("vehicle", name).db_id)]
        typer.echo(f"  {name:8s} db_id={int(row['selection']):<3d} {row['Scenario name']} "
                   f"({row['veh_pt_type']})")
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
    for name in cycle_names():
        cyc = load_cycle(name)
        typer.echo(f"  {name:8s} {cyc.duration_s:6.0f} s {cyc.distance_km:6.2f} km "
                   f"max {cyc.max_speed_kmh:5.1f} km/h")
    typer.echo(f"FASTSim bundled (cycle=FILE): {', '.join(fastsim_cycle_names())}")
    typer.echo("your own: cycle=path/to/file.csv (columns time_s,speed_mps[,grade])")


def main() -> None:
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
