"""How much of DP's fuel (from full, on the benchmark's trips) is burnt at engine outputs below
the engine_kw map's deadband (env.engine_min_eff_share): a deadband that DP's own solution does
not use costs nothing against the benchmark.

    python scripts/studies/check_engine_deadband.py [--vehicles prius,cmax,sonata] [--shares 0.5,0.6,0.7,0.8]

Prints per vehicle, trip and share: the deadband's engine output (kW) and DP's fuel kWh below it.
"""
import argparse

import numpy as np

from hev_rl.env import PowerSplitEnv
from hev_rl.optimal import optimal
from hev_rl.sim import physics as P

TRIPS = ("wltp_c3*4", "udds+hwfet+us06+hwfet+udds+nedc")

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--vehicles", default="prius,cmax,sonata")
parser.add_argument("--shares", default="0.5,0.6,0.7,0.8")
args = parser.parse_args()
for vehicle in args.vehicles.split(","):
    for trip in TRIPS:
        res = optimal(vehicle, trip, method="dp", init_soc=None)
        t = res.traces
        fc_kwh = t[1:, P.FC_KW_IN] * np.diff(res.cycle.time_s) / 3600
        out = t[1:, P.FC_KW_OUT]
        for share in args.shares.split(","):
            env = PowerSplitEnv(vehicle, "udds", env_cfg={"action_map": "engine_kw",
                                                          "engine_min_eff_share": float(share)})
            min_kw = env.runs.engine_min_kw
            below = (out > 0) & (out < min_kw)
            print(f"{vehicle} {trip} share {share}: min {min_kw:.2f} kW; DP fuel below "
                  f"{fc_kwh[below].sum():.4f} of {fc_kwh.sum():.3f} kWh "
                  f"({int(below.sum())} of {int((out > 0).sum())} engine-on steps)", flush=True)
