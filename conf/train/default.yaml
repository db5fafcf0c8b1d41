# The training loop (hev_rl/train.py).
episodes: 10
# Continue an interrupted or finished run: train.resume=DIR (its config is reused).
resume: null
# Evaluate the policy on the training cycle (metrics.csv, the learning curve) after every this
# many episodes, and after the last; the other episodes' rows leave the evaluation columns empty.
# One evaluation costs about 7 % of an episode (cProfile, experiment=cs); scripts/compare_peers.py
# scores every learner itself and sets this to the episode count.
eval_every_episodes: 1
# Checkpoints after these episodes, plus the last one (final.pt).
checkpoint_episodes: [1]
# Deliver (final.pt) the policy of the evaluated episode that scored least on the training cycle
# (scored_fuel_kwh, the last of equals; checkpoints/best.pt), not the last episode's: a choice
# on training data, which the evaluation after each episode already makes. false: the last.
keep_best: false
# With keep_best: choose among the evaluations that ended within this of their start SOC, where
# any did (charge sustaining; the SOC correction prices a far end linearly); null: among all.
keep_best_soc_tol: null
# Training episodes start at a SOC drawn uniformly within this of env.init_soc's start (clipped to
# the window), so that the policy meets the SOCs it must correct; evaluation starts at the start.
init_soc_spread: 0.0
# reward.soc_ref=trip only: each training episode's SOC line starts at a point drawn uniformly
# within this of the start SOC (clipped to the window), so that the policy meets SOCs above and
# below its line (from full, on the line, it never does); evaluation starts on the line.
trip_ref_spread: 0.0
torch_threads: 1          # small networks: one thread is fastest
progress: true
# For tests: behave as if Ctrl-C were pressed at this global step.
interrupt_at_step: null
# Cycle generator (the paper's section III-A): each training episode runs on a variant of the
# training cycle; evaluation always uses the cycle itself.
cycle_augment:
  enabled: false
  concat: []              # cycles appended in random order, e.g. [udds, hwfet]
  crop_min_fraction: 1.0  # < 1: a random window holding at least this share of the samples
  speed_noise_std_mps: 0.0  # Gaussian noise on moving samples (smoothed), clipped at 0
  noise_smoothing_s: 5
  speed_scale_max: 1.0    # > 1: the whole trace driven U(1, this) times faster
  time_scale_max: 1.0     # > 1: the trace played U(1, this) times faster in time (harder
                          # accelerations at the same speeds, a shorter episode)
  time_scale_share: 1.0   # the share of episodes that are compressed (the rest: as given)
  # Random trips: each episode drives, in place of the training cycle, a trip of between
  # trip_parts_min and trip_parts_max cycles drawn (with replacement) from these, in the drawn
  # order, e.g. trip_parts=[udds,hwfet,us06,wltp_c3]; [] is off. The other options apply on top.
  trip_parts: []
  trip_parts_min: 1
  trip_parts_max: 1
  # Real days: each episode drives one GPS day of this split of conf/real_split.yaml (train;
  # docs/real.md), drawn uniformly; null is off. Not with trip_parts.
  days: null
  # [min_s, max_s]: each episode a window from a standstill to a standstill of about
  # U(min_s, max_s) (a whole day of 7 h is one 25,000-step episode); null is off.
  stop_crop_s: null
# TensorBoard event files in <run folder>/tensorboard (hev_rl/tensorboard.py; needs the
# tensorboard extra): per-episode metrics, and every tensorboard_every updates the losses,
# TD-error size, Q mean, MC-dropout spread, PER's beta and the actions taken.
tensorboard: false
tensorboard_every: 100
