"""How long an `experiment=trip` training takes on one core (issue 15: at most 5 minutes), with an
`experiment=cs` training before and after it in the same command as the machine's yardstick.

    python scripts/bench_trip_time.py [--vehicle prius] [--seed 0] [--out DIR] [override ...]

The three trainings run one after another, each in a process of its own with one torch thread;
run it with nothing else on the machine. Per training: wall time, this process's CPU time and
the hypervisor's steal over it (from /proc/stat: time the virtual CPUs were ready but not run,
which this machine shows in bursts). The CPU time of the trip training is the figure the issue
asks for; its ratio to the cs trainings' says what it costs on a machine of another speed
(a cs training took 41 s of CPU at the quietest hour measured, scripts/results/bench_cs.txt's
history). Overrides go to the trip training only.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from _bench import train_timed

GOAL_CPU_S = 300.0


def _steal_ticks() -> tuple[int, int]:
    """(steal, total) jiffies of all CPUs so far, from /proc/stat's first line (0, 0 elsewhere)."""
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    except OSError:
        return 0, 0
    ticks = [int(x) for x in fields[:8]]
    return ticks[7], sum(ticks)


def _timed(pool: ProcessPoolExecutor, experiment: str, vehicle: str, seed: int, out: Path,
           overrides: list[str]) -> dict:
    steal0, total0 = _steal_ticks()
    row = pool.submit(train_timed, experiment, vehicle, seed, out, overrides).result()
    steal1, total1 = _steal_ticks()
    row["steal_pct"] = 100.0 * (steal1 - steal0) / max(total1 - total0, 1)
    row["experiment"] = experiment
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicle", default="prius")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="where the runs go (default: a temporary "
                                                    "folder, deleted after)")
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(args.out or scratch)
        rows = []
        with ProcessPoolExecutor(max_workers=1) as pool:
            for experiment, sub, overrides in (("cs", "cs_before", []),
                                               ("trip", "trip", args.overrides),
                                               ("cs", "cs_after", [])):
                rows.append(_timed(pool, experiment, args.vehicle, args.seed, out / sub,
                                   overrides))
                r = rows[-1]
                print(f"{sub:9s} {args.vehicle} s{args.seed}: wall {r['wall_s']:6.1f} s, CPU "
                      f"{r['cpu_s']:6.1f} s, {r['env_steps']} steps, steal "
                      f"{r['steal_pct']:4.1f} %", flush=True)
    cs_cpu = (rows[0]["cpu_s"] + rows[2]["cpu_s"]) / 2
    trip_cpu = rows[1]["cpu_s"]
    verdict = "met" if trip_cpu <= GOAL_CPU_S else "NOT met"
    print(f"trip training {trip_cpu:.0f} s of CPU ({verdict}: goal <= {GOAL_CPU_S:.0f} s on one "
          f"core); {trip_cpu / cs_cpu:.2f} x the cs training's {cs_cpu:.0f} s (mean of before "
          f"and after: {rows[0]['cpu_s']:.0f}, {rows[2]['cpu_s']:.0f} s)"
          + (f"; overrides: {' '.join(args.overrides)}" if args.overrides else ""))


if __name__ == "__main__":
    sys.exit(main())
