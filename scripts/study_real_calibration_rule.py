"""How A-ECMS's calibration on real training days keeps its SOC rule: every calibration cycle
within the tolerance (the library's, `aecms._least_within_tolerance`), or the mean over them
(a study, issue 38). Validation days only; nothing here changes the library.

    python scripts/study_real_calibration_rule.py [--vehicles yaris,prius_two,cmax_hev,rav4]
        [--variants real_mean,real_days]

On the training days the four small-battery HEVs' calibrations could not hold all nine
calibration cycles (the joined fit days and eight crops) within 0.02 (worst 0.0268-0.0363, the
RAV4 0.0200 at the edge) and cost 0.4-2.4 % more scored fuel on the validation days than their
WLTP-C3 calibrations (scripts/results/check_real_calibration.txt). Here each is calibrated again
on the same training days with the rule on the mean |end SOC - start| over the calibration
cycles (same tolerance, same widening where none holds), in a cache of its own, and driven on
the validation days beside the library's real-day and WLTP-C3 calibrations (read from the
cache). `--variants real_days` calibrates on the same fit days with the library's rule, its
eight variants drawn from the training days as experiment=cs_real draws its episodes (a day,
a window from a stop to a stop of 20-40 min) instead of crops of the fit days: adopted in
ef96a82 (experiment=cs_real's reward.aecms_variants), so `real` here is the library's rule on the
crops it replaced. `--variants real_kinetic` calibrates as real_days with the kinetic shares of
`--kinetic-grid` (0-1 in steps of 0.2) in place of conf/optimal.yaml's (0-0.6): adopted
2026-12-25 (experiment=cs_real's reward.aecms_soc_ref_kinetic_grid), so `real_days` here is the
calibration with the library's grid it replaced. Prints each calibration's record and, per
calibration, the summed scored fuel / the WLTP-C3 one's and the days ending beyond 0.02.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from bench_cs import metrics_of, problem_of
from bench_real import real_aecms_settings


def mean_rule(library_rule: Callable) -> Callable:
    """`aecms._least_within_tolerance` (`library_rule`) with its tolerance on the mean |end SOC -
    start| over the calibration cycles instead of the worst: the library's rule given every
    cycle's |dSOC| as that mean. Returns the same (index, relative fuel, worst |dSOC|)."""
    def rule(fuel: np.ndarray, d_soc: np.ndarray, settings: Mapping[str, Any]
             ) -> tuple[int, np.ndarray, np.ndarray]:
        mean = np.broadcast_to(np.abs(d_soc).mean(axis=0), d_soc.shape)
        i, relative, _ = library_rule(fuel, mean, settings)
        return i, relative, np.abs(d_soc).max(axis=0)
    return rule


def with_mean_rule(make: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """`make(*args, **kwargs)` (an A-ECMS controller) calibrated with `mean_rule`, in a cache
    of its own."""
    from hev_rl.controllers import aecms as A

    library_rule, cache = A._least_within_tolerance, os.environ.get("HEV_RL_CACHE")
    with tempfile.TemporaryDirectory() as scratch:
        os.environ["HEV_RL_CACHE"] = scratch
        A._least_within_tolerance = mean_rule(library_rule)
        A._CALIBRATIONS.clear()
        try:
            return make(*args, **kwargs)
        finally:
            A._least_within_tolerance = library_rule
            A._CALIBRATIONS.clear()
            if cache is None:
                os.environ.pop("HEV_RL_CACHE")
            else:
                os.environ["HEV_RL_CACHE"] = cache


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="yaris,prius_two,cmax_hev,rav4")
    parser.add_argument("--variants", default="real_mean",
                        help="beside wltp and real, of: real_mean (the rule on the mean |dSOC|), "
                             "real_days (the calibration cycles' variants drawn from the training "
                             "days as experiment=cs_real's episodes are, instead of crops of the "
                             "two fit days), real_kinetic (real_days with --kinetic-grid)")
    parser.add_argument("--kinetic-grid", default="0,0.2,0.4,0.6,0.8,1.0",
                        help="real_kinetic's shares of the kinetic energy")
    args = parser.parse_args()
    variants = args.variants.split(",")
    allowed = ("real_mean", "real_days", "real_kinetic")
    unknown = sorted(set(variants) - set(allowed))
    if unknown:
        parser.error(f"--variants: unknown {', '.join(unknown)}; allowed {', '.join(allowed)}")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from hev_rl.resolve import aecms_controller, aecms_settings, resolve_cycle
    from hev_rl.sim.real import split_days

    # cs_real's calibration on the days, with the library's kinetic grid (as before 2026-12-25)
    real_days = {**real_aecms_settings([]),
                 "soc_ref_kinetic_grid": aecms_settings()["soc_ref_kinetic_grid"]}
    real_kinetic = {**real_days,
                    "soc_ref_kinetic_grid": [float(x) for x in args.kinetic_grid.split(",")]}
    days = split_days("validation")
    for vehicle in args.vehicles.split(","):
        problem = problem_of("cs_real", vehicle, [])
        # the library's before cs_real named its variants: crops of the two fit days
        real = {**aecms_settings(), "fit_cycle": real_days["fit_cycle"]}
        controllers = {
            "wltp": aecms_controller(vehicle, False, overrides=problem["aecms_overrides"]),
            "real": aecms_controller(vehicle, False, real, overrides=problem["aecms_overrides"]),
        }
        if "real_days" in variants:
            controllers["real_days"] = aecms_controller(
                vehicle, False, real_days, overrides=problem["aecms_overrides"])
        if "real_kinetic" in variants:
            controllers["real_kinetic"] = aecms_controller(
                vehicle, False, real_kinetic, overrides=problem["aecms_overrides"])
        if "real_mean" in variants:
            controllers["real_mean"] = with_mean_rule(
                aecms_controller, vehicle, False, real, overrides=problem["aecms_overrides"])
        total, off = dict.fromkeys(controllers, 0.0), dict.fromkeys(controllers, 0)
        worst = dict.fromkeys(controllers, 0.0)
        for name, aecms in controllers.items():
            c = aecms.calibration
            print(f"{vehicle} {name}: s0 {c.equivalence_factor:.4f}, soc_feedback {c.soc_feedback}, "
                  f"kinetic {c.soc_ref_kinetic}, fit {c.fit}, fit end SOC - start "
                  f"{c.fit_d_soc:+.4f}, variants' fuel ratio {c.variants_fuel_ratio:.4f}, worst "
                  f"|dSOC| {c.variants_worst_d_soc:.4f}, start_weight {c.start_weight}, "
                  f"stop_weight {c.stop_weight}")
            for day in days:
                m = metrics_of(aecms.drive(resolve_cycle(day), problem["init_soc"]),
                               problem["start_cost_kj"])
                total[name] += m["scored_fuel_kwh"]
                off[name] += abs(m["final_soc"] - m["init_soc"]) > 0.02
                worst[name] = max(worst[name], abs(m["final_soc"] - m["init_soc"]))
        print(f"{vehicle} on the {len(days)} validation days: scored fuel / wltp's "
              + ", ".join(f"{n} {total[n] / total['wltp']:.4f}" for n in controllers)
              + "; days beyond 0.02 " + ", ".join(f"{n} {off[n]}" for n in controllers)
              + "; worst |dSOC| " + ", ".join(f"{n} {worst[n]:.3f}" for n in controllers) + "\n",
              flush=True)


if __name__ == "__main__":
    main()
