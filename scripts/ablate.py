"""The paper's claims, measured (issue 28): prioritized replay, MC dropout and the cycle generator,
each taken out of (or put into) the lead agent one at a time, with intervals.

    python scripts/ablate.py [--experiment cs] [--variants lead,uniform_replay,...]
                             [--vehicles prius,volt,cmax,i3,sonata] [--seeds 0,1,2]
                             [--cycles udds,hwfet,nedc,us06] [--jobs 2]
                             [--out outputs/ablate] [--results scripts/results] [override ...]

1. One Hydra multirun: `hev-rl train -m experiment=<lead> +ablation=<variants> vehicle=...
   seed=...` (the variants are conf/ablation/*.yaml; joblib launcher, --jobs workers, one torch
   thread each), into <out>/sweep. A sweep folder whose jobs are all done is reused as it is.
2. `hev-rl transfer --optimal` on every run (the training cycle and --cycles, from the run's
   charge-sustaining start; DP, ECMS and A-ECMS solved once per vehicle and cycle), then
   `hev-rl report <out>/sweep` (report.csv, report.md, learning_curves.png there).
3. The ablation table: per variant, the share of DP in SOC-corrected fuel (mean over the
   transfer cycles of each run, 100 = the optimum), its IQM and 95 % stratified-bootstrap
   interval over the runs (strata: vehicles), and the paired difference from the lead (same
   vehicle, same seed) with its interval; the learning curve (share of DP on the training cycle
   after each episode) and the episodes taken to come within 1 % of the run's final
   SOC-corrected fuel; and for the lead, whether the critic's MC-dropout spread of Q along the
   evaluated trajectory ranks the vehicle x cycle cells by the share of DP lost (Spearman's rho
   with a bootstrap interval over the cells).

Written to --results: ablate.txt (the tables), ablate.csv (one row per run and cycle),
ablate_learning_curves.png, ablate_share.png and ablate_spread.png. Every number is FASTSim's
fuel energy (kWh) SOC-corrected at the run's own prices; no reward figure is scored.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

VARIANTS = ("lead", "uniform_replay", "no_dropout", "dropout_every_layer", "cycle_generator")
# What the paper claims, per variant: (measure, the sign of variant - lead that supports it,
# the claim). "share": share of DP on the transfer cycles (removing a part the paper credits
# should lose, -1; adding one should gain, +1); "episodes": episodes to come within 1 % of the
# run's final result (removing a part credited with faster convergence should take more, +1).
CLAIMS = {
    "uniform_replay": [("episodes", +1, "prioritized replay: faster convergence"),
                       ("share", -1, "prioritized replay: a better policy")],
    "no_dropout": [("share", -1, "MC dropout in the critic: better generalisation")],
    "dropout_every_layer": [("share", +1, "dropout before every critic layer (the paper's "
                                          "placement) rather than the hidden layers only")],
    "cycle_generator": [("share", +1, "the cycle generator (noise, concatenation, crops): a "
                                      "more general strategy")],
}
CONVERGED_WITHIN = 0.01   # "come within 1 % of the run's final result"


def parse(argv: list[str]) -> tuple[argparse.Namespace, list[str]]:
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--experiment", default="cs", help="the lead agent's preset (default cs)")
    parser.add_argument("--variants", default=",".join(VARIANTS),
                        help=f"conf/ablation/ names, lead first (default {','.join(VARIANTS)})")
    parser.add_argument("--vehicles", default="prius,volt,cmax,i3,sonata")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--cycles", default="udds,hwfet,nedc,us06",
                        help="the transfer cycles scored (the training cycle is reported apart)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--out", type=Path, default=Path("outputs/ablate"))
    parser.add_argument("--results", type=Path, default=Path("scripts/results"))
    parser.add_argument("--bootstrap-reps", type=int, default=2000)
    args, overrides = parser.parse_known_args(argv)
    bad = [o for o in overrides if "=" not in o or o.startswith("-")]
    if bad:
        parser.error(f"{bad[0]!r} is neither an option nor a key=value override")
    args.argv = list(argv)
    args.variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    if not args.variants or args.variants[0] != "lead":
        parser.error("--variants must start with lead: every variant is paired with it")
    return args, overrides


def sweep_overrides(args: argparse.Namespace, overrides: list[str]) -> list[str]:
    """The one multirun's overrides: the lead's preset, every variant x vehicle x seed."""
    launcher = (["hydra/launcher=joblib", f"hydra.launcher.n_jobs={args.jobs}"]
                if args.jobs > 1 else [])
    return [f"experiment={args.experiment}", f"+ablation={','.join(args.variants)}",
            f"vehicle={args.vehicles}", f"seed={args.seeds}", "train.progress=false",
            *launcher, f"hydra.sweep.dir={args.out / 'sweep'}", *overrides]


def train_all(args: argparse.Namespace, overrides: list[str]) -> Path:
    os.environ["OMP_NUM_THREADS"] = "1"   # the workers inherit it: one core per training
    from hev_rl.sweep import multirun, read_index

    sweep_dir = args.out / "sweep"
    if (sweep_dir / "sweep.csv").is_file():
        rows = read_index(sweep_dir)
        if all(r["status"] == "done" for r in rows):
            print(f"{sweep_dir}: {len(rows)} trainings done, reused", flush=True)
            return sweep_dir
        raise SystemExit(f"error: {sweep_dir} holds an unfinished sweep: remove it (or give "
                         "another --out) and run again")
    sweep_dir, rows = multirun("train", sweep_overrides(args, overrides))
    failed = [r for r in rows if r["status"] != "done"]
    if failed:
        raise SystemExit(f"error: {len(failed)} training(s) failed, e.g. job {failed[0]['job']}: "
                         f"{failed[0]['error']}")
    return sweep_dir


def transferred(run_dir: Path, cycles: list[str]) -> bool:
    """Whether `transfer --optimal` has already scored this run on these cycles."""
    path = Path(run_dir) / "transfer.csv"
    if not path.is_file():
        return False
    frame = pd.read_csv(path)
    return ("q_std" in frame and "optimum_share_pct" in frame
            and set(cycles) <= set(frame.cycle) and (frame.strategy == "dp").any())


def _transfer_runs(run_dirs: list[str], cycles: list[str]) -> list[str]:
    """transfer --optimal on runs of one vehicle, in one process: its references solved once;
    a run already scored on these cycles is left as it is."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    from hev_rl.transfer import transfer

    for run_dir in run_dirs:
        if not transferred(Path(run_dir), cycles):
            transfer(Path(run_dir), cycles, optimal=True, figures=False)
    return run_dirs


def transfer_all(sweep_dir: Path, cycles: list[str], jobs: int) -> None:
    from hev_rl.config import load_run_config
    from hev_rl.sweep import read_index

    by_vehicle: dict[str, list[str]] = {}
    for row in read_index(sweep_dir):
        cfg = load_run_config(Path(row["run_dir"]) / "config.yaml")
        by_vehicle.setdefault(str(cfg.vehicle.name), []).append(row["run_dir"])
    if jobs <= 1:
        for group in by_vehicle.values():
            _transfer_runs(group, cycles)
        return
    # spawn: this process has run OpenMP (the sweep's checks), which a fork must not inherit
    with ProcessPoolExecutor(max_workers=max(1, jobs),
                             mp_context=multiprocessing.get_context("spawn")) as pool:
        for done in pool.map(_transfer_runs, by_vehicle.values(), [cycles] * len(by_vehicle)):
            print(f"transfer --optimal: {len(done)} runs done", flush=True)


def collect(sweep_dir: Path, transfer_cycles: list[str]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(cells, curves): one row per run x cycle (RL's and A-ECMS's share of DP, RL's MC spread);
    one row per run x episode (share of DP on the training cycle)."""
    from hev_rl.config import load_run_config
    from hev_rl.sweep import read_index

    cells, curves = [], []
    for row in read_index(sweep_dir):
        run_dir = Path(row["run_dir"])
        cfg = load_run_config(run_dir / "config.yaml")
        variant = str(cfg.experiment_name).removeprefix("ablate_")
        frame = pd.read_csv(run_dir / "transfer.csv")
        base = {"variant": variant, "vehicle": str(cfg.vehicle.name), "seed": int(cfg.seed),
                "run_dir": str(run_dir)}
        training = str(cfg.cycle.name)
        for cycle, group in frame.groupby("cycle", sort=False):
            by = group.set_index("strategy")
            cells.append({**base, "cycle": cycle, "scored": cycle in transfer_cycles,
                          "rl_share_pct": by.loc["rl_final", "optimum_share_pct"],
                          "aecms_share_pct": by.loc["aecms", "optimum_share_pct"],
                          "rl_fuel_kwh": by.loc["rl_final", "soc_corrected_fuel_kwh"],
                          "dp_fuel_kwh": by.loc["dp", "soc_corrected_fuel_kwh"],
                          "rl_end_soc_change": by.loc["rl_final", "final_soc"]
                          - by.loc["rl_final", "init_soc"],
                          "q_std": by.loc["rl_final", "q_std"]})
        dp_train = float(frame[(frame.cycle == training) & (frame.strategy == "dp")]
                         .soc_corrected_fuel_kwh.iloc[0])
        metrics = pd.read_csv(run_dir / "metrics.csv")
        final = float(metrics.soc_corrected_fuel_kwh.iloc[-1])
        for rec in metrics.itertuples():
            curves.append({**base, "episode": int(rec.episode), "env_steps": int(rec.env_steps),
                           "share_pct": 100.0 * dp_train / rec.soc_corrected_fuel_kwh,
                           "within_final": abs(rec.soc_corrected_fuel_kwh - final)
                           <= CONVERGED_WITHIN * final})
    return pd.DataFrame(cells), pd.DataFrame(curves)


def by_run(cells: pd.DataFrame, column: str, scored: bool = True) -> pd.DataFrame:
    """(vehicle, seed) x variant: the mean of `column` over the scored cycles of each run (or,
    scored=False, its value on the training cycle)."""
    chosen = cells[cells.scored == scored]
    return chosen.groupby(["variant", "vehicle", "seed"])[column].mean().unstack("variant")


def strata(table: pd.Series) -> np.ndarray:
    """(seeds, vehicles) matrix of one variant's run scores, for the stratified bootstrap."""
    return table.unstack("vehicle").to_numpy(dtype=float)


def interval(values: np.ndarray, statistic, reps: int, rng) -> tuple[float, float]:
    from hev_rl.stats import stratified_bootstrap_ci

    return stratified_bootstrap_ci(values, statistic, reps, rng)


def episodes_to_converge(curves: pd.DataFrame) -> pd.Series:
    """Per run: the first episode whose SOC-corrected fuel is within 1 % of the final one."""
    return curves[curves.within_final].groupby(["variant", "vehicle", "seed"]).episode.min()


def summary(cells: pd.DataFrame, curves: pd.DataFrame, variants: list[str], reps: int
            ) -> pd.DataFrame:
    from hev_rl.stats import iqm, mean

    rng = np.random.default_rng(0)
    shares = by_run(cells, "rl_share_pct")
    trained_on = by_run(cells, "rl_share_pct", scored=False)
    converge = episodes_to_converge(curves).unstack("variant")
    rows = []
    for variant in variants:
        if variant not in shares:
            continue
        score = strata(shares[variant])
        diff = strata(shares[variant] - shares["lead"])
        steps = converge[variant] - converge["lead"]
        row = {"variant": variant, "runs": int(np.isfinite(score).sum()),
               "mean_share_pct": mean(score), "iqm_share_pct": iqm(score),
               "iqm_low": None, "iqm_high": None,
               "diff_vs_lead": mean(diff), "diff_low": np.nan, "diff_high": np.nan,
               "worst_share_pct": float(np.nanmin(score)),
               "episodes_to_1pct_median": float(converge[variant].median()),
               "episodes_diff_vs_lead": float(steps.mean())}
        row["iqm_low"], row["iqm_high"] = interval(score, iqm, reps, rng)
        if variant != "lead":
            row["diff_low"], row["diff_high"] = interval(diff, mean, reps, rng)
            train_diff = strata(trained_on[variant] - trained_on["lead"])
            row["train_diff_vs_lead"] = mean(train_diff)
            row["train_diff_low"], row["train_diff_high"] = interval(train_diff, mean, reps, rng)
            row["episodes_diff_low"], row["episodes_diff_high"] = interval(
                strata(steps.astype(float)), mean, reps, rng)
        rows.append(row)
    aecms = strata(by_run(cells, "aecms_share_pct")["lead"])
    rows.append({"variant": "aecms (no training)", "runs": int(aecms.size),
                 "mean_share_pct": mean(aecms), "iqm_share_pct": iqm(aecms),
                 "worst_share_pct": float(np.nanmin(aecms))})
    return pd.DataFrame(rows)


def verdict(low: float, high: float, sign: int) -> str:
    if low <= 0 <= high:
        return "not shown"
    return "supported" if (low > 0) == (sign > 0) else "reversed"


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman's rho (Pearson's on the ranks, ties at their mean rank); NaN below 3 points or
    where either side is constant."""
    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    rx, ry = pd.Series(x).rank().to_numpy(), pd.Series(y).rank().to_numpy()
    return float(np.corrcoef(rx, ry)[0, 1])


def spread_warning(cells: pd.DataFrame, reps: int) -> dict:
    """Does the lead's MC-dropout spread rank the vehicle x cycle cells (mean over seeds) by the
    share of DP lost? Spearman's rho, with a percentile interval over cells resampled."""
    lead = cells[(cells.variant == "lead") & cells.scored]
    per_cell = lead.groupby(["vehicle", "cycle"]).agg(q_std=("q_std", "mean"),
                                                      lost_pct=("rl_share_pct",
                                                                lambda s: 100.0 - s.mean()))
    x, y = per_cell.q_std.to_numpy(), per_cell.lost_pct.to_numpy()
    rng = np.random.default_rng(1)
    rhos = []
    for _ in range(reps):
        pick = rng.integers(0, len(x), len(x))
        rho = spearman(x[pick], y[pick])
        if np.isfinite(rho):
            rhos.append(rho)
    low, high = np.percentile(rhos, [2.5, 97.5]) if rhos else (np.nan, np.nan)
    # within each cycle (across vehicles and seeds): does the spread rank runs of one cycle?
    within = {cycle: spearman(g.q_std.to_numpy(), 100.0 - g.rl_share_pct.to_numpy())
              for cycle, g in lead.groupby("cycle") if len(g) > 2}
    return {"cells": per_cell, "rho": spearman(x, y), "low": float(low), "high": float(high),
            "within_cycle": within}


def plot_learning_curves(curves: pd.DataFrame, variants: list[str], reps: int):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hev_rl.stats import mean

    rng = np.random.default_rng(2)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for k, variant in enumerate(variants):
        runs_ = curves[curves.variant == variant]
        if runs_.empty:
            continue
        table = runs_.pivot_table(index=["vehicle", "seed"], columns="episode",
                                  values="share_pct")
        episodes = table.columns.to_numpy()
        centre = table.mean(axis=0).to_numpy()
        band = np.array([interval(table[e].unstack("vehicle").to_numpy(dtype=float), mean,
                                  reps, rng) for e in episodes])
        ax.plot(episodes, centre, color=f"C{k}", lw=1.5, label=variant)
        ax.fill_between(episodes, band[:, 0], band[:, 1], color=f"C{k}", alpha=0.15)
    ax.set_xlabel("episode")
    ax.set_ylabel("share of DP on WLTP-C3 (%)\n(SOC-corrected fuel, evaluation after the episode)")
    ax.set_ylim(bottom=max(ax.get_ylim()[0], 80))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Learning curves: mean and 95 % interval over vehicles x seeds")
    fig.tight_layout()
    return fig


def plot_shares(cells: pd.DataFrame, table: pd.DataFrame, variants: list[str]):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shares = by_run(cells, "rl_share_pct")
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for k, variant in enumerate(variants):
        if variant not in shares:
            continue
        values = shares[variant].to_numpy()
        jitter = np.linspace(-0.15, 0.15, len(values))
        ax.scatter(k + jitter, values, s=12, color=f"C{k}", alpha=0.7)
        row = table[table.variant == variant].iloc[0]
        ax.errorbar(k + 0.3, row.iqm_share_pct, yerr=[[row.iqm_share_pct - row.iqm_low],
                                                      [row.iqm_high - row.iqm_share_pct]],
                    fmt="o", color="k", capsize=3)
    aecms = table[table.variant.str.startswith("aecms")].iloc[0]
    ax.axhline(aecms.mean_share_pct, color="tab:orange", ls="--", lw=1,
               label=f"A-ECMS, no training (mean {aecms.mean_share_pct:.2f} %)")
    ax.set_xticks(range(len(variants)), variants, rotation=15, fontsize=8)
    ax.set_ylabel("share of DP, mean of the transfer cycles (%)")
    ax.set_title("Each run (dots); IQM and 95 % interval (black)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_spread(warning: dict):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = warning["cells"].reset_index()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for k, (cycle, group) in enumerate(cells.groupby("cycle")):
        ax.scatter(group.q_std, group.lost_pct, color=f"C{k}", label=cycle)
        for rec in group.itertuples():
            ax.annotate(rec.vehicle, (rec.q_std, rec.lost_pct), fontsize=7)
    ax.set_xlabel("critic's MC-dropout spread of Q along the trajectory (reward units)")
    ax.set_ylabel("share of DP lost (points)")
    ax.set_title(f"Lead agent, vehicle x cycle: Spearman rho {warning['rho']:.2f} "
                 f"[{warning['low']:.2f}, {warning['high']:.2f}]", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def text(args, table: pd.DataFrame, warning: dict, cells: pd.DataFrame,
         curves: pd.DataFrame) -> str:
    lines = [f"# python scripts/ablate.py {' '.join(args.argv)}".rstrip(),
             f"# lead: experiment={args.experiment}; variants: conf/ablation/*.yaml; vehicles "
             f"{args.vehicles}, seeds {args.seeds}; trained on WLTP-C3 from the charge-"
             f"sustaining start, scored on {','.join(args.cycles)}",
             "# share of DP: DP's SOC-corrected fuel / the run's, in %, mean over the scored "
             "cycles per run; intervals 95 %, stratified bootstrap over seeds within vehicles",
             ""]
    steps = curves.groupby("variant").env_steps.max()
    cols = ["variant", "runs", "mean_share_pct", "iqm_share_pct", "iqm_low", "iqm_high",
            "worst_share_pct", "diff_vs_lead", "diff_low", "diff_high",
            "episodes_to_1pct_median", "episodes_diff_vs_lead"]
    shown = table.reindex(columns=cols)
    lines.append(shown.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    lines += ["", "environment steps per training (max over runs): "
              + ", ".join(f"{v} {int(n)}" for v, n in steps.items()), ""]
    lines.append("claims (variant - lead, mean over the runs paired by vehicle and seed, 95 % "
                 "interval; 'not shown' where it spans 0):")
    for variant, claims in CLAIMS.items():
        rows = table[table.variant == variant]
        if rows.empty:
            continue
        r = rows.iloc[0]
        for measure, sign, claim in claims:
            if measure == "share":
                effect, low, high, unit = r.diff_vs_lead, r.diff_low, r.diff_high, "points of DP"
            else:
                effect, low, high, unit = (r.episodes_diff_vs_lead, r.episodes_diff_low,
                                           r.episodes_diff_high, "episodes to 1 %")
            lines.append(f"  {variant:20s} {verdict(low, high, sign):10s} {effect:+.3f} "
                         f"[{low:+.3f}, {high:+.3f}] {unit}  ({claim})")
        lines.append(f"  {'':20s} {'':10s} on the training cycle: {r.train_diff_vs_lead:+.3f} "
                     f"[{r.train_diff_low:+.3f}, {r.train_diff_high:+.3f}] points of DP")
    lines += ["", "per cycle, median share of DP over the runs (RL; A-ECMS once per vehicle):"]
    pivot = cells.pivot_table(index="variant", columns="cycle", values="rl_share_pct",
                               aggfunc="median")
    aecms = cells[cells.variant == "lead"].pivot_table(columns="cycle", values="aecms_share_pct",
                                                       aggfunc="median")
    aecms.index = ["aecms (no training)"]
    lines.append(pd.concat([pivot, aecms]).to_string(float_format=lambda v: f"{v:.2f}"))
    lines += ["", "MC-dropout spread as a warning (lead, vehicle x cycle, mean over seeds): "
              f"Spearman rho of spread against share lost {warning['rho']:+.3f} "
              f"[{warning['low']:+.3f}, {warning['high']:+.3f}] over "
              f"{len(warning['cells'])} cells",
              "  within each cycle, over vehicles x seeds: "
              + ", ".join(f"{c} {r:+.2f}" for c, r in warning["within_cycle"].items()),
              warning["cells"].to_string(float_format=lambda v: f"{v:.4f}")]
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> None:
    args, overrides = parse(argv)
    args.cycles = [c.strip() for c in args.cycles.split(",") if c.strip()]
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from hev_rl import runs
    from hev_rl.aggregate import report, report_config

    sweep_dir = train_all(args, overrides)
    transfer_all(sweep_dir, args.cycles, args.jobs)
    _, collected, _ = report([sweep_dir], report_config([]))
    print(f"hev-rl report: {sweep_dir / 'report.md'} ({len(collected.skipped)} skipped)", flush=True)
    cells, curves = collect(sweep_dir, args.cycles)
    table = summary(cells, curves, args.variants, args.bootstrap_reps)
    warning = spread_warning(cells, args.bootstrap_reps)
    args.results.mkdir(parents=True, exist_ok=True)
    runs.write_frame(args.results / "ablate.csv", cells)
    runs.save_figure(plot_learning_curves(curves, args.variants, args.bootstrap_reps),
                     args.results / "ablate_learning_curves.png")
    runs.save_figure(plot_shares(cells, table, args.variants), args.results / "ablate_share.png")
    runs.save_figure(plot_spread(warning), args.results / "ablate_spread.png")
    out = text(args, table, warning, cells, curves)
    runs.write_atomic(args.results / "ablate.txt", out)
    print(out)
    print(args.results / "ablate.txt")


def cli(argv: list[str]) -> int:
    """main() with bad input (an unknown variant, a refused override) as one `error:` line and
    exit status 2; nothing is written before every job has been checked."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from hev_rl.errors import HevRlError

    try:
        main(argv)
    except HevRlError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(cli(sys.argv[1:]))
