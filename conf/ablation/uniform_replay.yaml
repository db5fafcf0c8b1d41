# @package _global_
# The paper's first claim: prioritized replay gives faster convergence and a better policy.
# Here replay is uniform; nothing else changes.
experiment_name: ablate_uniform_replay
agent:
  replay:
    type: uniform
