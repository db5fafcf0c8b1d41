# Equivalent-fuel reward (hev_rl/powersplit/reward.py), the cost ECMS minimises, with its SOC feedback:
#   r = -a1 * (fc_kw_in + s * ess_kw_out) * dt - a2 * [miss > speed_tol_mps] - a2_per_mps * miss
#   s = equivalence_factor * equivalence_factor_scale + soc_feedback * (soc_ref - soc) / (max_soc - min_soc)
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
# fit's worst 97.9 %, up to 0.018 (scripts/studies/equivalence_factor.py and its log
# scripts/results/equivalence_factor.txt, at da6eb31: git show da6eb31:<path>).
equivalence_factor: fit
# s0 = equivalence_factor x this: a share of auto that holds for every vehicle (experiment=trip:
# on a depleting trip a battery kWh is worth less than the fuel that restores it at peak
# efficiency, scripts/studies/trip_reward_ceiling.py at da6eb31).
equivalence_factor_scale: 1.0
# Change of s per SOC window of deviation from soc_ref. ECMS with this feedback, run greedily,
# reaches 97-100 % of the DP optimum on the five vehicles and five cycles with the final SOC
# within 0.02 of the start (5 gave up to 0.037, 50 lost up to 3 % more fuel).
soc_feedback: 20.0
# The SOC to sustain: cs = min_soc + env.cs_soc_margin (the charge-sustaining start), or a number;
# or "trip" (a plug-in hybrid on a trip longer than its electric range, conf/experiment/trip.yaml):
# a reference falling linearly with the distance driven, from the episode's start SOC to
# min_soc + trip_end_soc_margin at the trip's end (the line ECMS follows on a depleting trip), so
# that the battery is spread over the trip rather than emptied first and then sustained. The
# trip's length comes from the cycle trace, as a navigation system would give it.
soc_ref: cs
# Share of the vehicle's kinetic energy (at the step's start) by which the reference is lowered:
# the room the next stop's regeneration will fill, so that a sustaining policy arrives at a stop
# below its target by about what braking returns. 0 = off. Greedy, five vehicles x five cycles
# (scripts/studies/equivalence_factor.py --ref-kinetic, at da6eb31): median share of DP 99.58 % at 0, 99.69 at 0.2,
# 99.72 at 0.3, 99.67 at 0.4; the C-MAX's NEDC end SOC +0.015 -> +0.004 at 0.3.
soc_ref_kinetic: 0.0
# soc_ref trip: where the reference ends, above min_soc. DP from full on a trip ends 0.01-0.02
# above min_soc (Prius 4 x WLTP-C3: 0.266, min_soc 0.25); 0.01 leaves the feedback room to hold
# the SOC off min_soc, where the rule's own charge sustaining would take over.
trip_end_soc_margin: 0.01
# soc_ref trip: the gain ki of an integral term, s += ki x J / window, J the integral of
# (reference - SOC) over the share of the trip driven (hev_rl/powersplit/reward.py). 0 = off (the paper's
# and experiment=cs's proportional feedback); experiment=trip sets it (docs/trips.md).
soc_integral: 0.0
# Falling behind the trace: per step missed, and per m/s of miss.
a2: 0.0
speed_tol_mps: 0.01
a2_per_mps: 0.0
# Each step's reward less what driving it electrically is priced at (s x the battery output an
# all-electric step would take, from the step's cycle power): a function of the state alone, so
# every step's best action is unchanged, and the one-step critic fits only what the split changes
# instead of the whole price of the demand. Needs agent.gamma 0 (with gamma > 0 a state-only term
# moves the optimum). Measured (docs/trips.md, the preset table): experiment=trip 29 of 30 cells (26
# without), on there; experiment=cs, Prius seeds 0-2, no gain (WLTP-C3 97.9 against 98.2 % of DP).
electric_baseline: false
# What the baseline prices the electric drive at: "step", the step's own s (with its SOC
# feedback: a function of the state, which moves the optimum unless gamma is 0); or "s0", s0 alone:
# then the baseline is a function of the cycle alone (the trace, not the achieved speed), which no
# action changes, so it moves no action's ranking whatever gamma, and the critic is spared the
# price of the demand.
electric_baseline_price: step
# A start's fuel-equivalent cost, kJ (0 = off: FASTSim's problem, starts free), charged in the step
# that starts the engine; the benchmarks score the same price beside the SOC-corrected fuel
# (scored_fuel_kwh). conf/experiment/cs.yaml sets the documented value and its source.
start_cost_kj: 0.0
# The hysteresis of the reward's step-wise argmax (A-ECMS, the residual policy's split), as a
# production controller's: there a candidate that starts the engine is charged start_weight x
# start_cost_kj, one that stops it while the road asks for power stop_weight x start_cost_kj
# (reward.equivalence_factor=aecms takes A-ECMS's calibrated weights); the reward itself charges
# a start its price and a stop nothing.
start_weight: 1.0
stop_weight: 0.0
# With equivalence_factor=aecms: the cycle A-ECMS is calibrated on (a name as cycle= takes it,
# e.g. a trip of real days); null is conf/optimal.yaml's aecms.fit_cycle (WLTP-C3).
aecms_fit_cycle: null
# With equivalence_factor=aecms: the calibration's cycles besides the fit cycle, keys of
# conf/optimal.yaml's aecms.variants (count, seed) or of train.cycle_augment that replace its
# (experiment=cs_real: windows of training days, as its episodes are drawn); null keeps them.
aecms_variants: null
# With equivalence_factor=aecms: the kinetic shares the calibration tries (its reference lowered
# by that share of the kinetic energy, in SOC), in place of conf/optimal.yaml's
# aecms.soc_ref_kinetic_grid; null keeps that grid.
aecms_soc_ref_kinetic_grid: null
