"""What A-ECMS's step costs where the road asks no power, and that skipping it changes nothing:
the candidates' argmin (`kernels.greedy_choice`, which takes the first candidate without
stepping the others where the road asks no power) against a reference here that steps every
candidate at every step, both driving the same batch of A-ECMS runs side by side.

    python scripts/bench_greedy.py [--vehicle prius] [--cycles wltp_c3,cmap/4107032_1/2007-05-21]
                                   [--repeats 3]

The batch is a calibration's first pass: every (SOC feedback, kinetic share) of conf/optimal.yaml's
aecms grids at 16 values of s0, 41 candidates, experiment=cs_real's environment (load-point
shifting, 30 kJ a start) from the charge-sustaining start. Per cycle: the CPU of a pass with each
kernel (the least of --repeats, the two alternated), their ratio, the share of steps where the
road asks no power, and whether the traces are equal to the bit (exits non-zero if not).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np


def _reference_kernel():
    """`greedy_choice` as it was before the skip: every candidate stepped at every step."""
    from numba import njit

    from hev_rl.optimal.kernels import step_cost_kj
    from hev_rl.sim import physics as P

    @njit(cache=False, error_model="numpy")
    def every_candidate(veh, dt_s, cyc_mps, sin_slope, cos_slope, prev, shares, mode, s,
                        miss_price_kj_per_mps, start_kj, stop_kj, on_kj):
        n_runs, n_candidates = shares.shape
        out = np.empty(P.N_SIGNALS)
        best = np.zeros(n_runs, dtype=np.int64)
        for b in range(n_runs):
            least = np.inf
            was_on = prev[b, P.FC_KW_OUT] > 0.0
            for k in range(n_candidates):
                P.step_one(veh, dt_s[b], cyc_mps[b], sin_slope[b], cos_slope[b], prev[b],
                           shares[b, k], mode, out)
                cost = step_cost_kj(out, cyc_mps[b], dt_s[b], s[b], miss_price_kj_per_mps)
                on = out[P.FC_KW_OUT] > 0.0
                if on:
                    cost += on_kj[b]
                if on and not was_on:
                    cost += start_kj[b]
                elif was_on and not on and out[P.TRANS_KW_IN_REQ] > 0.0:
                    cost += stop_kj[b]
                if cost < least:
                    least = cost
                    best[b] = k
        return best

    return every_candidate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicle", default="prius")
    parser.add_argument("--cycles", default="wltp_c3,cmap/4107032_1/2007-05-21")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    sys.path.insert(0, os.path.dirname(__file__))
    from bench_cs import problem_of

    import hev_rl.powersplit.actions as actions
    from hev_rl.controllers.aecms import _with, run_greedy
    from hev_rl.powersplit.actions import candidate_actions
    from hev_rl.resolve import aecms_preset, resolve_cycle, resolve_vehicle
    from hev_rl.sim import physics as P

    problem = problem_of("cs_real", args.vehicle, [])
    preset = aecms_preset(False, None, problem["aecms_overrides"])
    settings, veh = preset.settings, resolve_vehicle(args.vehicle)
    candidates = candidate_actions(int(settings["candidates"]))
    cfgs = [_with(preset.reward, soc_feedback=float(k), soc_ref_kinetic=float(kin),
                  equivalence_factor=float(settings["s0_low"]), equivalence_factor_scale=1.0)
            for k in settings["soc_feedback_grid"] for kin in settings["soc_ref_kinetic_grid"]]
    offsets = [np.linspace(0.0, float(settings["s0_high"]) - float(settings["s0_low"]),
                           int(settings["s0_coarse_points"]))] * len(cfgs)
    kernels = {"skip": actions.greedy_choice, "every candidate": _reference_kernel()}
    failed = False
    for name in args.cycles.split(","):
        cyc = resolve_cycle(name)
        traces, cpu = {}, {k: [] for k in kernels}
        for _ in range(args.repeats):
            for label, kernel in kernels.items():
                actions.greedy_choice = kernel
                began = time.process_time()
                traces[label] = run_greedy(veh, cyc, preset.env, cfgs, offsets, candidates,
                                           problem["init_soc"])
                cpu[label].append(time.process_time() - began)
        actions.greedy_choice = kernels["skip"]
        idle = float(np.mean(traces["skip"][:, 1:, P.TRANS_KW_IN_REQ] <= 0.0))
        same = np.array_equal(traces["skip"], traces["every candidate"])
        failed |= not same
        least = {k: min(v) for k, v in cpu.items()}
        print(f"{args.vehicle} {name}: {traces['skip'].shape[0]} runs x {len(cyc) - 1} steps, "
              f"no power asked on {idle:.1%} of the steps; CPU skip {least['skip']:.2f} s, "
              f"every candidate {least['every candidate']:.2f} s, ratio "
              f"{least['skip'] / least['every candidate']:.3f} x; traces equal to the bit: "
              f"{same}", flush=True)
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
