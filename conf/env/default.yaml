# The RL environment (hev_rl/PowerSplit-v0): one episode is one pass over the drive cycle.
# Initial SOC: null = FASTSim's start (max_soc for PHEVs, charge-balanced for HEVs), a number,
# or "cs" for a charge-sustaining start: min_soc + cs_soc_margin for a plug-in hybrid, the middle
# of the SOC window for an HEV (hev_rl.sim.drive.cs_start_soc: a 1 kWh battery needs room for the
# last stop's regeneration).
init_soc: null
cs_soc_margin: 0.05
# Action: the engine's share of the cycle power, a = p_engine / p_cycle in [0, a_max]; the agent
# acts in u in [-1, 1]. action_map "linear": a = a_max (u + 1) / 2. "deadband": a = a_max max(u, 0),
# so that the whole lower half of the agent's range means "engine off". An engine asked for a
# sliver of the demand runs at 10-20 % efficiency, and a tanh actor reaches u = -1 only in the
# limit: under the linear map "engine off" is a single point that it never quite hits.
# "engine_kw": u <= 0 is engine off, u > 0 asks for u x fc_max_kw of engine power, applied as its
# share of the step's cycle power (at most a_max): the engine's efficiency is a function of its
# power, so in kW its best operating point is one action whatever the demand.
a_max: 1.0
action_map: deadband
# What the agent's action is: "direct", the split itself (through action_map); or
# "aecms_residual", a correction of causal adaptive ECMS's equivalence factor,
# s = s_reward + residual_s_range x u, the split then being A-ECMS's argmin of fuel + s x
# battery power over its candidate engine powers (ActionMap.split_actions,
# hev_rl/powersplit/actions.py): a model inside the policy at run time. Needs
# reward=equivalent_fuel and action_map engine_kw. Or "aecms_engine": a bias on the engine's
# state in A-ECMS's argmin, at its own s and hysteresis: a candidate that runs the engine pays
# residual_engine_kj x u more than one that does not (u > 0 keeps the engine off longer, u < 0
# on longer; u = 0 is A-ECMS), so that a learner may time the starts a one-step argmax cannot.
policy: direct
residual_s_range: 0.5
residual_engine_kj: 10.0
# aecms_engine: a SOC distance from A-ECMS's own reference (its soc_ref, lowered by the kinetic
# share) beyond which u may only push the charge back: above it u < 0 (the engine pulled on,
# charging) counts as 0, below it u > 0 (held off, draining) does. 0 = off.
residual_soc_band: 0.0
# Observation scaling: speeds / speed_scale_mps, acceleration / accel_scale_mps2; SOC is
# mapped to [0, 1] over the vehicle's SOC window.
speed_scale_mps: 40.0
accel_scale_mps2: 3.0
# Add the engine's and the motor's output (/ fc_max_kw, / mc_max_kw) to the paper's four
# features. Their ramp limits make what they can give next step depend on what they give now,
# which the paper's state does not show; off by default (the paper's state).
observe_powertrain: false
# SOC feature: "window" maps the vehicle's SOC window to [0, 1] (the paper); "band" gives
# (soc - target) / soc_band_halfwidth around the charge-sustaining target (the "cs" start),
# where a sustaining run spends its time (over the window it would move in 0-0.08); "trip" gives
# (soc - reference) / soc_band_halfwidth around the trip reference of reward.soc_ref=trip (which
# it needs): the deviation the equivalent-fuel reward's feedback prices.
soc_observation: window
soc_band_halfwidth: 0.05
# Add the cycle power of the step about to be taken (kW / (fc_max_kw + mc_max_kw)), computed
# from the trace as a navigation system would: the quantity the split is decided on.
observe_demand: false
# Add the shield's hold: the share of min_fc_time_on that a shield-started engine must still run.
observe_shield: false
# Add the share of the trip's distance still ahead (1 at the start, 0 at the end), computed from
# the cycle trace as a navigation system gives it (Cycle.cumulative_distance_m): on a trip
# longer than the electric range, how much battery may be spent now depends on how much trip is
# left. Off by default (the paper's state); conf/experiment/trip.yaml turns it on.
observe_trip: false
# Add the integral of the SOC's distance from the trip line over the share of the trip driven
# (J / soc_band_halfwidth, the sign of the SOC feature), which reward.soc_integral prices: with
# it the reward is a function of what the agent sees. Needs reward.soc_ref=trip. Off by default;
# conf/experiment/trip.yaml turns it on.
observe_soc_integral: false
# Drivability shield, applied to the agent's split before the step (hev_rl/sim/physics.py):
#   none  the paper's action as it is: a split that gives the engine too little falls behind
#   fill  the engine gives at least what the motor cannot (where FASTSim's control starts it)
#   hold  fill, and an engine the shield had to raise stays on for the vehicle's min_fc_time_on
#         at min(cycle power, max_fc_eff_kw) or more, about as FASTSim's control keeps a forced-on
#         engine (it also gives idle_fc_kw at low demand; the hold does not)
# The agent's share is applied unchanged wherever it keeps the trace. The reward still prices the
# shield's fuel, but a missed trace can no longer be traded for energy. none is the paper's set-up.
shield: hold
# The shield's look-ahead (s; 0 = off, needs shield fill or hold): the engine is kept at or above
# the least output from which its ramp limit (fc_max_kw / fc_sec_to_peak_pwr per second) still
# covers, at every sample in the next shield_ahead_s seconds of the trace, what the motor cannot
# (hev_rl.powersplit.actions.ramp_ahead_floor_kw). Read from the trace ahead, as a navigation
# system gives it: an engine left off until the motor runs short starts from 0 and the car falls
# behind, which the hold's 30 s at max_fc_eff_kw or more only partly prevents, at a cost in fuel.
shield_ahead_s: 0
# engine_kw map only: no engine power where the engine would give less than the least output at
# which it runs at this share of its peak efficiency or better (0 = off). The map caps the
# engine at the step's cycle power, so a step asking for a fraction of a kW gets it from the
# engine at 10-20 % efficiency whatever u asks (the Volt's 0.001-0.12 kW slivers on 4 x
# WLTP-C3 from full, 0.0009 kWh where DP burns none). Below half the peak efficiency an engine
# kWh costs 2 / fc_peak_eff of fuel, more than the equivalent-fuel reward's price of a battery
# kWh (experiment=trip: 0.86 / fc_peak_eff plus its feedback) anywhere near the SOC reference,
# so the deadband takes away only splits the reward itself rates worse than the battery.
engine_min_eff_share: 0.0
# Load-point shifting (engine_kw map only; false: the engine gives at most a_max x the road's
# demand, the paper's problem): the engine's u x fc_max_kw is its power in kW whatever the
# demand, up to its limit, the surplus charging the battery within the motor's and the battery's
# limits (hev_rl.sim.physics.ENGINE_KW). What every production hybrid does; without it an engine
# cannot charge the battery, and on steady highway driving no strategy sustains charge.
load_shifting: false
# The engine, once started, runs for at least this long (s; 0 = off), at min(cycle power,
# max_fc_eff_kw) or more while an action asks for it off: a drivability rule, as production
# controllers keep one (FASTSim 3's HEV controller, 5 s; CO2MPAS, 4 s). It binds every strategy
# that acts through the environment (the agent, A-ECMS); DP and ECMS solve without it.
min_engine_on_s: 0.0
# Add the engine's state: on (1) or off (0), and the time since it started (/ 30 s, at most 1).
# A start's cost depends on the engine's state a step before, which the paper's state does not
# show (engine output, observe_powertrain, tells on from off but not for how long).
observe_engine: false
