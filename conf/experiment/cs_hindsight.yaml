# @package _global_
# Charge sustaining, the residual policy on A-ECMS (as experiment=cs_residual) trained on a
# hindsight price: `hev-rl train experiment=cs_hindsight vehicle=V seed=S`. Each training
# episode's reward prices charge at the s0 that A-ECMS would take if it knew that episode's
# whole cycle (reward.hindsight_price); the policy sees only the cycle driven so far (its recent
# mean power and speed, env.observe_drive_history) and must estimate that price from it. With
# gamma 0 its best correction is the cycle's price shift. Episodes are generated variants of
# WLTP-C3 (crops, time compression, speed noise), so that prices differ between them.
defaults:
  - cs_residual

experiment_name: cs_hindsight

env:
  observe_drive_history: true
  drive_history_s: 600.0

reward:
  hindsight_price: true

agent:
  gamma: 0.0
  n_step: 1
  action_prior_weight: 0.0
  actor_inputs: [history_power, history_speed, history_weight]

train:
  episodes: 15
  eval_every_episodes: 5
  # Episodes of one or two of WLTP-C3's phases or the whole cycle (stop to stop: urban to
  # motorway driving, prices of charge that differ), half of them compressed in time up to 1.3 x,
  # with speed noise.
  cycle_augment:
    enabled: true
    trip_parts: [wltp_c3_low, wltp_c3_low_medium, wltp_c3_extra_high, wltp_c3]
    trip_parts_min: 1
    trip_parts_max: 2
    speed_noise_std_mps: 0.5
    noise_smoothing_s: 10
    time_scale_max: 1.3
    time_scale_share: 0.5
