# @package _global_
# Charge sustaining on real driving (issue 38, docs/real.md): experiment=cs_engine's problem
# (load-point shifting, 30 kJ a start) and agent (A-ECMS's split, the agent times the engine),
# trained on FASTSim's GPS days of the training split (conf/real_split.yaml) instead of WLTP-C3,
# with A-ECMS calibrated on training days too. `hev-rl train experiment=cs_real vehicle=V seed=S`.
defaults:
  - cs_engine
  - override /cycle: real

experiment_name: cs_real

# The critic is cs_engine's (gamma 0.9, 5-step returns since 2026-12-25; 0.99 and 10 before),
# measured for this preset on the validation days before it was adopted (rav4, yaris,
# prius_two, i3, volt, seeds 0-2; RL minus this preset's A-ECMS, points of DP): 0.99 / 10-step
# -0.026 [-0.135, +0.077], 0.9 / 5-step +0.121 [+0.036, +0.208]
# (scripts/results/bench_real_validation.txt).

# Evaluated after training on a validation day (0.84 h, 39 km); the test days are the bench's.
cycle:
  trace: cmap/4107032_1/2007-05-21

reward:
  # A-ECMS's calibration (and so the policy's split) on two training days of two vehicles, drawn
  # with seed 0 among the training days of at most 1 h until they held WLTP-C3's 1800 s (3035 s,
  # 39 km): its cost, ~1.7 x a calibration on WLTP-C3, grows with the fit cycle's length.
  aecms_fit_cycle: cmap/4109114_1/2007-05-19+cmap/4108468_1/2007-06-26
  # Its eight other calibration cycles drawn as this preset's episodes are (a training day, a
  # window from a stop to a stop), not crops of the two fit days. A-ECMS alone on the 8
  # validation days, 10 vehicles: scored fuel +0.09 % on the mean (-0.59 % C-MAX HEV to +0.46 %
  # Yaris), days ending beyond 0.02 of the start 0 of 80 against 10
  # (scripts/results/study_real_calibration_rule.txt).
  aecms_variants:
    days: ${train.cycle_augment.days}
    stop_crop_s: ${train.cycle_augment.stop_crop_s}
    crop_min_fraction: 1.0
  # Its kinetic shares over the whole range, 0-1 (conf/optimal.yaml's stop at 0.6, chosen on
  # WLTP-C3): a real day ends in a stop whose regeneration can bring back a large share of a
  # small battery's SOC (the RAV4's fit days: 0.06 of its 1.6 kWh in their last 2 min). A-ECMS
  # alone on the 8 validation days: scored fuel -0.24 % on the mean of the 10 vehicles (RAV4
  # -2.06 %, Volt -0.48, Yaris -0.32; Prius Two +0.44, i3 +0.03; five the same), days ending
  # beyond 0.02 of the start 3 of 80 (RAV4 1, Prius Two 2; at most 0.024) against 0
  # (scripts/results/study_real_calibration_rule.txt, docs/real.md).
  aecms_soc_ref_kinetic_grid: [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]

train:
  # Chosen on the validation days (Prius Prime, Yaris, Sonata, seeds 0-2, 72 cells; RL minus
  # this preset's A-ECMS, points of DP): 10 episodes +0.118 [+0.014, +0.232], 15 +0.161
  # [+0.058, +0.270], 20 +0.139 [+0.058, +0.221], 30 (cs_engine's, inherited until 2026-12-25)
  # +0.047 [-0.044, +0.137]; 15 minus 30 +0.114 [+0.020, +0.205]. Half the CPU of 30
  # (scripts/results/bench_real_validation.txt).
  episodes: 15
  # cs_engine delivers its best episode on WLTP-C3; this preset's evaluation after each episode
  # is on a validation day (cycle.trace), and keeping its best was not measured: the last.
  keep_best: false
  cycle_augment:
    enabled: true
    # each episode one training day, cut to a window from a stop to a stop of 20-40 min (a whole
    # day is up to 7 h, 25,000 steps)
    days: train
    stop_crop_s: [1200, 2400]
