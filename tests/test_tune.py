"""`hev-rl tune`: runs, resumed runs, concurrent workers, killed workers, failures, pruning.

Trials here train for one or two episodes of a 200-step cycle; what is tested is the study's
bookkeeping (no trial lost or duplicated, crashes recorded, dead workers' trials retried), not
the quality of the tuned reward (scripts/studies/compare_tuned_reward.py, at da6eb31, measured
that; the finding is in docs/results.md).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import optuna
import pandas as pd
import pytest

from hev_rl.config import compose
from hev_rl.tune import load_study, split_trials, tune

POSTGRES_URL = os.environ.get("HEV_RL_TEST_POSTGRES_URL")


def overrides(short_cycle: Path, run_dir: Path, *extra: str) -> list[str]:
    return [f"cycle={short_cycle}", "train.episodes=1", "agent.learning_starts=50",
            "agent.batch_size=32", "train.progress=false",
            f"tune.validation_cycles=[{short_cycle}]", f"run_dir={run_dir}",
            "tune.heartbeat_interval_s=1", "tune.grace_period_s=3", *extra]


def states(run_dir: Path, *extra: str, short_cycle: Path) -> list[optuna.trial.FrozenTrial]:
    return load_study(compose("tune", overrides(short_cycle, run_dir, *extra))).get_trials()


def cli(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hev_rl.cli", "tune", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow  # 50-90 s each: kept out of the 4-minute default run
def test_run_and_resumed_run_add_trials(short_cycle, tmp_path):
    run = tmp_path / "study"
    folder = tune(compose("tune", overrides(short_cycle, run, "tune.n_trials=2")))
    assert folder == run
    tune(compose("tune", overrides(short_cycle, run, "tune.n_trials=2")))
    trials = states(run, short_cycle=short_cycle)
    assert [t.number for t in trials] == [0, 1, 2, 3]
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
    frame = pd.read_csv(run / "trials.csv")
    assert frame.number.tolist() == [0, 1, 2, 3] and frame.value.notna().all()
    assert {"param_a1", "param_a2", "param_a3", "param_beta"} <= set(frame.columns)
    for name in ("best_reward.yaml", "optimisation_history.png"):
        assert (run / name).is_file()
    # the best coefficients as a reward config for `hev-rl train reward=<file>`
    best = min(trials, key=lambda t: t.value)
    cfg = compose("train", [f"reward={run / 'best_reward.yaml'}"])
    assert cfg.reward.a1 == pytest.approx(best.params["a1"])
    assert cfg.reward.beta == pytest.approx(best.params["beta"])
    assert all((run / "trials" / f"trial_{n:04d}" / "metrics.csv").is_file() for n in range(4))


@pytest.mark.slow  # 50-90 s each: kept out of the 4-minute default run
def test_workers_split_the_trials(short_cycle, tmp_path):
    assert split_trials(5, 2) == [3, 2] and split_trials(1, 3) == [1]
    run = tmp_path / "jobs"
    tune(compose("tune", overrides(short_cycle, run, "tune.n_trials=3", "tune.n_jobs=2")))
    trials = states(run, short_cycle=short_cycle)
    assert sorted(t.number for t in trials) == [0, 1, 2]
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)


def concurrent_processes(short_cycle: Path, run: Path, *extra: str) -> None:
    procs = [cli(*overrides(short_cycle, run, "tune.n_trials=2", *extra)) for _ in range(2)]
    for proc in procs:
        out, err = proc.communicate(timeout=1200)  # a guard against a hang only
        assert proc.returncode == 0, err
        assert out.strip().splitlines()[-1] == str(run)


@pytest.mark.slow  # 50-90 s each: kept out of the 4-minute default run
def test_two_concurrent_processes_share_one_study(short_cycle, tmp_path):
    run = tmp_path / "shared"
    concurrent_processes(short_cycle, run)
    trials = states(run, short_cycle=short_cycle)
    assert sorted(t.number for t in trials) == [0, 1, 2, 3]  # none lost, none duplicated
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)


@pytest.mark.skipif(not POSTGRES_URL and not os.environ.get("HEV_RL_REQUIRE_POSTGRES"),
                    reason="set HEV_RL_TEST_POSTGRES_URL (.ci/run starts a server)")
def test_two_concurrent_processes_on_postgresql(short_cycle, tmp_path):
    assert POSTGRES_URL, ".ci/postgres.sh could not start a PostgreSQL server"
    name = f"pg_{os.getpid()}_{int(time.time())}"
    extra = (f"tune.storage={POSTGRES_URL}", f"tune.study_name={name}")
    run = tmp_path / "pg"
    concurrent_processes(short_cycle, run, *extra)
    trials = states(run, *extra, short_cycle=short_cycle)
    assert sorted(t.number for t in trials) == [0, 1, 2, 3]
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)


def _training_trial(run: Path, short_cycle: Path, proc: subprocess.Popen):
    """The running trial once it trains: its coefficients drawn and its training run folder
    written (so its heartbeat has started). Waits on that state, not on a time: a busy machine
    only makes it later. None if the worker ended first."""
    while proc.poll() is None:
        time.sleep(0.2)
        if not (run / "study.db").exists():
            continue
        try:
            trials = states(run, short_cycle=short_cycle)
        except Exception:  # the study is being created
            continue
        for t in trials:
            folder = t.user_attrs.get("run_dir")
            if (t.state == optuna.trial.TrialState.RUNNING and len(t.params) == 4 and folder
                    and (Path(folder) / "config.yaml").is_file()):
                return t
    return None


@pytest.mark.slow  # 10-25 s: kept out of the 4-minute default run
def test_a_killed_worker_leaves_the_study_consistent(short_cycle, tmp_path):
    run = tmp_path / "killed"
    # a long trial (many episodes) so that it is surely running when the worker is killed; the
    # resumed call repeats the set-up (a study refuses trials scored on another)
    long = "train.episodes=60"
    proc = cli(*overrides(short_cycle, run, "tune.n_trials=1", long))
    killed = _training_trial(run, short_cycle, proc)
    assert killed is not None, "the worker ended before its trial trained: " + proc.communicate()[1]
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    # past the grace period (3 s) after the last heartbeat: the trial is stale. A sleep bounds
    # this from below, so a busy machine cannot make it too short.
    time.sleep(4)
    tune(compose("tune", overrides(short_cycle, run, "tune.n_trials=1", long)))
    trials = states(run, long, short_cycle=short_cycle)
    by_state = {s: [t for t in trials if t.state == s] for s in optuna.trial.TrialState}
    assert not by_state[optuna.trial.TrialState.RUNNING]
    failed = by_state[optuna.trial.TrialState.FAIL]
    assert [t.number for t in failed] == [killed.number] and failed[0].params
    retried = by_state[optuna.trial.TrialState.COMPLETE]
    assert len(retried) == 1 and retried[0].params == failed[0].params  # same coefficients


def test_score_on_a_hand_made_evaluation_and_monotone_in_the_miss():
    """energy: sum of total_kwh + penalty x sum of the misses beyond the tolerance; pareto:
    (sum of total_kwh, sum of misses). Values from the tune config, not restated here."""
    from types import SimpleNamespace

    from hev_rl.tune import score

    cfg = compose("tune", [])
    tolerance = float(cfg.tune.miss_tolerance_mps)
    penalty = float(cfg.tune.miss_penalty_kwh_per_mps)
    assert tolerance > 0 and penalty > 0

    def evaluations(*pairs):
        return {f"c{k}": SimpleNamespace(result=SimpleNamespace(total_kwh=e, max_speed_miss_mps=m))
                for k, (e, m) in enumerate(pairs)}

    misses = (0.5 * tolerance, tolerance + 0.3, tolerance + 1.2)
    got, miss = score(evaluations((1.25, misses[0]), (2.0, misses[1]), (0.5, misses[2])), cfg)
    assert got == pytest.approx(3.75 + penalty * 1.5) and miss == pytest.approx(sum(misses))
    # within the tolerance a miss is free; beyond it every extra m/s costs `penalty` kWh
    free = [score(evaluations((1.0, m)), cfg)[0] for m in np.linspace(0, tolerance, 5)]
    assert free == [1.0] * 5
    beyond = tolerance * np.array([1.1, 1.5, 2.0, 3.0, 10.0])
    values = [score(evaluations((1.0, m)), cfg)[0] for m in beyond]
    np.testing.assert_allclose(values, 1.0 + penalty * (beyond - tolerance), rtol=1e-12)
    assert np.all(np.diff(values) > 0)
    pareto = compose("tune", ["tune.objective=pareto"])
    assert score(evaluations((1.0, 5.0), (2.0, 0.5)), pareto) == pytest.approx((3.0, 5.5))


def test_ctrl_c_in_a_trial_stops_the_study(short_cycle, tmp_path, monkeypatch):
    """A real SIGINT landing in a trial's training (mid-update): the study stops there, the
    trial is recorded as failed, no further trial starts."""
    from hev_rl.agent.adam import Adam

    real_step, calls = Adam.step, {"n": 0}

    def step(self, grads):
        calls["n"] += 1
        real_step(self, grads)
        if calls["n"] == 41:  # update 21's critic step: before its actor step
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(Adam, "step", step)
    run = tmp_path / "stopped"
    with pytest.raises(KeyboardInterrupt):
        tune(compose("tune", overrides(short_cycle, run, "tune.n_trials=3")))
    assert [t.state for t in states(run, short_cycle=short_cycle)] == [
        optuna.trial.TrialState.FAIL]


@pytest.mark.slow  # 10-25 s: kept out of the 4-minute default run
def test_crashes_and_nan_scores_are_failed_trials(short_cycle, tmp_path, monkeypatch):
    import hev_rl.tune as tune_module

    calls = {"n": 0}
    real_score = tune_module.score

    def flaky_score(evaluations, cfg, *dp):
        calls["n"] += 1
        if calls["n"] == 1:
            raise RuntimeError("simulated crash")
        if calls["n"] == 2:
            return float("nan"), 0.0
        return real_score(evaluations, cfg, *dp)

    monkeypatch.setattr(tune_module, "score", flaky_score)
    run = tmp_path / "flaky"
    tune(compose("tune", overrides(short_cycle, run, "tune.n_trials=3")))
    got = [t.state for t in states(run, short_cycle=short_cycle)]
    assert got == [optuna.trial.TrialState.FAIL, optuna.trial.TrialState.FAIL,
                   optuna.trial.TrialState.COMPLETE]
    assert pd.read_csv(run / "trials.csv").state.tolist() == ["FAIL", "FAIL", "COMPLETE"]


@pytest.mark.slow  # 10-25 s: kept out of the 4-minute default run
def test_median_pruner_stops_hopeless_trials(short_cycle, tmp_path, monkeypatch):
    import hev_rl.tune as tune_module

    worse = iter(range(100))
    monkeypatch.setattr(tune_module, "score", lambda ev, cfg, *dp: (float(next(worse)), 0.0))
    run = tmp_path / "pruned"
    tune(compose("tune", overrides(short_cycle, run, "tune.n_trials=3", "train.episodes=3",
                                   "tune.pruner.n_startup_trials=1",
                                   "tune.pruner.n_warmup_steps=0")))
    trials = states(run, short_cycle=short_cycle)
    assert trials[0].state == optuna.trial.TrialState.COMPLETE
    pruned = [t for t in trials[1:] if t.state == optuna.trial.TrialState.PRUNED]
    assert pruned and all(t.user_attrs["episodes_done"] < 3 for t in pruned)


@pytest.mark.slow  # 10-25 s: kept out of the 4-minute default run
def test_pareto_objective(short_cycle, tmp_path):
    run = tmp_path / "pareto"
    tune(compose("tune", overrides(short_cycle, run, "tune.n_trials=2", "tune.objective=pareto")))
    frame = pd.read_csv(run / "trials.csv")
    assert {"energy_kwh", "miss_mps"} <= set(frame.columns) and frame.energy_kwh.notna().all()
    assert (run / "pareto_front.png").is_file()


@pytest.mark.parametrize(("args", "message"), [
    (["tune.objective=fast"], "tune.objective='fast': allowed auto, energy, pareto, vs_dp"),
    (["tune.n_trials=0"], "tune.n_trials=0: must be an integer >= 1"),
    (["tune.space.paper.a1.low=-1"], "tune.space.paper.a1: need 0 <= low < high"),
    (["tune.storage=postgresql://nobody:x@127.0.0.1:1/none"], "tune.storage=postgresql://"),
])
def test_bad_tune_input(args, message, tmp_path):
    from typer.testing import CliRunner

    from hev_rl.cli import app

    out = CliRunner().invoke(app, ["tune", *args, f"run_dir={tmp_path / 't'}"])
    assert out.exit_code == 2, out.output
    assert message in out.stderr and "Traceback" not in out.output
    assert len(out.stderr.strip().splitlines()) == 1


@pytest.mark.slow  # 50-90 s each: kept out of the 4-minute default run
def test_workers_draw_distinct_coefficients_and_reruns_the_same(short_cycle, tmp_path):
    """Seeded per trial number: two workers never draw the same start-up trial, and a rerun of
    the study draws what the first run drew."""
    draws = []
    for name in ("a", "b"):
        run = tmp_path / name
        tune(compose("tune", overrides(short_cycle, run, "tune.n_trials=4", "tune.n_jobs=2")))
        trials = sorted(states(run, short_cycle=short_cycle), key=lambda t: t.number)
        params = [tuple(sorted(t.params.items())) for t in trials]
        assert len(set(params)) == 4
        draws.append(params)
    assert draws[0] == draws[1]


def test_vs_dp_score_by_hand():
    """Mean % above DP's SOC-corrected fuel, plus the miss beyond the tolerance at its price."""
    from types import SimpleNamespace

    from hev_rl.tune import resolved_objective, score

    cfg = compose("tune", ["experiment=cs"])
    assert resolved_objective(cfg) == "vs_dp"
    assert resolved_objective(compose("tune", [])) == "energy"

    def ev(fuel_kwh, miss_mps):
        return SimpleNamespace(result=SimpleNamespace(soc_corrected_fuel_kwh=fuel_kwh,
                                                      max_speed_miss_mps=miss_mps, total_kwh=0.0))

    dp = {"udds": 2.0, "us06": 4.0}
    tol, price = cfg.tune.miss_tolerance_mps, cfg.tune.miss_penalty_pct_per_mps
    value, miss = score({"udds": ev(2.1, 0.0), "us06": ev(4.4, tol + 0.3)}, cfg, dp)
    assert value == pytest.approx((5.0 + 10.0) / 2 + price * 0.3)
    assert miss == pytest.approx(tol + 0.3)
    worse, _ = score({"udds": ev(2.1, 0.0), "us06": ev(4.4, tol + 0.6)}, cfg, dp)
    assert worse > value


def test_cs_study_searches_the_equivalent_fuel_coefficients(short_cycle, tmp_path):
    run = tmp_path / "study"
    cfg = compose("tune", ["experiment=cs", *overrides(short_cycle, run, "tune.n_trials=1")])
    tune(cfg)
    trials = pd.read_csv(run / "trials.csv")
    assert set(c for c in trials.columns if c.startswith("param_")) == {
        f"param_{k}" for k in cfg.tune.space.equivalent_fuel}
    assert trials.state.iloc[0] == "COMPLETE"
    # The value is % above DP: a policy can come close to the optimum but not beat it by much.
    assert trials.value.iloc[0] > -1.0


def test_a_study_refuses_a_call_of_another_set_up(tmp_path):
    """Trials scored on one vehicle, experiment or reward cannot be ranked with another's: a
    call that differs from the study's recorded set-up is refused before any trial; what a
    call may change (its trial count, workers, seed) is accepted."""
    from hev_rl.errors import HevRlError
    from hev_rl.tune import check_study_setup

    def check(*extra: str) -> None:
        cfg = compose("tune", [f"run_dir={tmp_path / 'study'}", *extra])
        check_study_setup(load_study(cfg), cfg)

    check()  # a new study records this set-up
    check("tune.n_trials=3", "tune.n_jobs=2", "seed=4", "train.progress=false")
    with pytest.raises(HevRlError, match=r"holds trials of another set-up \(vehicle\.[^:]*: "):
        check("vehicle=volt")
    with pytest.raises(HevRlError, match="experiment_name: 'default' there, 'cs' here"):
        check("experiment=cs")
    with pytest.raises(HevRlError, match=r"train\.episodes: 10 there, 3 here"):
        check("train.episodes=3")
    check("tune.study_name=other", f"run_dir={tmp_path / 'other'}", "vehicle=volt")  # its own


def test_a_study_recorded_before_agent_algorithm_existed_takes_ddpg_and_refuses_sac(tmp_path):
    """A set-up recorded before agent.algorithm was a key (every such study trained DDPG) is
    continued by a DDPG call and refused to a SAC one."""
    import json

    from hev_rl.errors import HevRlError
    from hev_rl.tune import SETUP_ATTR, check_study_setup, study_setup

    cfg = compose("tune", [f"run_dir={tmp_path / 'study'}"])
    study = load_study(cfg)
    old = {k: v for k, v in study_setup(cfg).items() if k != "agent.algorithm"}
    study.set_user_attr(SETUP_ATTR, json.dumps(old, sort_keys=True, default=str))
    check_study_setup(study, cfg)
    sac = compose("tune", [f"run_dir={tmp_path / 'study'}", "agent=sac"])
    with pytest.raises(HevRlError, match="agent.algorithm: 'ddpg' there, 'sac' here"):
        check_study_setup(study, sac)


def test_the_studys_figures_print_no_optuna_warning(tmp_path, recwarn):
    """With few trials Optuna's importance evaluator warns that every importance is equal (a
    UserWarning that printed with its file path after each `hev-rl tune`); write_outputs keeps
    it quiet and still writes the figures."""
    import warnings

    from hev_rl.tune import write_outputs

    warnings.simplefilter("always")
    cfg = compose("tune", [f"run_dir={tmp_path / 'study'}"])
    study = load_study(cfg)
    distributions = {name: optuna.distributions.FloatDistribution(0.1, 10.0)
                     for name in ("a1", "a2", "a3", "beta")}
    for k, value in enumerate((12.0, 12.0, 12.0)):  # a tie, as a short study often has
        study.add_trial(optuna.trial.create_trial(
            params={"a1": 1.0 + k, "a2": 2.0, "a3": 0.5 + k, "beta": 0.2},
            distributions=distributions, value=value))
    (tmp_path / "study").mkdir(exist_ok=True)
    write_outputs(cfg)
    assert [str(w.message) for w in recwarn if issubclass(w.category, UserWarning)] == []
    assert (tmp_path / "study" / "best_reward.yaml").is_file()
