# @package _global_
# The lead agent as its preset has it (scripts/ablate.py, docs/ablations.md): the reference every
# other variant of this group is paired with, seed for seed.
experiment_name: ablate_lead
