"""A-ECMS calibrated on the training days against A-ECMS calibrated on WLTP-C3, on the days of a
split: which calibration costs more, and how each ends (issue 38). No DP, no agent.

    python scripts/check_real_calibration.py [--vehicles rav4,cmax_hev] [--days validation]

Both controllers are bench_real's (`aecms_real`: as experiment=cs_real's reward calibrates it;
`aecms_wltp`: bench_cs's), from the charge-sustaining start, with 30 kJ a start. Prints each
calibration's record (s0, SOC feedback, the fit's end SOC, its variants' fuel ratio), then per day
the scored fuel and end SOC of each, and the ratio of the summed scored fuel (real / WLTP-C3).
Calibrations come from ~/.cache/hev-rl/aecms where a bench made them (5-10 min each otherwise).
"""

from __future__ import annotations

import argparse
import os

from bench_cs import metrics_of, problem_of
from bench_real import real_aecms_settings


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="rav4,cmax_hev")
    parser.add_argument("--days", default="validation", help="a split of conf/real_split.yaml")
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from hev_rl.resolve import aecms_controller, resolve_cycle
    from hev_rl.sim.real import split_days

    real_settings = real_aecms_settings([])
    for vehicle in args.vehicles.split(","):
        problem = problem_of("cs_real", vehicle, [])
        controllers = {
            "wltp": aecms_controller(vehicle, False, overrides=problem["aecms_overrides"]),
            "real": aecms_controller(vehicle, False, real_settings,
                                     overrides=problem["aecms_overrides"]),
        }
        for name, aecms in controllers.items():
            c = aecms.calibration
            print(f"{vehicle} {name}: s0 {c.equivalence_factor:.4f}, soc_feedback {c.soc_feedback}, "
                  f"fit {c.fit}, fit end SOC - start {c.fit_d_soc:+.4f}, variants' fuel ratio "
                  f"{c.variants_fuel_ratio:.4f}, worst variant |dSOC| {c.variants_worst_d_soc:.4f},"
                  f" start_weight {c.start_weight}, stop_weight {c.stop_weight}")
        total = dict.fromkeys(controllers, 0.0)
        for day in split_days(args.days):
            line = f"{vehicle} {day}:"
            for name, aecms in controllers.items():
                m = metrics_of(aecms.drive(resolve_cycle(day), problem["init_soc"]),
                               problem["start_cost_kj"])
                total[name] += m["scored_fuel_kwh"]
                line += (f"  {name} {m['scored_fuel_kwh']:.3f} kWh, end SOC - start "
                         f"{m['final_soc'] - m['init_soc']:+.3f}")
            print(line)
        print(f"{vehicle} on the {args.days} days: real / wltp scored fuel "
              f"{total['real'] / total['wltp']:.4f}\n")


if __name__ == "__main__":
    main()
