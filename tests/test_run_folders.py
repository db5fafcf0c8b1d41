"""Run folders a command owns alone however many start together, and runs that tell whole from
damaged: a finished run whose metrics.csv was truncated, emptied or lost a row, or whose
config.yaml is gone, is refused by resume and transfer and listed by report, in one line each,
and nothing they write is built from it."""

from __future__ import annotations

import multiprocessing
import os
import shutil
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from hev_rl import runs
from hev_rl.cli import app
from hev_rl.config import compose
from hev_rl.errors import HevRlError
from hev_rl.train import train

runner = CliRunner()


# --- one folder per command ---------------------------------------------------------------------

def test_two_staged_runs_under_one_default_name_each_get_a_folder(tmp_path):
    """Both commands picked the same free name; the one that finishes second moves to -2."""
    final = tmp_path / "prius__hwfet__rule__20261222-101010"
    first, second = runs.StagedDir(final, unique=True), runs.StagedDir(final, unique=True)
    a, b = first.__enter__(), second.__enter__()  # both running at once
    (a / "metrics.json").write_text("1")
    (b / "metrics.json").write_text("2")
    first.__exit__(None, None, None)
    second.__exit__(None, None, None)
    assert first.final == final and second.final == final.with_name(final.name + "-2")
    assert (final / "metrics.json").read_text() == "1"
    assert (second.final / "metrics.json").read_text() == "2"
    assert sorted(p.name for p in tmp_path.iterdir()) == [final.name, final.name + "-2"]


def test_a_named_folder_another_command_filled_keeps_the_run_and_says_where(tmp_path):
    final = tmp_path / "mine"
    first, second = runs.StagedDir(final), runs.StagedDir(final)
    a, b = first.__enter__(), second.__enter__()
    (a / "x").write_text("first")
    (b / "x").write_text("second")
    first.__exit__(None, None, None)
    with pytest.raises(HevRlError, match="was filled by another command while this one ran; "
                                         "this run is kept in") as caught:
        second.__exit__(None, None, None)
    kept = Path(str(caught.value).rsplit(" ", 1)[1])
    assert (final / "x").read_text() == "first" and (kept / "x").read_text() == "second"


def test_a_default_name_taken_after_it_was_chosen_is_suffixed_once(tmp_path, monkeypatch):
    """The name is chosen while another run holds it and a third takes <name>-2 before this run
    claims: the run goes to <name>-3, not <name>-2-2 (the suffix counted from the base), by
    either way of claiming."""
    monkeypatch.setattr(runs, "OUTPUT_ROOT", tmp_path)
    monkeypatch.setattr(runs, "timestamp", lambda: "20261222-000000")
    for kind in ("train", "simulate"):
        base = tmp_path / kind / "prius__hwfet__20261222-000000"
        base.mkdir(parents=True)
        (base / "x").write_text("first")
        chosen = runs.default_run_dir(kind, "prius", "hwfet")  # chosen while base is taken
        taken = base.with_name(base.name + "-2")
        taken.mkdir()
        (taken / "x").write_text("second")
        if kind == "train":
            got = runs.claim_dir(chosen, unique=True)
        else:
            stage = runs.StagedDir(chosen, unique=True)
            with stage:
                pass
            got = stage.final
        assert got == base.with_name(base.name + "-3"), got
        assert sorted(p.name for p in (tmp_path / kind).iterdir()) == [
            base.name, base.name + "-2", base.name + "-3"]


def _claim(path: str, barrier, queue) -> None:
    barrier.wait()
    queue.put(str(runs.claim_dir(Path(path), unique=True)))


def test_processes_claiming_one_name_at_once_each_get_their_own(tmp_path):
    ctx = multiprocessing.get_context("fork")
    n = 6
    barrier, queue = ctx.Barrier(n), ctx.Queue()
    procs = [ctx.Process(target=_claim, args=(str(tmp_path / "run"), barrier, queue))
             for _ in range(n)]
    for proc in procs:
        proc.start()
    for proc in procs:
        proc.join(60)
    claimed = sorted(queue.get(timeout=5) for _ in range(n))
    assert len(set(claimed)) == n
    assert {Path(p).name for p in claimed} == {"run"} | {f"run-{k}" for k in range(2, n + 1)}


def test_a_run_dir_that_is_a_file_is_called_a_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    target = tmp_path / "notes.txt"
    target.write_text("keep me")
    out = runner.invoke(app, ["simulate", f"run_dir={target}"])
    assert out.exit_code == 2
    assert out.stderr.strip() == f"error: run_dir={target} is a file, not a folder; give a " \
                                 "folder to write the run into"
    assert target.read_text() == "keep me"


# --- whole or damaged -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def finished(tmp_path_factory, short_cycle):
    run = tmp_path_factory.mktemp("damage") / "run"
    train(compose("train", [f"cycle={short_cycle}", "train.episodes=2", "agent.learning_starts=50",
                            "agent.batch_size=32", "train.progress=false", f"run_dir={run}"]))
    return run


def _truncate(run: Path) -> None:
    data = (run / "metrics.csv").read_bytes()
    (run / "metrics.csv").write_bytes(data[: len(data) // 2])


def _empty(run: Path) -> None:
    (run / "metrics.csv").write_bytes(b"")


def _delete_a_row(run: Path) -> None:
    lines = (run / "metrics.csv").read_text().splitlines(keepends=True)
    (run / "metrics.csv").write_text("".join(lines[:-1]))


def _edit_a_value(run: Path) -> None:
    frame = pd.read_csv(run / "metrics.csv")
    frame.loc[1, "total_kwh"] = 0.0
    frame.to_csv(run / "metrics.csv", index=False)


def _lose_the_config(run: Path) -> None:
    (run / "config.yaml").unlink()


DAMAGES = {"truncated": (_truncate, "metrics.csv has"), "emptied": (_empty, "metrics.csv has 0"),
           "row deleted": (_delete_a_row, "metrics.csv has 1 data rows where"),
           "edited": (_edit_a_value, "metrics.csv has"),
           "config lost": (_lose_the_config, "config.yaml is missing")}


@pytest.mark.parametrize("damage", list(DAMAGES))
@pytest.mark.parametrize("legacy", [False, True], ids=["record", "before records"])
def test_resume_transfer_and_report_refuse_a_damaged_run(finished, tmp_path, damage, legacy,
                                                         monkeypatch):
    if legacy and damage == "edited":
        pytest.skip("a run saved before records holds no digest: only its row count is checked")
    monkeypatch.chdir(tmp_path)
    whole = tmp_path / "sweep" / "whole"
    run = tmp_path / "sweep" / "damaged"
    shutil.copytree(finished, whole)
    shutil.copytree(finished, run)
    if legacy:
        (run / runs.RECORD).unlink()
    damage_it, message = DAMAGES[damage]
    damage_it(run)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))

    for args in (["train", f"train.resume={run}"], ["transfer", "--run", str(run)]):
        out = runner.invoke(app, args)
        assert out.exit_code == 2, (args, out.output)
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), (args, out.stderr)
        assert message in lines[0] and ("damaged" in lines[0]), (args, lines[0])
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before

    out = runner.invoke(app, ["report", str(tmp_path / "sweep"), "bootstrap_reps=50"])
    assert out.exit_code == 0, out.output
    skipped = [ln for ln in out.stderr.splitlines() if ln.startswith("skipped")]
    assert len(skipped) == 1 and str(run) in skipped[0] and message in skipped[0], out.stderr
    table = pd.read_csv(tmp_path / "sweep" / "report.csv")
    assert set(table.n_runs) == {1}  # the whole run alone is in the means
    final = pd.read_csv(whole / "metrics.csv").iloc[-1]
    row = table[(table.metric == "total_kwh") & (table.strategy == "rl_final")]
    assert float(row["mean"].iloc[0]) == pytest.approx(final.total_kwh)
    assert "damaged" in (tmp_path / "sweep" / "report.md").read_text()


def test_a_whole_run_reads_as_whole_and_records_each_episode(finished, tmp_path):
    record = runs.check_record(finished, required=("config.yaml", "metrics.csv"))
    assert record["command"] == "train" and record["episodes"] == 2 and record["finished"]
    assert record["files"]["metrics.csv"]["rows"] == 2
    copy = tmp_path / "run"
    shutil.copytree(finished, copy)
    out = runner.invoke(app, ["transfer", "--run", str(copy), "--cycles", "hwfet"])
    assert out.exit_code == 0, out.output
    # transfer adds its table to the record, and a damaged table is then told too
    assert "transfer.csv" in runs.read_record(copy)["files"]
    (copy / "transfer.csv").write_text("cycle,strategy\n")
    with pytest.raises(HevRlError, match="transfer.csv has 0 data rows"):
        runs.check_record(copy)


def test_simulate_and_optimal_runs_are_recorded_and_report_lists_a_damaged_one(tmp_path,
                                                                               monkeypatch):
    monkeypatch.chdir(tmp_path)
    for args in (["simulate", "cycle=hwfet", "run_dir=out/sim"],
                 ["optimal", "cycle=hwfet", "method=ecms", "run_dir=out/ecms"]):
        out = runner.invoke(app, args)
        assert out.exit_code == 0, out.output
    assert runs.check_record(tmp_path / "out" / "sim")["command"] == "simulate"
    assert set(runs.read_record(tmp_path / "out" / "ecms")["files"]) == {
        "config.yaml", "metrics.json", "traces.csv"}
    (tmp_path / "out" / "ecms" / "metrics.json").write_text("{}")
    out = runner.invoke(app, ["report", "out"])
    assert out.exit_code == 0, out.output
    assert "skipped out/ecms: damaged: metrics.json has 2 bytes where the run wrote" in out.stderr


# --- the advice a missing checkpoint gets ---------------------------------------------------------

def test_transfer_on_a_run_without_checkpoints_does_not_advise_a_resume_that_fails(finished,
                                                                                   tmp_path):
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    for name in ("episode_1.pt", "final.pt"):
        (run / "checkpoints" / name).unlink()
    out = runner.invoke(app, ["transfer", "--run", str(run)])
    assert out.exit_code == 2 and f"train.resume={run}" in out.stderr  # last.pt: resumable
    shutil.rmtree(run / "checkpoints")
    out = runner.invoke(app, ["transfer", "--run", str(run)])
    assert out.exit_code == 2 and "train.resume" not in out.stderr, out.stderr
    assert "its policies are gone; train it again" in out.stderr
    resumed = runner.invoke(app, ["train", f"train.resume={run}"])
    assert resumed.exit_code == 2 and "no checkpoints/last.pt" in resumed.stderr


# --- what a run is made from, a run in use, a stale evaluation ------------------------------------

def _train_on_files(tmp_path: Path, short_cycle: Path, episodes: int = 1) -> tuple[Path, Path, Path]:
    """A training on a user's cycle CSV and vehicle file: (run, cycle file, vehicle file)."""
    from hev_rl.sim.vehicle import fastsim_resources

    cycle = tmp_path / "route.csv"
    shutil.copy(short_cycle, cycle)
    car = tmp_path / "car.csv"
    shutil.copy(fastsim_resources() / "vehdb" / "2016_TOYOTA_Prius_Two.csv", car)
    run = tmp_path / "run"
    out = runner.invoke(app, ["train", f"cycle={cycle}", f"vehicle={car}",
                              f"train.episodes={episodes}", "agent.learning_starts=50",
                              "agent.batch_size=32", "train.progress=false", f"run_dir={run}"])
    assert out.exit_code == 0, out.output
    return run, cycle, car


def test_a_run_whose_cycle_or_vehicle_file_changed_is_refused(short_cycle, tmp_path):
    """A run is made from the user's files: resumed or evaluated on other ones, it would mix two
    cars or two routes in one result. A file edited or gone since is said in one line."""
    run, cycle, car = _train_on_files(tmp_path, short_cycle)
    assert set(runs.read_record(run)["inputs"]) == {str(cycle.resolve()), str(car.resolve())}
    original = car.read_text()
    car.write_text(original.replace(",fc_max_kw,", ",fc_max_kw,1", 1))
    for args in (["train", f"train.resume={run}", "train.episodes=2"], ["transfer", "--run", str(run)]):
        out = runner.invoke(app, args)
        assert out.exit_code == 2, out.output
        assert f"was made from {car.resolve()}, which has changed since" in out.stderr
    car.write_text(original)
    lines = cycle.read_text().splitlines(keepends=True)
    cycle.write_text("".join(lines[:101]))  # the route half as long
    out = runner.invoke(app, ["transfer", "--run", str(run)])
    assert out.exit_code == 2 and f"{cycle.resolve()}, which has changed since" in out.stderr
    cycle.unlink()
    out = runner.invoke(app, ["train", f"train.resume={run}", "train.episodes=2"])
    assert out.exit_code == 2 and f"{cycle.resolve()}, which is gone: restore it" in out.stderr


def test_a_run_in_use_is_refused_by_a_second_command(finished, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    with runs.locked(run, "train"):
        for args in (["transfer", "--run", str(run)],
                     ["train", f"train.resume={run}", "train.episodes=3"]):
            out = runner.invoke(app, args)
            assert out.exit_code == 2, out.output
            assert out.stderr.strip() == (f"error: {run} is in use by another hev-rl command "
                                          f"(train, pid {os.getpid()}); wait for it to finish")
    out = runner.invoke(app, ["transfer", "--run", str(run), "--cycles", "hwfet"])
    assert out.exit_code == 0, out.output  # released with the holder


def test_a_resume_that_trains_on_sets_the_earlier_transfer_aside(finished, tmp_path):
    """transfer.csv evaluated the policy of then: after more episodes it is kept aside, not
    reported as the run's result."""
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    assert runner.invoke(app, ["transfer", "--run", str(run), "--cycles", "hwfet"]).exit_code == 0
    before = (run / "transfer.csv").read_text()
    out = runner.invoke(app, ["train", f"train.resume={run}", "train.episodes=3"])
    assert out.exit_code == 0, out.output
    assert not (run / "transfer.csv").exists()
    kept = list(run.glob("transfer_*.csv"))
    assert len(kept) == 1 and kept[0].read_text() == before
    assert f"note: {run}'s transfer.csv evaluated an earlier policy" in out.stderr
    report = runner.invoke(app, ["report", str(run), "bootstrap_reps=10"])
    assert report.exit_code == 0, report.output
    final = pd.read_csv(run / "metrics.csv").iloc[-1]
    table = pd.read_csv(run / "report.csv")
    row = table[(table.metric == "total_kwh") & (table.strategy == "rl_final")]
    assert float(row["mean"].iloc[0]) == pytest.approx(final.total_kwh)  # episode 3's, not 2's


def test_transfer_of_an_unfinished_run_says_what_is_missing(short_cycle, tmp_path):
    run = tmp_path / "run"
    out = runner.invoke(app, ["train", f"cycle={short_cycle}", "train.episodes=3",
                              "train.interrupt_at_step=300", "agent.learning_starts=50",
                              "agent.batch_size=32", "train.progress=false", f"run_dir={run}"])
    assert out.exit_code == 130, out.output
    out = runner.invoke(app, ["transfer", "--run", str(run), "--cycles", "hwfet"])
    assert out.exit_code == 0, out.output
    assert (f"note: no rl_final rows: the run is unfinished: resume it with hev-rl train "
            f"train.resume={run}") in out.stderr


def test_an_error_after_a_progress_bar_is_said_on_a_line_of_its_own(finished, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    data = (run / "checkpoints" / "episode_1.pt").read_bytes()  # found once the bar runs
    (run / "checkpoints" / "episode_1.pt").write_bytes(data[: len(data) // 2])
    out = runner.invoke(app, ["transfer", "--run", str(run), "--cycles", "hwfet"],
                        env={"HEV_RL_PROGRESS": "1"})
    assert out.exit_code == 2
    assert out.stderr.splitlines()[-1].startswith("error: checkpoint "), repr(out.stderr[-300:])
