# hev-rl optimal: the best power split on the same loop, by dynamic programming or ECMS.
# The action is the agent's: engine power / cycle power in [0, env.a_max] (ACTION mode), so the
# optimum bounds what the agent can reach. Only env.a_max and env.cs_soc_margin are read here
# (another env setting is refused: hev_rl.benchmarks.ENV_READ).
defaults:
  - vehicle: prius
  - cycle: wltp_c3
  - env: default
  - _self_

# dp: backward induction over a SOC grid (the global optimum, to grid accuracy);
# ecms: equivalent-consumption minimisation, fuel power + s x battery power at each step.
method: dp
# null: charge depleting from FASTSim's start (max_soc for PHEVs); the cost is the reward's
# energy, fuel + battery output. A number, or "cs" (min_soc + env.cs_soc_margin): charge
# sustaining; the cost is fuel only and the run must end within cs_soc_tol of its start.
init_soc: null
# Run folder; null is outputs/optimal/<vehicle>__<cycle>__<method>-<cd|cs>__<time>.
run_dir: null

grid:
  # SOC grid of the DP, spread uniformly over the SOC band the run can reach (below). Refining
  # to 8000 points or 161 actions changes no result by more than 0.5 %
  # (scripts/studies/dp_grid_convergence.py, at da6eb31: git show da6eb31:<path>).
  soc_points: 2000
  # Actions 0, a_max / (n - 1), ..., a_max, for DP and ECMS alike.
  action_points: 41
  # The band: the SOC range of an all-electric and an all-engine run from the start, widened on
  # each side by this fraction of the vehicle's SOC window and clipped to the window.
  soc_band_margin: 0.02
  # The backward pass relaxes the engine's and motor's ramps (a lower bound). Where the forward
  # run then costs more than refine_gap above that estimate (long trips: every engine start
  # ramps), refining passes follow: a backward pass taking the last forward run's engine and
  # motor power as the state the grid does not carry, and a forward pass on it. They go on
  # while each run is the cheapest yet, at most backward_passes in all, and the cheapest run
  # is kept (scripts/dp_passes.py, scripts/results/dp_passes.txt: on WLTP-C3, the training
  # cycle, ten vehicles with starts free and at 30 kJ).
  backward_passes: 4
  refine_gap: 0.002

# A start's fuel-equivalent cost, kJ, charged to DP and ECMS per engine start (0: starts free,
# FASTSim's problem); with it, or with env.load_shifting, the DP's state holds the engine's (on,
# off) beside the SOC. The charge-sustaining benchmarks score the same price (scored_fuel_kwh):
# conf/experiment/cs.yaml's value and its source.
start_cost_kj: 0.0

# Charge sustaining: |final SOC - initial SOC| <= cs_soc_tol (DP terminal cost, ECMS bisection).
cs_soc_tol: 0.001
# Where no run can end within cs_soc_tol (the DP's own cannot), the DP's band widens to this, the
# benchmarks' |end SOC - start| check, and within it the end SOC is priced as the SOC
# correction prices it: the optimum of the SOC-corrected fuel there (the i3 REx on US06, whose
# range extender cannot sustain it: DP ended -0.0147, held by a steep penalty, and A-ECMS,
# ending -0.02, scored 0.28 % below it).
cs_fallback_tol: 0.02

penalty:
  # Cost of falling behind the trace, per m/s of speed miss: far above any step's energy, so the
  # trace is held wherever some action can hold it.
  speed_miss_kj_per_mps: 1.0e5
  # DP terminal cost outside the CS tolerance, kJ per kJ of battery energy: above the fuel that
  # a kJ of charge can replace (about 3 to 6 kJ), so that ending outside never pays.
  terminal_kj_per_kj: 20.0

forward:
  # DP's forward pass: each candidate action is also charged the speed-miss price for what the
  # next lookahead_steps steps would miss from its state with the engine asked for all the cycle
  # power. The backward pass relaxes the engine's ramp (fc_max_kw / fc_sec_to_peak_pwr per s),
  # so its cost-to-go cannot see a battery run down to min_soc while the engine is off at
  # speed; the engine then needs up to fc_sec_to_peak_pwr seconds (6 s for the five paper
  # vehicles) to take the load. 0: no lookahead (the forward pass as it was before trips).
  lookahead_steps: 6

ecms:
  # Bisection bracket for the equivalence factor s (kW fuel per kW battery output).
  s_low: 0.0
  s_high: 10.0
  bisection_steps: 40
  # Charge sustaining: s at a step is s + soc_feedback x (initial SOC - SOC) / SOC window
  # (adaptive ECMS). FASTSim's efficiency tables are step functions, so with a constant s a
  # whole engine-power bin changes side at once and the final SOC jumps over the target
  # (Prius on WLTP: from 0.29 to 0.32 as s goes from 2.48 to 2.49); the feedback smooths that.
  soc_feedback: 5.0
  # Where starts cost (start_cost_kj > 0): the Hamiltonian charges a step that starts the engine
  # start_weight x the start's price. Chosen on WLTP-C3 (training data), Prius from its CS
  # start, 30 kJ a start: weight 1 -> 85.8 % of DP's scored fuel (12 starts: the engine kept off
  # where a start would pay, the SOC's balance then bought dearer), 0.1 -> 97.2 % (49), 0 -> 95.0
  # % (76). The scored fuel counts the whole cost at any weight.
  start_weight: 0.1

aecms:
  # Causal adaptive ECMS (method=aecms, hev_rl/controllers/aecms.py): each step the candidate of
  # least fuel + s x battery power, s = s0 + k (SOC_ref - SOC) / window, in the environment of
  # the preset (experiment=cs, or experiment=trip from full). Calibrated per vehicle on
  # training data only, for its own best there: every k and kinetic share of the grids, s0
  # fitted by each rule of hev_rl.controllers.aecms.FIT_RULES, the least SOC-corrected fuel among
  # the runs ending within soc_tolerance of the target.
  fit_cycle: wltp_c3
  candidates: 41            # engine off and 40 engine powers up to fc_max_kw
  soc_feedback_grid: [2.0, 5.0, 10.0, 20.0, 40.0]
  soc_ref_kinetic_grid: [0.0, 0.2, 0.4, 0.6]
  # The calibration's cycles besides fit_cycle: crops of it by the cycle generator
  # (train.cycle_augment's keys), drawn from this seed. On fit_cycle alone the best k was 1-2
  # (no feedback: 99.96 % of DP there, 91 % on UDDS, the SOC 0.05 off).
  variants:
    count: 8
    seed: 0
    crop_min_fraction: 0.3
  soc_tolerance: 0.02       # as the benchmarks' |end SOC - start| check
  # Where no setting ends within soc_tolerance on every calibration cycle (a small battery whose
  # SOC at a stop swings with the regeneration before it), the tolerance is this x the least
  # worst miss any setting reaches, and the least fuel within it is kept.
  soc_tolerance_widening: 1.25
  # Where starts cost (the preset's reward.start_cost_kj), a production controller's hysteresis:
  # the Hamiltonian charges a candidate that starts the engine start_weight x the start's price,
  # one that stops it while the road asks for power stop_weight x it. k and the kinetic share are
  # chosen at the preset's weights (reward.start_weight, stop_weight), then every pair of the
  # grids with s0 refitted, the pair of least scored fuel on the calibration cycles kept. A
  # one-step Hamiltonian charged the whole price (weight 1) starts the engine only where one
  # step of battery power costs more than a start: ECMS (s bisected on the cycle) fell to
  # 85.8 % of DP on WLTP-C3 (Prius; 12 starts against DP's 28), 97.2 % at weight 0.1 (49), 95.0 %
  # at 0 (76) (docs/hybrids.md, "Starts").
  start_weight_grid: [0.0, 0.05, 0.1, 0.2, 0.3, 0.5]
  stop_weight_grid: [0.0, 0.1, 0.3]
  # s0: a coarse grid over [s0_low, s0_high], then for each fit rule a fine one between the two
  # coarse points where its SOC crosses its goal
  s0_low: 1.5
  s0_high: 6.0
  s0_coarse_points: 16
  # Where a rule's SOC does not cross its goal within [s0_low, s0_high] (above it already at
  # s0_low, or below it still at s0_high), the coarse grid is extended once on that side to this
  # bound, for the settings that need it: the Yaris Hybrid on real training days needed s0 < 1.5
  s0_extended: [0.5, 12.0]
  s0_fine_points: 12
  trip:
    fit_trip: wltp_c3*4     # experiment=trip's training and evaluation trip
    scale_grid: [0.8, 0.84, 0.86, 0.88, 0.92, 1.0]   # s0 = scale / fc_peak_eff
    soc_feedback_grid: [2.0, 4.0, 8.0]
