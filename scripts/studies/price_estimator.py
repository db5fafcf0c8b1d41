"""Would a charge-sustaining controller gain by estimating the cycle's price of charge from the
driving so far? The ceiling of the hindsight-price agent (measured, not kept:
docs/charge_sustaining.md).

    python scripts/studies/price_estimator.py [--vehicles prius,sonata,cmax] [--train-cycles 40]
        [--stretch] [--validation wltp,gentle] [--test]

DP's price of charge is constant within a cycle and differs between cycles with how hard they
drive (docs/design.md). Per vehicle, on training data only:
  1. each of --train-cycles generated training cycles (one or two of WLTP-C3's phases or the
     whole cycle, half compressed in time up to 1.3 x, speed noise) gets its hindsight shift:
     the shift of A-ECMS's s0 (its calibrated k and kinetic share) that, knowing the cycle whole,
     burns the least SOC-corrected fuel ending within 0.02 of the start (the mean of the grid's
     shifts within 0.1 % of the least);
  2. a least-squares line from the cycle's drive history at its end (exponentially weighted
     means over 600 s of the positive cycle power and of the speed) to that shift; with
     --stretch, half the training cycles are also played slower, 0.75-1 x in time (gentler
     accelerations: driving like the gentle validation set's, which the generator's compression
     alone never gives);
  3. on validation cycles (none of the benchmark's cycles): `wltp`, WLTP-C3 and generated
     crops of it (validation_cycles); `gentle`, generated gentle variants of its urban phases
     (gentle_validation_cycles):
     A-ECMS; the best constant shift of the grid for that cycle (not causal: the ceiling of
     any price correction held over the cycle); A-ECMS at the cycle's hindsight shift (not
     causal: what the agent was trained toward); and A-ECMS
     with the line's estimate from the history so far added to s0 at every step (causal), as
     it is and shrunk early by the window's weight (1 - exp(-t / 600 s)).
  4. with --test, once, for the setting chosen on validation (--stretch, shrunk): the benchmark's
     five cycles (test data), A-ECMS and A-ECMS with the shrunk estimate, each as a share of
     DP's SOC-corrected fuel (DP's from scripts/results/bench_cs_refs.csv, with A-ECMS's there
     as a check that this A-ECMS is the bench's).
A-ECMS runs in experiment=cs's environment (its shield's fill; the first run of this study, kept
in scripts/results/price_estimator.txt below the fill runs, was measured with the hold). Printed
per cycle: each one's SOC-corrected fuel as a share of A-ECMS's (A-ECMS / it x 100: above 100 is
better than A-ECMS) and its end SOC - start. Output: scripts/results/price_estimator.txt.
"""

from __future__ import annotations

import argparse

import numpy as np

HISTORY_S = 600.0
SHIFTS = np.linspace(-0.8, 0.8, 41)
NEAR_SHARE = 0.001
SOC_TOLERANCE = 0.02
TRAINING = {"enabled": True, "trip_parts": ["wltp_c3_low", "wltp_c3_low_medium",
                                            "wltp_c3_extra_high", "wltp_c3"],
            "trip_parts_min": 1, "trip_parts_max": 2, "speed_noise_std_mps": 0.5,
            "noise_smoothing_s": 10, "time_scale_max": 1.3, "time_scale_share": 0.5}


def history(veh, cyc) -> np.ndarray:
    """(T, 3) per sample: exponentially weighted means (HISTORY_S) of the positive cycle power
    (kW) and of the speed (m/s) over the steps driven so far, and the window's weight."""
    from hev_rl.sim import physics as P

    demand = np.empty(len(cyc))
    P.cycle_demand_kw(veh.kernel, cyc.time_s, cyc.speed_mps, cyc.sin_slope, cyc.cos_slope,
                      demand)
    out = np.zeros((len(cyc), 3))
    power = speed = weight = 0.0
    for i in range(1, len(cyc)):
        dt_s = cyc.time_s[i] - cyc.time_s[i - 1]
        decay = np.exp(-dt_s / HISTORY_S)
        power = power * decay + max(demand[i], 0.0) * dt_s
        speed = speed * decay + cyc.speed_mps[i] * dt_s
        weight = weight * decay + dt_s
        out[i] = power / weight, speed / weight, weight / HISTORY_S
    return out


def aecms_runs(veh, cyc, env_cfg, reward_cfg, shifts):
    """A-ECMS on `cyc` from the charge-sustaining start, one run per row of `shifts` (runs, T):
    the shift of s at each step. Returns the metrics of the runs."""
    from hev_rl.batch import Runs
    from hev_rl.optimal.argmin import candidate_actions
    from hev_rl.reward import make_reward
    from hev_rl.sim.run import batch_metrics

    shifts = np.atleast_2d(shifts)
    runs = Runs(veh, cyc, env_cfg, reward_cfg, shifts.shape[0], None)
    reward = make_reward(veh, dict(reward_cfg), float(runs.cfg["cs_soc_margin"]))
    rng = np.random.default_rng(0)  # unused: the runs start on the cycle, at the CS start
    for b in range(runs.n_runs):
        runs.reset_run(b, rng)
    candidates = candidate_actions(41)
    for i in range(1, len(cyc)):
        # the shift known when the step is decided: the history up to the sample it starts at
        runs.step(runs.greedy_actions(candidates, runs.equivalence(reward) + shifts[:, i - 1]))
    return batch_metrics(veh, cyc, np.stack(runs.traces))


def hindsight_shift(veh, cyc, env_cfg, reward_cfg) -> tuple[float, float]:
    """(the hindsight shift, the least SOC-corrected fuel of the grid's shifts ending within
    the tolerance: the best constant shift's, kWh)."""
    metrics = aecms_runs(veh, cyc, env_cfg, reward_cfg,
                         np.repeat(SHIFTS[:, None], len(cyc), axis=1))
    fuel = np.asarray(metrics["soc_corrected_fuel_kwh"])
    d_soc = np.abs(np.asarray(metrics["final_soc"] - metrics["init_soc"]))
    ok = d_soc <= SOC_TOLERANCE
    if not ok.any():
        best = int(np.argmin(d_soc))
        return float(SHIFTS[best]), float(fuel[best])
    near = ok & (fuel <= fuel[ok].min() * (1.0 + NEAR_SHARE))
    return float(SHIFTS[near].mean()), float(fuel[ok].min())


def validation_cycles() -> list:
    """WLTP-C3, three crops of it (35-100 %) with 0.5 m/s of smoothed speed noise and two
    crops (50-100 %) compressed up to 1.3 x in time, drawn from seed 2024: validation data."""
    from hev_rl.sim.augment import make_cycle_sampler
    from hev_rl.simulate import resolve_cycle

    base = resolve_cycle("wltp_c3")
    crops = make_cycle_sampler(base, {"enabled": True, "crop_min_fraction": 0.35,
                                      "speed_noise_std_mps": 0.5, "noise_smoothing_s": 10})
    compressed = make_cycle_sampler(base, {"enabled": True, "crop_min_fraction": 0.5,
                                           "time_scale_max": 1.3})
    rng = np.random.default_rng(2024)
    return [base] + [crops(rng) for _ in range(3)] + [compressed(rng) for _ in range(2)]


def gentle_validation_cycles() -> list:
    """Gentle driving made from WLTP-C3's urban phases, with 0.5 m/s of smoothed speed noise
    drawn from seed 2025: the low phase, the low and medium phases, the low phase played 0.8 x
    as fast (gentler accelerations), the low phase twice, the low and medium phases at 0.85 x:
    validation data like the benchmark's urban cycles, none of them."""
    from hev_rl.sim.augment import add_speed_noise, compress_time
    from hev_rl.sim.cycle import join_cycles
    from hev_rl.simulate import resolve_cycle

    low, low_medium = resolve_cycle("wltp_c3_low"), resolve_cycle("wltp_c3_low_medium")
    rng = np.random.default_rng(2025)
    shapes = [low, low_medium, compress_time(low, 0.8),
              join_cycles([low, low], f"{low.name}*2"), compress_time(low_medium, 0.85)]
    return [add_speed_noise(cyc, 0.5, 10, rng) for cyc in shapes]


def training_sampler(base, stretch: bool):
    """rng -> a training cycle (TRAINING), half of them then played 0.75-1 x as fast if
    `stretch`."""
    from hev_rl.sim.augment import compress_time, make_cycle_sampler

    inner = make_cycle_sampler(base, TRAINING)

    def sample(rng: np.random.Generator):
        cyc = inner(rng)
        if stretch and rng.random() < 0.5:
            cyc = compress_time(cyc, float(rng.uniform(0.75, 1.0)))
        return cyc

    return sample


def main() -> None:
    from hev_rl.optimal.aecms import aecms_reward, calibration, preset_configs
    from hev_rl.simulate import resolve_cycle, resolve_vehicle

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="prius,sonata,cmax")
    parser.add_argument("--train-cycles", type=int, default=40)
    parser.add_argument("--stretch", action="store_true",
                        help="half the training cycles also played 0.75-1 x as fast")
    parser.add_argument("--validation", default="wltp,gentle",
                        help="validation sets, of: wltp, gentle")
    parser.add_argument("--test", action="store_true",
                        help="also the benchmark's five cycles (test data: run once)")
    args = parser.parse_args()
    sets = {"wltp": validation_cycles, "gentle": gentle_validation_cycles}
    chosen = args.validation.split(",")
    unknown = [name for name in chosen if name not in sets]
    if unknown:
        parser.error(f"--validation {','.join(unknown)}: allowed {', '.join(sets)}")
    env_cfg, reward_cfg = preset_configs(False)
    base = resolve_cycle("wltp_c3")
    validation = [(name, cyc) for name in chosen for cyc in sets[name]()]
    print(f"# scripts/studies/price_estimator.py --vehicles {args.vehicles} --train-cycles "
          f"{args.train_cycles}{' --stretch' if args.stretch else ''} --validation "
          f"{args.validation}{' --test' if args.test else ''}\n# SOC-corrected fuel as a share of A-ECMS's (A-ECMS / it x 100; "
          "> 100 is better), (end SOC - start)")
    for vehicle in args.vehicles.split(","):
        veh = resolve_vehicle(vehicle)
        calibrated = aecms_reward(calibration(veh, False), reward_cfg)
        sampler = training_sampler(base, args.stretch)
        train_rng = np.random.default_rng(11)
        features, targets = [], []
        for _ in range(args.train_cycles):
            cyc = sampler(train_rng)
            end = history(veh, cyc)[-1]
            features.append([1.0, end[0] / 10.0, end[1] / 10.0])
            targets.append(hindsight_shift(veh, cyc, env_cfg, calibrated)[0])
        x, y = np.array(features), np.array(targets)
        coef = np.linalg.lstsq(x, y, rcond=None)[0]
        r2 = 1.0 - np.var(y - x @ coef) / np.var(y)
        print(f"{vehicle:7s} training: {len(y)} cycles, hindsight shifts {y.min():+.2f}..{y.max():+.2f}; "
              f"shift = {coef[0]:+.3f} {coef[1]:+.3f} x power/10 kW {coef[2]:+.3f} x speed/10 m/s "
              f"(r2 {r2:.2f})", flush=True)
        shares = {name: {"best shift": [], "hindsight": [], "estimate": [], "shrunk": []}
                  for name in chosen}
        for name, cyc in validation:
            h = history(veh, cyc)
            estimate = np.c_[np.ones(len(cyc)), h[:, 0] / 10.0, h[:, 1] / 10.0] @ coef
            own, best_kwh = hindsight_shift(veh, cyc, env_cfg, calibrated)
            rows = np.stack([np.zeros(len(cyc)), np.full(len(cyc), own), estimate,
                             estimate * h[:, 2]])
            m = aecms_runs(veh, cyc, env_cfg, calibrated, rows)
            fuel = np.asarray(m["soc_corrected_fuel_kwh"])
            d_soc = np.asarray(m["final_soc"] - m["init_soc"])
            share = 100.0 * fuel[0] / fuel
            best = 100.0 * fuel[0] / best_kwh
            for key, value in zip(shares[name], [best, *share[1:]], strict=True):
                shares[name][key].append(value)
            print(f"{vehicle:7s} {cyc.name[:30]:30s} A-ECMS ({d_soc[0]:+.3f})  best shift: "
                  f"{best:6.2f}  hindsight "
                  f"{own:+.2f}: {share[1]:6.2f} ({d_soc[1]:+.3f})  estimate: {share[2]:6.2f} "
                  f"({d_soc[2]:+.3f})  shrunk: {share[3]:6.2f} ({d_soc[3]:+.3f})", flush=True)
        for name in chosen:
            print(f"{vehicle:7s} {name} validation mean (worst): " + "  ".join(
                f"{key} {np.mean(v):6.2f} ({np.min(v):6.2f}), above A-ECMS on "
                f"{np.sum(np.array(v) > 100)} of {len(v)}" for key, v in shares[name].items()),
                flush=True)
        if args.test:
            test_shares(veh, vehicle, env_cfg, calibrated, coef)


BENCH_CYCLES = ("wltp_c3", "udds", "hwfet", "nedc", "us06")
BENCH_REFS = "scripts/results/bench_cs_refs.csv"


def test_shares(veh, vehicle: str, env_cfg, calibrated, coef) -> None:
    """The benchmark's cycles (test data), once: A-ECMS with the shrunk estimate."""

    def shrunk(cyc) -> np.ndarray:
        h = history(veh, cyc)
        return (np.c_[np.ones(len(cyc)), h[:, 0] / 10.0, h[:, 1] / 10.0] @ coef) * h[:, 2]

    bench_shares(veh, vehicle, env_cfg, calibrated, shrunk, "shrunk estimate")


def bench_shares(veh, vehicle: str, env_cfg, calibrated, shift_of, label: str) -> None:
    """Print, per benchmark cycle (test data) and as their mean, A-ECMS and A-ECMS shifted by
    `shift_of(cycle)` ((T,): the shift of s0 at each sample) as shares of DP's SOC-corrected
    fuel, with the bench's own A-ECMS share beside them (a check that this A-ECMS is the
    bench's)."""
    import pandas as pd

    from hev_rl.simulate import resolve_cycle

    refs = pd.read_csv(BENCH_REFS).set_index(["vehicle", "cycle", "strategy"])
    rows = []
    for name in BENCH_CYCLES:
        cyc = resolve_cycle(name)
        m = aecms_runs(veh, cyc, env_cfg, calibrated,
                       np.stack([np.zeros(len(cyc)), shift_of(cyc)]))
        fuel = np.asarray(m["soc_corrected_fuel_kwh"])
        d_soc = np.asarray(m["final_soc"] - m["init_soc"])
        dp = float(refs.loc[(vehicle, name, "dp"), "soc_corrected_fuel_kwh"])
        bench = float(refs.loc[(vehicle, name, "aecms"), "soc_corrected_fuel_kwh"])
        rows.append(100.0 * dp / fuel)
        print(f"{vehicle:7s} test {name:8s} share of DP: A-ECMS {100 * dp / fuel[0]:6.2f} "
              f"(bench's {100 * dp / bench:6.2f}, {d_soc[0]:+.3f})  {label} "
              f"{100 * dp / fuel[1]:6.2f} ({d_soc[1]:+.3f})", flush=True)
    shares = np.array(rows)
    print(f"{vehicle:7s} test mean: A-ECMS {shares[:, 0].mean():6.2f}  {label} "
          f"{shares[:, 1].mean():6.2f}", flush=True)


if __name__ == "__main__":
    main()
