# @package _global_
# The paper's second claim: MC dropout in the critic improves generalisation. Here the critic has
# no dropout at all (its MC spread is then 0).
experiment_name: ablate_no_dropout
agent:
  critic_dropout: 0.0
  critic_dropout_input: false
