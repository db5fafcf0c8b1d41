# @package _global_
# A plug-in hybrid from full on trips longer than its electric range:
# `hev-rl train experiment=trip vehicle=V seed=S`. From full on one cycle the optimum is
# all-electric; on a long trip the rule drives electric until the battery is empty and then
# sustains, while the optimum (DP) spreads the charge over the trip and runs the engine where it
# is efficient. The agent sees how much trip is left and is rewarded on the equivalent fuel
# against a SOC line falling with the distance driven. Every value was chosen by measurement:
# scripts/trip_reward_ceiling.py (the reward's greedy ceiling) and scripts/bench_trips.py, logs
# in scripts/results/; design notes in docs/trips.md.
defaults:
  - override /reward: equivalent_fuel

experiment_name: trip

# The trip evaluated after training (and the one DP is measured on): WLTP-C3 four times in a
# row, 7200 s, 93.1 km, beyond the Prius Prime's, C-Max Energi's and Sonata's electric range.
cycle:
  repeat: 4

env:
  # FASTSim's start: full (max_soc) for a plug-in hybrid.
  init_soc: null
  # The SOC around the reward's trip reference: the deviation its feedback prices (the band
  # around the charge-sustaining target of experiment=cs would be off-scale for most of a trip).
  soc_observation: trip
  # The share of the trip still ahead, as a navigation system gives it.
  observe_trip: true
  # As experiment=cs: the step's cycle power, the ramps' state and the shield's hold.
  observe_demand: true
  observe_powertrain: true
  observe_shield: true
  # The engine's power, not its share of the demand: its efficiency is a function of its power.
  action_map: engine_kw

reward:
  soc_ref: trip
  # s0 and the feedback k set the reward's greedy ceiling (a policy that maximises each step's
  # reward), measured by scripts/trip_reward_ceiling.py against DP from full on 4 x WLTP-C3 and
  # on udds+hwfet+us06+hwfet+udds+nedc (scripts/results/trip_reward_ceiling.txt). A lower s0
  # than cs's 1 / fc_peak_eff: on a depleting trip the battery's charge is worth less than
  # the fuel that would restore it at peak efficiency. s0 = 0.84 / fc_peak_eff (Prius 2.1): with
  # k 5 the ceiling is within 1.024 x DP's fuel on all ten (vehicle, trip) cells and its end SOC
  # within 0.0014 of DP's; 0.88 burns fuel on the i3 (DP: all-electric), 0.96-1.0 ends 0.03-0.1
  # above DP's SOC, 0.80 loses 2.6 % on the Prius.
  equivalence_factor: auto
  equivalence_factor_scale: 0.84
  # Weaker than cs's 20: the line in distance is only a guide to where DP's SOC goes (k 10-20
  # hold the SOC nearer the line and lose 3-5 % of fuel on the Prius).
  soc_feedback: 5.0

agent:
  # As experiment=cs: the equivalent-fuel reward prices the battery's charge at each step, so a
  # one-step critic fits it best.
  gamma: 0.0
  critic_dropout_input: false
  action_prior_weight: 0.0
  # One WLTP-C3 of uniform actions before learning, so the critic sees engine-on everywhere.
  learning_starts: 1800
  noise:
    epsilon: 0.1

train:
  episodes: 8
  # Random trips of 3 to 5 WLTP-C3s (70-116 km), so that the policy meets trips of other
  # lengths than the one evaluated; none of udds, hwfet, us06, nedc (the mixed test trip).
  cycle_augment:
    trip_parts: [wltp_c3]
    trip_parts_min: 3
    trip_parts_max: 5
