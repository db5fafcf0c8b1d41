# @package _global_
# The paper's third claim: the random cycle generator (noise, concatenation, crops) makes the
# strategy more general. Training data only: each episode is WLTP-C3 joined with itself in
# random order, cropped to a window of at least half of it (900-3600 s), with 0.5 m/s of speed
# noise smoothed over 5 s; evaluation runs on WLTP-C3 itself. No test cycle is concatenated.
experiment_name: ablate_cycle_generator
train:
  cycle_augment:
    enabled: true
    concat: [wltp_c3]
    crop_min_fraction: 0.5
    speed_noise_std_mps: 0.5
    noise_smoothing_s: 5
