# @package _global_
# Charge sustaining with the residual policy: the agent corrects causal adaptive ECMS's
# equivalence factor and each step's split is A-ECMS's argmin (env.policy=aecms_residual): the
# model is inside the policy at run time. `hev-rl train experiment=cs_residual vehicle=V seed=S`.
# Over experiment=cs. Every value below was measured on the Prius and the Sonata, seed 0, on
# WLTP-C3 and five generated variants of it (crops with speed noise, time-compressed crops):
# validation data, no benchmark cycle (docs/charge_sustaining.md, "What was tried to learn beyond one step").
defaults:
  - cs

experiment_name: cs_residual

env:
  policy: aecms_residual
  residual_s_range: 0.5

reward:
  # A-ECMS's own cost (its calibrated s0, k and kinetic share): at gamma 0 its argmax is A-ECMS,
  # the residual's u = 0.
  equivalence_factor: aecms
  # The critic fits what the split changes, not the price of the demand; priced at s0, the
  # baseline is a function of the cycle alone, so with gamma > 0 too it moves no ranking.
  electric_baseline: true
  electric_baseline_price: s0

agent:
  # A long horizon, so that the critic can price a correction's later cost (the SOC it leaves).
  gamma: 0.99
  n_step: 10
  # A pull of the correction toward 0 (A-ECMS itself) wherever the critic does not rank another
  # clearly higher: without it the corrections wandered over the whole range (mean |u| 0.4-0.6)
  # and cost 0.9 points of DP on the Prius's validation mean (97.6 against A-ECMS's 98.5); with
  # it (0.2-1.0 alike) the policy is A-ECMS to within +-0.2 points on every validation cycle.
  action_prior: 0.0
  action_prior_weight: 0.5
