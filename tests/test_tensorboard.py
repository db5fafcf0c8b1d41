"""TensorBoard event files from `train.tensorboard=true`, read back with TensorBoard's own reader;
and the optuna-dashboard served over a tuning study's storage."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pandas as pd
import pytest

from hev_rl.config import compose
from hev_rl.train import train

pytest.importorskip("tensorboard", reason="the tensorboard extra (in dev)")

# The scalars docs/experiments.md names (README, "Experiments at scale").
EPISODE_TAGS = {"episode/total_kwh", "episode/fuel_kwh", "episode/ess_kwh", "episode/final_soc",
                "episode/max_speed_miss_mps", "episode/soc_corrected_fuel_kwh",
                "episode/train_return", "episode/eval_return", "episode/q_mean", "episode/q_std"}
UPDATE_TAGS = {"update/critic_loss", "update/actor_loss", "update/td_error_abs", "update/q_mean",
               "update/q_mc_std", "update/per_beta"}


def test_event_files_hold_the_named_scalars_and_change_no_result(cycle_head, tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    cycle = cycle_head(tmp_path, "udds", 61, "udds60")
    quick = [f"cycle={cycle}", "agent.learning_starts=10", "agent.batch_size=8",
             "train.progress=false", "train.episodes=2"]
    logged = train(compose("train", [*quick, "train.tensorboard=true",
                                     "train.tensorboard_every=25", f"run_dir={tmp_path / 'tb'}"]))
    plain = train(compose("train", [*quick, f"run_dir={tmp_path / 'plain'}"]))
    metrics = pd.read_csv(logged / "metrics.csv")
    # logging draws from no generator that training uses: same results to the bit
    pd.testing.assert_frame_equal(metrics.drop(columns="wall_s"),
                                  pd.read_csv(plain / "metrics.csv").drop(columns="wall_s"),
                                  check_exact=True)
    assert not (plain / "tensorboard").exists()

    events = EventAccumulator(str(logged / "tensorboard"), size_guidance={"scalars": 0})
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert EPISODE_TAGS | UPDATE_TAGS <= tags
    energy = events.Scalars("episode/total_kwh")
    assert [e.step for e in energy] == [1, 2]
    assert [e.value for e in energy] == pytest.approx(metrics.total_kwh.tolist(), rel=1e-6)
    updates = int(metrics.updates.iloc[-1])
    losses = events.Scalars("update/critic_loss")
    assert [e.step for e in losses] == list(range(25, updates + 1, 25))
    beta = [e.value for e in events.Scalars("update/per_beta")]
    assert beta == sorted(beta) and 0.4 <= beta[0] and beta[-1] <= 1.0  # annealed toward 1
    assert "update/action_u" in events.Tags()["histograms"]


def test_optuna_dashboard_serves_the_study(tmp_path):
    """The study folder's notes name the dashboard command; its WSGI app serves the study."""
    optuna = pytest.importorskip("optuna")
    optuna_dashboard = pytest.importorskip("optuna_dashboard", reason="the dashboard extra")
    from wsgiref.util import setup_testing_defaults

    from hev_rl.tune import load_study, run_folder, storage_url, write_outputs

    cfg = compose("tune", [f"run_dir={tmp_path / 'study'}", "tune.study_name=board"])
    run_folder(cfg).mkdir(parents=True)
    study = load_study(cfg)
    space = {"a1": optuna.distributions.FloatDistribution(0.1, 10.0, log=True)}
    for a1, value in ((1.5, 30.0), (0.5, 20.0)):
        study.add_trial(optuna.trial.create_trial(params={"a1": a1}, distributions=space,
                                                  value=value))
    write_outputs(cfg)
    notes = (run_folder(cfg) / "dashboard.txt").read_text()
    assert f"optuna-dashboard {storage_url(cfg)}" in notes

    app = optuna_dashboard.wsgi(storage_url(cfg))

    def get(path: str) -> tuple[str, bytes]:
        environ = {"PATH_INFO": path, "REQUEST_METHOD": "GET", "wsgi.input": io.BytesIO()}
        setup_testing_defaults(environ)
        status: list[str] = []
        body = b"".join(app(environ, lambda s, headers, exc=None: status.append(s)))
        return status[0], body

    status, page = get("/dashboard")
    assert status.startswith("200") and b"<html" in page.lower()
    status, body = get("/api/studies")
    assert status.startswith("200")
    studies = json.loads(body)["study_summaries"]
    assert [s["study_name"] for s in studies] == ["board"]
    status, body = get(f"/api/studies/{studies[0]['study_id']}")
    assert status.startswith("200")
    assert sorted(float(t["params"][0]["param_external_value"])
                  for t in json.loads(body)["trials"]) == [
        0.5, 1.5]
    assert Path(storage_url(cfg)[len("sqlite:///"):]).is_file()
