"""scripts/ablate.py (issue 28): the ablation grid composes, its statistics are what they say,
and one variant trains, transfers and reports end to end."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hev_rl.config import compose
from hev_rl.sweep import check_job, expand

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "scripts" / "ablate.py"


@pytest.fixture(scope="module")
def ablate():
    spec = importlib.util.spec_from_file_location("ablate", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["ablate"] = module
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop("ablate", None)


def test_every_variant_file_is_in_the_script_and_the_script_in_conf(ablate):
    files = sorted(p.stem for p in (ROOT / "conf" / "ablation").glob("*.yaml"))
    assert sorted(ablate.VARIANTS) == files
    assert set(ablate.CLAIMS) == set(ablate.VARIANTS) - {"lead"}


def test_each_variant_changes_only_what_it_names_from_the_lead():
    lead = compose("train", ["experiment=cs", "+ablation=lead"])
    plain = compose("train", ["experiment=cs"])
    assert {**plain, "experiment_name": None} == {**lead, "experiment_name": None}

    def changed(variant: str) -> dict:
        cfg = compose("train", ["experiment=cs", f"+ablation={variant}"])
        diff = {}
        for group in ("agent", "train", "env", "reward"):
            for key, value in cfg[group].items():
                if value != lead[group][key]:
                    diff[f"{group}.{key}"] = value
        assert cfg.experiment_name == f"ablate_{variant}"
        return diff

    assert changed("uniform_replay") == {"agent.replay": {**lead.agent.replay, "type": "uniform"}}
    assert changed("no_dropout") == {"agent.critic_dropout": 0.0}  # the lead's input dropout is off
    assert changed("dropout_every_layer") == {"agent.critic_dropout_input": True}
    generator = changed("cycle_generator")
    assert list(generator) == ["train.cycle_augment"]
    augment = generator["train.cycle_augment"]
    assert augment.enabled and list(augment.concat) == ["wltp_c3"]
    assert augment.crop_min_fraction < 1 and augment.speed_noise_std_mps > 0


def test_the_grid_composes_and_passes_the_sweeps_checks(ablate):
    args, extra = ablate.parse(["--jobs", "2", "--out", "somewhere"])
    overrides = ablate.sweep_overrides(args, extra)
    assert "hydra/launcher=joblib" in overrides and "hydra.launcher.n_jobs=2" in overrides
    jobs = expand([o for o in overrides if not o.startswith("hydra")])
    assert len(jobs) == len(ablate.VARIANTS) * 5 * 3
    assert len({" ".join(job) for job in jobs}) == len(jobs)
    assert {o for job in jobs for o in job if o.startswith("vehicle=")} == {
        f"vehicle={v}" for v in ("prius", "volt", "cmax", "i3", "sonata")}
    # composing and checking is ~1 s a job: every variant once (the vehicles' own configs are
    # checked by every other training test)
    chosen = [job for job in jobs if "seed=0" in job and "vehicle=sonata" in job]
    assert len(chosen) == len(ablate.VARIANTS)
    names = set()
    for job in chosen:
        cfg = compose("train", job)
        check_job("train", cfg)
        names.add(cfg.experiment_name)
        assert cfg.env.init_soc == "cs" and cfg.cycle.name == "wltp_c3"
    assert names == {f"ablate_{v}" for v in ablate.VARIANTS}


def test_variants_must_start_with_the_lead(ablate):
    with pytest.raises(SystemExit):
        ablate.parse(["--variants", "uniform_replay,lead"])


def test_spearman_against_a_hand_computation(ablate):
    # ranks differ by 1 at two places: rho = 1 - 6 * 2 / (4 * 15) = 0.8
    assert ablate.spearman(np.array([1.0, 2, 3, 4]), np.array([10.0, 30, 20, 40])) == \
        pytest.approx(0.8)
    assert ablate.spearman(np.array([1.0, 2, 3]), np.array([3.0, 2, 1])) == pytest.approx(-1.0)
    assert np.isnan(ablate.spearman(np.array([1.0, 2]), np.array([2.0, 1])))
    assert np.isnan(ablate.spearman(np.array([1.0, 1, 1]), np.array([2.0, 1, 3])))


def test_verdict_reads_the_interval_and_the_claims_sign(ablate):
    assert ablate.verdict(-0.2, 0.3, -1) == "not shown"
    assert ablate.verdict(-0.5, -0.1, -1) == "supported"   # removing the part lost
    assert ablate.verdict(0.1, 0.5, -1) == "reversed"      # removing it gained
    assert ablate.verdict(0.1, 0.5, +1) == "supported"


def _synthetic(variant_offset: float) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Cells of a lead and one variant whose every share is the lead's + offset; curves whose
    fuel reaches the final within 1 % at episode 3 (lead) and 5 (variant)."""
    rng = np.random.default_rng(0)
    cells, curves = [], []
    for vehicle in ("a", "b"):
        for seed in range(3):
            lead = {c: 95 + rng.random() for c in ("udds", "us06")}
            for variant, offset, converged in (("lead", 0.0, 3), ("v", variant_offset, 5)):
                for cycle, share in lead.items():
                    cells.append({"variant": variant, "vehicle": vehicle, "seed": seed,
                                  "cycle": cycle, "scored": True, "rl_share_pct": share + offset,
                                  "aecms_share_pct": 99.0, "q_std": 1.0})
                cells.append({"variant": variant, "vehicle": vehicle, "seed": seed,
                              "cycle": "wltp_c3", "scored": False,
                              "rl_share_pct": 50.0 + 2 * offset,
                              "aecms_share_pct": 99.0, "q_std": 1.0})
                for episode in range(1, 7):
                    fuel = 1.0 + (0.05 if episode < converged else 0.005)
                    curves.append({"variant": variant, "vehicle": vehicle, "seed": seed,
                                   "episode": episode, "env_steps": 1800 * episode,
                                   "share_pct": 100 / fuel,
                                   "within_final": abs(fuel - 1.005) <= 0.01 * 1.005})
    return pd.DataFrame(cells), pd.DataFrame(curves)


def test_summary_pairs_runs_and_leaves_the_training_cycle_out(ablate):
    cells, curves = _synthetic(-0.7)
    table = ablate.summary(cells, curves, ["lead", "v"], reps=200).set_index("variant")
    scored = cells[cells.scored & (cells.variant == "lead")].rl_share_pct.mean()
    assert table.loc["lead", "mean_share_pct"] == pytest.approx(scored)   # wltp_c3's 50 left out
    # every run moves by -0.7 exactly: the paired difference and its whole interval are -0.7
    assert table.loc["v", "diff_vs_lead"] == pytest.approx(-0.7)
    assert table.loc["v", "diff_low"] == pytest.approx(-0.7)
    assert table.loc["v", "diff_high"] == pytest.approx(-0.7)
    assert table.loc["v", "train_diff_vs_lead"] == pytest.approx(-1.4)   # the training cycle's
    assert table.loc["lead", "episodes_to_1pct_median"] == 3
    assert table.loc["v", "episodes_diff_vs_lead"] == pytest.approx(2.0)
    assert table.loc["aecms (no training)", "mean_share_pct"] == pytest.approx(99.0)


@pytest.mark.slow  # 14 s: two trainings, DP and A-ECMS; .ci/run runs the slow tier too
def test_one_variant_trains_transfers_and_reports_end_to_end(ablate, tmp_path, quick_aecms):
    out, results = tmp_path / "ablate", tmp_path / "results"
    ablate.main(["--vehicles", "prius", "--seeds", "0", "--variants", "lead,uniform_replay",
                 "--cycles", "wltp_c3_extra_high", "--jobs", "1", "--out", str(out),
                 "--results", str(results), "--bootstrap-reps", "50", "cycle=wltp_c3_low",
                 "train.episodes=1", "agent.learning_starts=200"])
    cells = pd.read_csv(results / "ablate.csv")
    assert sorted(set(cells.variant)) == ["lead", "uniform_replay"]
    assert set(cells.cycle) == {"wltp_c3_low", "wltp_c3_extra_high"}
    assert list(cells[cells.scored].cycle.unique()) == ["wltp_c3_extra_high"]
    # every share is DP's fuel over the run's: at most 100 % (+ DP's stated grid error)
    assert (cells.rl_share_pct <= 100.1).all() and (cells.rl_share_pct > 50).all()
    assert (cells.q_std > 0).all()
    for job in ("0", "1"):
        frame = pd.read_csv(out / "sweep" / job / "transfer.csv")
        assert {"rl_final", "dp", "aecms", "rule"} <= set(frame.strategy)
    text = (results / "ablate.txt").read_text()
    assert "uniform_replay" in text and "Spearman" in text
    for figure in ("ablate_learning_curves.png", "ablate_share.png", "ablate_spread.png"):
        assert (results / figure).stat().st_size > 10_000
    assert (out / "sweep" / "report.md").is_file()
    # a second call reuses the finished sweep, and gives the same table
    ablate.main(["--vehicles", "prius", "--seeds", "0", "--variants", "lead,uniform_replay",
                 "--cycles", "wltp_c3_extra_high", "--jobs", "1", "--out", str(out),
                 "--results", str(results), "--bootstrap-reps", "50", "cycle=wltp_c3_low",
                 "train.episodes=1", "agent.learning_starts=200"])
    assert (results / "ablate.txt").read_text().splitlines()[3:] == text.splitlines()[3:]


def test_an_unknown_variant_is_one_line_and_writes_nothing(ablate, tmp_path, capsys):
    out = tmp_path / "ablate"
    status = ablate.cli(["--variants", "lead,nope", "--vehicles", "prius", "--seeds", "0",
                         "--out", str(out), "--results", str(tmp_path / "results")])
    err = capsys.readouterr().err
    assert status == 2
    assert err.startswith("error: ") and "allowed: " in err and "nope" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not out.exists() and not (tmp_path / "results").exists()
