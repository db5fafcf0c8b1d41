"""The SOC a cycle's last stop puts back into the battery, per vehicle (docs/charge_sustaining.md).

    python scripts/studies/final_stop_regen.py [--vehicles prius,cmax,sonata,volt,i3]
                                       [--cycles nedc,wltp_c3,hwfet,us06,udds]

FASTSim's rule-based control from the charge-sustaining start; for each cycle, the SOC at its
end minus the SOC where its final deceleration begins (the last sample from which the trace's
speed only falls to the final stop). A policy that does not know the stop is coming ends about
this much above the SOC it held before it; issue 11's check allows 0.02 in all.
"""

from __future__ import annotations

import argparse

import numpy as np


def final_deceleration_start(speed_mps: np.ndarray) -> int:
    """Index where the last run of non-increasing speed down to the final stop begins."""
    moving = np.nonzero(speed_mps > 0.1)[0]
    k = int(moving[-1]) if moving.size else 0
    while k > 0 and speed_mps[k - 1] >= speed_mps[k]:
        k -= 1
    return k


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="prius,cmax,sonata,volt,i3")
    parser.add_argument("--cycles", default="nedc,wltp_c3,hwfet,us06,udds")
    args = parser.parse_args()

    from hev_rl.simulate import simulate

    cycles = args.cycles.split(",")
    print("vehicle  " + "  ".join(f"{c:>22s}" for c in cycles))
    for vehicle in args.vehicles.split(","):
        cells = []
        for cycle in cycles:
            run = simulate(vehicle, cycle, "rule", init_soc="cs")
            soc, speed = run.trace("soc"), run.cycle_mps
            k = final_deceleration_start(speed)
            cells.append(f"{speed[k] * 3.6:4.0f} km/h -> 0: {soc[-1] - soc[k]:+.4f}")
        print(f"{vehicle:8s} " + "  ".join(f"{c:>22s}" for c in cells))


if __name__ == "__main__":
    main()
