# hev-rl train: DDPG on one vehicle and one training cycle (the paper's set-up by default).
defaults:
  - vehicle: prius
  - cycle: wltp_c3
  - env: default
  - reward: paper
  - agent: ddpg
  - train: default
  - _self_

seed: 0
# Run folder; null is outputs/train/<vehicle>__<cycle>__s<seed>__<time>.
run_dir: null
