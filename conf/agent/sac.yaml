# Soft actor-critic (hev_rl/agent/sac.py) on ddpg.yaml's networks, critics, replay and n-step
# returns: a stochastic (tanh-Gaussian) actor that climbs Q averaged over its own draws plus an
# entropy bonus, twin critics. `hev-rl train experiment=cs_engine agent=sac`. The experiment's
# agent settings (gamma, n_step, the action prior) apply to it as to DDPG; agent.noise.sigma
# and type do not (SAC explores with its own draws), agent.noise.epsilon does, and
# agent.switch_action is DDPG's alone (experiment=trip sets it: add agent.switch_action=null). Measured on the
# validation days with experiment=cs_engine and cs_real: it ties DDPG (-0.05 to +0.06 points of
# DP) in about 2 x its time (scripts/results/bench_real_validation_sac.txt), so no preset uses it.
defaults:
  - ddpg
  - _self_

algorithm: sac
# SAC's clipped double Q: the target and the actor take the smaller of the two critics.
twin_critics: true
sac:
  # The entropy coefficient at the start, in reward units (the critics learn reward x
  # reward_scale, and their coefficient is this x reward_scale): 1, as Stable-Baselines3 starts
  # on the same environment's reward (docs/peers.md).
  init_alpha: 1.0
  autotune: true          # alpha tuned toward target_entropy; false: fixed at init_alpha
  alpha_lr: 3.0e-4
  # -1 nat per action dimension (the usual -dim(u)): a Gaussian's entropy at a standard
  # deviation of 0.09 (about that in u near u = 0, where tanh is linear).
  target_entropy: -1.0
  log_std_min: -20.0
  log_std_max: 2.0
