# hev-rl simulate: one run of a strategy over a drive cycle.
defaults:
  - vehicle: prius
  - cycle: wltp_c3
  - _self_

# rule: FASTSim's own rule-based control; a number in [0, 1+]: the engine's share of the
# cycle power at every step (0 = electric first, 1 = engine first), the motor covering the rest.
strategy: rule
# How a number is applied (as env.shield in conf/env/default.yaml): none (the split as it is;
# too little engine falls behind), fill (the engine covers what the motor cannot), hold (fill,
# and a shield-started engine stays on for the vehicle's min_fc_time_on).
shield: none
# Initial battery SOC; null is FASTSim's start (max_soc for PHEVs, charge-balanced for HEVs).
init_soc: null
# Run folder; null is outputs/simulate/<vehicle>__<cycle>__<strategy>__<time>.
run_dir: null
