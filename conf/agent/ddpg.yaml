# DDPG with prioritized replay and a Monte-Carlo-dropout critic (hev_rl/agent).
# Networks as in the paper: actor 2 x 100; critic 100-100-50 with dropout before each layer.
# agent=sac (conf/agent/sac.yaml) is soft actor-critic on the same settings.
algorithm: ddpg
actor_hidden: [100, 100]
critic_hidden: [100, 100, 50]
critic_dropout: 0.1
# Dropout on the critic's inputs (the paper: before every layer, the first too, so the action and
# the SOC are dropped at random); false: on the hidden layers' outputs only.
critic_dropout_input: true
# The target critic with MC dropout on, as the fitted critic learns (false: its mean estimate, so
# the two sides of the TD error are different estimators).
target_dropout: false
# Two critics, the TD target from the smaller target estimate (TD3's clipped double Q): the
# knob for a long-horizon critic (gamma > 0) whose estimate runs high; off in every preset.
twin_critics: false
# A number in [-1, 1], or null (off): the policy takes this action wherever the critic's mean
# estimate rates it above the actor's, in training and in evaluation (with env.action_map
# engine_kw, -1 is engine off: the one on/off decision the actor's gradient cannot cross).
switch_action: null
# The learner's update with subnormal floats flushed to zero (the CPU's FTZ/DAZ modes): Adam's
# moments of weights no longer trained stick at subnormals, which an x86 core computes slowly.
# 0.92-0.96 x the training time; the final weights equal to the bit on cs, trip and the paper's
# defaults, as measured (hev_rl/agent/subnormals.py, scripts/results/bench_subnormals.txt).
flush_subnormals: true
mc_samples: 20            # stochastic critic passes for the Q mean and spread at evaluation
gamma: 0.95               # short horizon: in this problem a bad split costs at once (fuel,
                          # or a speed miss when the battery is empty); measured more stable
# Steps per return in the critic's target (hev_rl/agent/nstep.py): R = sum of gamma^j r over n
# steps, then gamma^n Q' (fewer steps at a cycle's end). 1: one-step DDPG.
n_step: 1
tau: 0.005                # Polyak averaging of the target networks
actor_lr: 3.0e-4           # slower than the critic: the actor exploits critic errors less
critic_lr: 1.0e-3
batch_size: 128
buffer_size: 100000
learning_starts: 500      # steps of uniform random actions before learning starts
updates_per_step: 1
reward_scale: 0.01        # the critic learns scaled rewards; Q is reported in reward units
grad_clip: null           # max gradient norm, or null
# Tie-breaking prior: the actor loss adds weight * mean((u - prior)^2). Where the critic is
# indifferent (every u in the engine-off half of the deadband is the same action) it pulls the
# policy deep into engine-off, instead of leaving it at the edge where critic noise switches the
# engine on at a sliver of load (10-20 % efficiency). 0 is plain DDPG.
action_prior_weight: 0.05
action_prior: -1.0
noise:
  type: gaussian          # gaussian | ou (Ornstein-Uhlenbeck)
  sigma: 0.3              # wide enough that the critic sees what running the engine costs
  ou_theta: 0.15
  epsilon: 0.0            # probability of a uniform random action instead of actor + noise
replay:
  type: prioritized       # prioritized | uniform
  alpha: 0.6              # priority exponent
  beta0: 0.4              # importance-weight exponent at the start, annealed to 1
  eps: 1.0e-6             # added to |TD error|
