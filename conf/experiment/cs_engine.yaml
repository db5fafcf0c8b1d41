# @package _global_
# Charge sustaining with the engine-timing policy: each step's split is causal adaptive ECMS's
# argmin (its calibrated s and hysteresis), and the agent biases it for or against running the
# engine (env.policy=aecms_engine): a one-step argmax cannot see that a start costs fuel now and
# saves battery later; a learner with a long horizon can. `hev-rl train experiment=cs_engine
# vehicle=V seed=S`. Over experiment=cs_residual (A-ECMS's reward, the electric baseline, the
# pull toward u = 0, i.e. A-ECMS itself).
defaults:
  - cs_residual

experiment_name: cs_engine

env:
  policy: aecms_engine
  # Measured on validation data (the 8 validation days, Prius Prime, Yaris and Sonata, seeds
  # 0-2, 30 episodes, RL minus A-ECMS on WLTP-C3, points of DP): 5 kJ +0.041, 10 kJ +0.175
  # [+0.100, +0.255], 20 kJ -0.088 (scripts/results/study_cs_generator.txt).
  residual_engine_kj: 10.0
  # Off: the same validation cells, a band of 0.01 ties A-ECMS's fuel (+0.010) and ends beyond
  # 0.02 of the start on 3 of 72 cells against 11 without; 0.02: +0.091, 9 cells.
  residual_soc_band: 0.0

agent:
  # The critic's horizon: gamma 0.9 with 5-step returns, not cs_residual's 0.99 with 10 (which
  # this preset had inherited, never measured on it). The 8 validation days, Prius Prime, Yaris
  # and Sonata, seeds 0-2, 30 episodes, RL minus A-ECMS calibrated on WLTP-C3, points of DP:
  # gamma 0.9 / 5-step +0.229 [+0.143, +0.331], cells ending beyond 0.02 of the start 4 of 72;
  # 0.99 / 10-step +0.175 [+0.100, +0.255], 11; 0.99 / 30-step +0.036 [-0.080, +0.155], 12
  # (scripts/results/study_cs_generator.txt). bench_cs then: RL minus A-ECMS -0.018 -> +0.091
  # [-0.024, +0.206], cells beyond 0.02 17 -> 25 (scripts/results/bench_cs_engine.txt).
  gamma: 0.9
  n_step: 5

train:
  # Chosen on validation data (the 8 validation days, Prius Prime and Yaris, seeds 0-2, RL
  # minus A-ECMS calibrated on WLTP-C3, points of DP): 10 episodes -0.018 [-0.164, +0.117],
  # 30 +0.160 [+0.058, +0.272], 50 -0.004 [-0.100, +0.087]; experiment=cs_real (which
  # inherits it) against its own A-ECMS: 10 +0.207, 30 +0.292 [+0.189, +0.400]. Neither the
  # cycle generator nor keeping the episode that scored best on WLTP-C3 helped
  # (scripts/study_cs_generator.py, scripts/results/study_cs_generator.txt). The benchmark
  # (scripts/results/bench_cs_engine.txt) then measured a training at 124-158 s of CPU.
  episodes: 30
  # Deliver the episode that scored least on WLTP-C3 (the training cycle), not the last. The
  # validation study's `_best` rows (the 8 validation days, Prius Prime, Yaris and Sonata, seeds
  # 0-2, 30 episodes, share of DP): with this critic best minus last +0.096 [+0.014, +0.178],
  # above in 44 of 72 cells (gamma09_best against A-ECMS +0.325 [+0.224, +0.442]); best minus
  # last at the other settings tried: gamma 0.99 / 10-step -0.058, 30-step +0.109, 5 kJ +0.049,
  # 20 kJ +0.155 (scripts/results/study_cs_generator.txt).
  keep_best: true
  # Among the episodes whose evaluation ended within 0.02 of the start, where any did: on the
  # same cells a tie with the best of all, -0.000 [-0.014, +0.013] (one run of 27 changes, the
  # Yaris's seed 2, whose best ended 0.059 low on WLTP-C3); kept for what a delivered policy
  # should be, balanced on its own training cycle. bench_cs then: RL minus A-ECMS +0.091
  # [-0.024, +0.206] -> +0.212 [+0.102, +0.325] (scripts/results/bench_cs_engine.txt).
  keep_best_soc_tol: 0.02
