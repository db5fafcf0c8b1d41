# Equivalent-fuel reward (hev_rl/reward.py), the cost ECMS minimises, with its SOC feedback:
#   r = -a1 * (fc_kw_in + s * ess_kw_out) * dt - a2 * [miss > speed_tol_mps] - a2_per_mps * miss
#   s = equivalence_factor + soc_feedback * (soc_ref - soc) / (max_soc - min_soc)
# s prices battery output in fuel (Pontryagin's costate of the charge), so a kWh taken from the
# battery now costs the fuel that must replace it; the feedback keeps the charge sustained.
# This reward prices energy differently from FASTSim's total_kwh: results are still reported in
# FASTSim's metrics (fuel, battery output, SOC-corrected fuel).
type: equivalent_fuel
a1: 1.0
# s0, kW of fuel per kW of battery output: a number; auto = 1 / fc_peak_eff (the battery kWh
# replaced by the engine at its best efficiency, a property of the vehicle); or fit = the mean
# price of charge on the training cycle (the s0 at which the reward's own greedy policy keeps
# the SOC at soc_ref on average there; fitted once when training starts, in ~0.3 s, and saved
# in the run's config.yaml as a number). Greedy, on the five vehicles x five cycles from the CS
# start with k = 20: auto's worst cell 97.1 % of DP, |end SOC - start| up to 0.020, most cells
# ending 0.01 high (s0 = 2.50 prices charge above the 2.33-2.41 fitted for four of the five);
# fit's worst 97.9 %, up to 0.018 (scripts/results/equivalence_factor.txt).
equivalence_factor: fit
# Change of s per SOC window of deviation from soc_ref. ECMS with this feedback, run greedily,
# reaches 97-100 % of the DP optimum on the five vehicles and five cycles with the final SOC
# within 0.02 of the start (5 gave up to 0.037, 50 lost up to 3 % more fuel).
soc_feedback: 20.0
# The SOC to sustain: cs = min_soc + env.cs_soc_margin (the charge-sustaining start), or a number.
soc_ref: cs
# Falling behind the trace: per step missed, and per m/s of miss.
a2: 0.0
speed_tol_mps: 0.01
a2_per_mps: 0.0
