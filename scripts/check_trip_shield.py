"""Volt/i3 (all-electric DP) on the trips: the trained RL policy and an always-engine-off policy, each
through the shield's hold (the benchmark's) and fill: is the fuel the policy's or the hold's?

    python scripts/check_trip_shield.py volt_s0 i3_s1   (runs under outputs/bench/trips/runs)

Prints per run, trip, policy and shield: fuel kWh, max speed miss m/s, end SOC.
"""
import sys
from pathlib import Path

import numpy as np

from hev_rl.env import PowerSplitEnv
from hev_rl.evaluate import evaluate_policy
from hev_rl.sim import physics as P
from hev_rl.simulate import resolve_cycle
from hev_rl.transfer import open_run

for name in sys.argv[1:]:
    run = open_run(Path(f"outputs/bench/trips/runs/{name}"))
    for trip in ("wltp_c3*4", "udds+hwfet+us06+hwfet+udds+nedc"):
        cyc = resolve_cycle(trip)
        for shield in ("hold", "fill"):
            cfg = dict(run.env_cfg, shield=shield)
            res = evaluate_policy(run.policy("final.pt"), run.vehicle, cyc, cfg, run.reward_cfg).result
            print(name, trip, "rl", shield, round(res.metrics["fuel_kwh"], 4),
                  round(res.metrics["max_speed_miss_mps"], 3), round(res.metrics["final_soc"], 4))
            env = PowerSplitEnv(run.vehicle, cyc, cfg, run.reward_cfg)
            env.reset(seed=0)
            done = False
            while not done:
                _, _, _, done, _ = env.step(np.array([-1.0]))
            t = env.traces
            fuel = float(np.sum(t[1:, P.FC_KW_IN] * np.diff(cyc.time_s)) / 3600)
            print(name, trip, "engine-off", shield, round(fuel, 4),
                  round(float(np.abs(cyc.speed_mps - t[:, P.MPS_ACH]).max()), 3),
                  round(float(t[-1, P.SOC]), 4))
