# @package _global_
# The paper's placement: dropout before every critic layer, the inputs (SOC, action) included,
# against the lead's dropout on the hidden layers only.
experiment_name: ablate_dropout_every_layer
agent:
  critic_dropout_input: true
