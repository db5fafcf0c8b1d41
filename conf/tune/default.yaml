# Optuna study over the reward (hev_rl/tune.py). Each trial trains with `train.*` as configured.
study_name: reward
# null: an SQLite file study.db in the study folder. Several machines: a server URL, e.g.
# postgresql://user:password@host:5432/dbname (needs psycopg, installed with the dev extra).
storage: null
n_trials: 20              # trials added by this call
n_jobs: 1                 # worker processes on this machine, sharing the storage
n_startup_trials: 5       # random trials before TPE models the space
objective: energy         # energy: one objective with a trace-miss penalty; pareto: (energy, miss)
validation_cycles: [udds, hwfet, nedc, us06]
miss_tolerance_mps: 0.1   # free speed miss per validation cycle
miss_penalty_kwh_per_mps: 10.0
pruner:
  n_startup_trials: 5     # trials completed before the median pruner acts
  n_warmup_steps: 3       # episodes before a trial can be pruned
# A worker that stops sending heartbeats for grace_period_s has died: its trial is marked failed
# and retried (up to max_retry times) with the same coefficients.
heartbeat_interval_s: 30
grace_period_s: 90
max_retry: 2
space:                    # reward coefficients searched; the other reward keys keep their values
  a1: {low: 0.1, high: 10.0, log: true}
  # Falling behind the trace pays under the paper's a2 = 10 wherever the fuel to keep up costs
  # more than a2 per step (~1.5 x 60 kW); the range reaches far past that.
  a2: {low: 1.0, high: 1000.0, log: true}
  a3: {low: 0.0, high: 10.0}
  beta: {low: 0.0, high: 0.4}
