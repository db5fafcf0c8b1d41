# hev-rl tune: Optuna (TPE) over the reward coefficients; each trial is an `hev-rl train` run.
defaults:
  - vehicle: prius
  - cycle: wltp_c3
  - env: default
  - reward: paper
  - agent: ddpg
  - train: default
  - tune: default
  - _self_

seed: 0
# Study folder, shared by every call on the study; null is outputs/tune/<tune.study_name>.
run_dir: null
