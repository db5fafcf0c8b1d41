"""Trained trip policies and an always-engine-off policy through other shield settings than the
ones they were trained with: is the fuel (and the speed miss) the policy's or the shield's?

    python scripts/studies/check_trip_shield.py [--out outputs/bench/trips]
        [--shields hold,fill,fill+5,hold+5] volt_s0 i3_s1 ...   (runs under --out/runs)

A shield setting is env.shield, optionally `+N`: env.shield_ahead_s=N (the look-ahead floor).
Prints per run, trip, policy and shield: fuel kWh, max speed miss m/s, where it is (s) with the
engine's and the motor's output there, end SOC.
"""
import argparse
from pathlib import Path

import numpy as np

from hev_rl.env import PowerSplitEnv
from hev_rl.evaluate import evaluate_policy
from hev_rl.sim import physics as P
from hev_rl.simulate import resolve_cycle
from hev_rl.transfer import open_run

TRIPS = ("wltp_c3*4", "udds+hwfet+us06+hwfet+udds+nedc")


def shield_cfg(env_cfg: dict, setting: str) -> dict:
    mode, _, ahead = setting.partition("+")
    return dict(env_cfg, shield=mode, shield_ahead_s=float(ahead) if ahead else 0)


def describe(cyc, traces: np.ndarray) -> str:
    dt = np.diff(cyc.time_s)
    fuel = float(np.sum(traces[1:, P.FC_KW_IN] * dt) / 3600)
    miss = np.abs(cyc.speed_mps - traces[:, P.MPS_ACH])
    i = int(np.argmax(miss))
    return (f"fuel {fuel:.4f} miss {miss[i]:.3f} at {cyc.time_s[i]:.0f} s (fc "
            f"{traces[i, P.FC_KW_OUT]:.1f} kW, mc {traces[i, P.MC_MECH_KW_OUT]:.1f} kW) "
            f"soc {traces[-1, P.SOC]:.4f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="outputs/bench/trips")
    parser.add_argument("--shields", default="hold,fill")
    parser.add_argument("--no-engine-off", action="store_true")
    parser.add_argument("runs", nargs="+")
    args = parser.parse_args()
    for name in args.runs:
        run = open_run(Path(args.out) / "runs" / name)
        for trip in TRIPS:
            cyc = resolve_cycle(trip)
            for setting in args.shields.split(","):
                cfg = shield_cfg(run.env_cfg, setting)
                ev = evaluate_policy(run.policy("final.pt"), run.vehicle, cyc, cfg, run.reward_cfg)
                print(name, trip, "rl", setting, describe(cyc, ev.result.traces), flush=True)
                if args.no_engine_off:
                    continue
                env = PowerSplitEnv(run.vehicle, cyc, cfg, run.reward_cfg)
                env.reset(seed=0)
                done = False
                while not done:
                    _, _, _, done, _ = env.step(np.array([-1.0]))
                print(name, trip, "engine-off", setting, describe(cyc, env.traces), flush=True)


if __name__ == "__main__":
    main()
