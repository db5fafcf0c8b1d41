"""A-ECMS with a retrospective-window price of charge: does the driving of the last W seconds
tell a charge-sustaining controller its cycle's price? (docs/charge_sustaining.md, "The learner
or the information?")

    python scripts/studies/window_price.py [--vehicles prius,cmax,sonata,volt]
        [--windows 900,1200,1800] [--gains 0.5,0.75,1] [--test W,G]

The classic adaptive ECMS of the literature re-estimates s from a window of past driving. Here,
per cycle and vehicle, without learning and without any regression on training data:
  1. constant-s ECMS (A-ECMS's argmin with its SOC feedback off) is run alongside at every s of
     a grid (s0 - 1 .. s0 + 1), from the charge-sustaining start: each run's battery energy per
     step, for each s, as the steps are driven;
  2. at each step, the window price: the s at which those runs drew, over the last W seconds
     driven, as much charge as they put back (interpolated on the grid; clipped to it); causal:
     each step is decided on the price of the steps before it;
  3. A-ECMS with s0 shifted by G x (1 - exp(-t / W)) x (window price - s0), the weight growing as
     the window fills.
Validation cycles only by default: `wltp` and `gentle` of scripts/studies/price_estimator.py.
Printed: each variant's SOC-corrected fuel as a share of A-ECMS's (A-ECMS / it x 100; above 100
is better) and its end SOC - start, per cycle and as means. --test W,G runs that one setting,
once, on the benchmark's five cycles (test data), as a share of DP's SOC-corrected fuel (DP's
and the bench's A-ECMS from scripts/results/bench_cs_refs.csv). In experiment=cs's environment.
Output: scripts/results/window_price.txt.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import price_estimator as pe  # noqa: E402

GRID_HALFWIDTH = 1.0
GRID_POINTS = 41


def window_prices(veh, cyc, env_cfg, calibrated, candidates, windows_s) -> dict[float, np.ndarray]:
    """{W: (T,) the window price once each step has been driven (sample i: the steps up to i
    within the last W seconds); price_estimator.aecms_runs decides step i with sample i - 1's."""
    from hev_rl.optimal.aecms import run_greedy
    from hev_rl.sim import physics as P

    s0 = float(calibrated["equivalence_factor"])
    shifts = np.linspace(-GRID_HALFWIDTH, GRID_HALFWIDTH, GRID_POINTS)
    constant = dict(calibrated, soc_feedback=0.0)
    traces = run_greedy(veh, cyc, env_cfg, [constant], [shifts], candidates)
    dt_s = np.diff(cyc.time_s, prepend=cyc.time_s[0])
    # charge drawn so far per s of the grid (kWh; decreasing in s: a dearer charge is spent less)
    drawn = np.cumsum(traces[:, :, P.ESS_KW_OUT] * dt_s[None, :] / 3600.0, axis=1)
    out = {}
    for window_s in windows_s:
        first = np.searchsorted(cyc.time_s, cyc.time_s - window_s)
        price = np.full(len(cyc), s0)
        for i in range(1, len(cyc)):
            # the steps driven up to sample i, within the window: rows first[i]..i
            before = first[i] - 1
            net = drawn[:, i] - (drawn[:, before] if before >= 0 else 0.0)
            if net[0] <= 0:
                price[i] = s0 + shifts[0]
            elif net[-1] >= 0:
                price[i] = s0 + shifts[-1]
            else:
                k = int(np.argmax(net < 0))
                a, b = net[k - 1], net[k]
                price[i] = s0 + shifts[k - 1] + (shifts[k] - shifts[k - 1]) * a / (a - b)
        out[window_s] = price
    return out


def shift_rows(cyc, prices, s0, settings) -> np.ndarray:
    """(variants, T): G x (1 - exp(-t / W)) x (window price - s0) per (W, G) of `settings`."""
    t_s = cyc.time_s - cyc.time_s[0]
    return np.stack([gain * (1.0 - np.exp(-t_s / window_s)) * (prices[window_s] - s0)
                     for window_s, gain in settings])


def main() -> None:
    from hev_rl.optimal.aecms import aecms_reward, calibration, preset_configs
    from hev_rl.optimal.argmin import candidate_actions
    from hev_rl.simulate import resolve_vehicle

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="prius,cmax,sonata,volt")
    parser.add_argument("--windows", default="900,1200,1800", help="W, seconds")
    parser.add_argument("--gains", default="0.5,0.75,1", help="G")
    parser.add_argument("--test", metavar="W,G",
                        help="run this one setting on the benchmark's cycles instead (test data)")
    args = parser.parse_args()
    try:
        if args.test:
            window_s, gain = (float(x) for x in args.test.split(","))
            settings = [(window_s, gain)]
        else:
            settings = [(float(w), float(g)) for w in args.windows.split(",")
                        for g in args.gains.split(",")]
    except ValueError:
        parser.error("--windows, --gains: comma-separated numbers; --test: W,G (two numbers)")
    if any(w <= 0 for w, _ in settings):
        parser.error("a window must be > 0 seconds")
    env_cfg, reward_cfg = preset_configs(False)
    print(f"# scripts/studies/window_price.py --vehicles {args.vehicles} " + (
        f"--test {args.test}" if args.test else f"--windows {args.windows} --gains {args.gains}"))
    labels = [f"W{w:g} G{g:g}" for w, g in settings]
    for vehicle in args.vehicles.split(","):
        veh = resolve_vehicle(vehicle)
        calib = calibration(veh, False)
        calibrated = aecms_reward(calib, reward_cfg)
        candidates = candidate_actions(calib.candidates)
        if args.test:
            test(veh, vehicle, env_cfg, calibrated, candidates, settings[0])
            continue
        shares: dict[tuple[str, str], list[float]] = {}
        sets = [("wltp", c) for c in pe.validation_cycles()] + [
            ("gentle", c) for c in pe.gentle_validation_cycles()]
        for name, cyc in sets:
            prices = window_prices(veh, cyc, env_cfg, calibrated, candidates,
                                   sorted({w for w, _ in settings}))
            rows = shift_rows(cyc, prices, calib.equivalence_factor, settings)
            m = pe.aecms_runs(veh, cyc, env_cfg, calibrated,
                              np.vstack([np.zeros(len(cyc)), rows]))
            fuel = np.asarray(m["soc_corrected_fuel_kwh"])
            d_soc = np.asarray(m["final_soc"] - m["init_soc"])
            share = 100.0 * fuel[0] / fuel[1:]
            for label, value in zip(labels, share, strict=True):
                shares.setdefault((name, label), []).append(float(value))
            print(f"{vehicle:7s} {cyc.name[:30]:30s} A-ECMS ({d_soc[0]:+.3f}) " + " ".join(
                f"{label} {value:6.2f} ({d:+.3f})"
                for label, value, d in zip(labels, share, d_soc[1:], strict=True)), flush=True)
        for name in ("wltp", "gentle"):
            print(f"{vehicle:7s} {name} mean (worst): " + "  ".join(
                f"{label} {np.mean(shares[(name, label)]):6.2f} "
                f"({np.min(shares[(name, label)]):6.2f})" for label in labels), flush=True)
        both = {label: shares[("wltp", label)] + shares[("gentle", label)] for label in labels}
        print(f"{vehicle:7s} all 11 mean (worst): " + "  ".join(
            f"{label} {np.mean(v):6.2f} ({np.min(v):6.2f})" for label, v in both.items()),
            flush=True)


def test(veh, vehicle, env_cfg, calibrated, candidates, setting) -> None:
    """The benchmark's cycles, once: A-ECMS and the window price's setting, shares of DP."""
    s0 = float(calibrated["equivalence_factor"])

    def shift(cyc) -> np.ndarray:
        prices = window_prices(veh, cyc, env_cfg, calibrated, candidates, [setting[0]])
        return shift_rows(cyc, prices, s0, [setting])[0]

    pe.bench_shares(veh, vehicle, env_cfg, calibrated, shift, "window price")


if __name__ == "__main__":
    main()
