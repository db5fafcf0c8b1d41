"""Bad input, every command: one line `error: ...`, exit status 2, no traceback, nothing written.

Each case is what a new user might type; the message must name the key and what it takes.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from hev_rl.cli import app
from hev_rl.config import check_types, compose, to_yaml
from hev_rl.errors import HevRlError

runner = CliRunner()


def assert_refused(args: list[str], message: str, cwd: Path) -> None:
    before = sorted(p.relative_to(cwd) for p in cwd.rglob("*"))
    out = runner.invoke(app, args)
    assert out.exit_code == 2, out.output
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), out.stderr
    assert message in lines[0]
    assert "Traceback" not in out.output
    assert sorted(p.relative_to(cwd) for p in cwd.rglob("*")) == before  # nothing written


@pytest.mark.parametrize(("args", "message"), [
    # a value of the wrong type, for any key: checked against the key's default
    (["train", "seed=abc"], "seed='abc': must be an integer (default: 0)"),
    (["train", "seed=1.5"], "seed=1.5: must be an integer (default: 0)"),
    (["train", "train.progress=yes"], "train.progress='yes': allowed true, false (default: true)"),
    (["train", "agent.gamma=abc"], "agent.gamma='abc': must be a number (default: 0.95)"),
    (["train", "agent.actor_hidden=5"], "agent.actor_hidden=5: must be a list"),
    (["train", "agent.actor_hidden=[abc]"], "agent.actor_hidden[0]='abc': must be an integer"),
    (["train", "train.checkpoint_episodes=5"], "train.checkpoint_episodes=5: must be a list"),
    (["train", "experiment=cs", "agent.gamma=x"], "agent.gamma='x': must be a number (default: 0.0)"),
    (["tune", "tune.space.paper.a1.low=abc"], "tune.space.paper.a1.low='abc': must be a number"),
    (["tune", "tune.n_trials=abc"], "tune.n_trials='abc': must be an integer (default: 20)"),
    (["optimal", "grid.soc_points=1.5"], "grid.soc_points=1.5: must be an integer"),
    (["simulate", "init_soc=abc"], "init_soc='abc' is not a number"),
    # values of the right type out of range, or names that do not exist
    (["train", "train.torch_threads=0"], "train.torch_threads=0: must be a positive integer"),
    (["train", "agent.grad_clip=-1"], "agent.grad_clip=-1: must be a number > 0"),
    (["train", "env.speed_scale_mps=0"], "env.speed_scale_mps=0: must be > 0"),
    (["train", "agent.noise.type=foo"], "agent.noise.type='foo': allowed gaussian, ou"),
    (["train", "env.shield=foo"], "env.shield='foo': allowed none, fill, hold"),
    (["train", "experiment=trip", "reward.soc_integral=-1"],
     "reward.soc_integral=-1: must be a finite number >= 0"),
    (["train", "reward=equivalent_fuel", "reward.soc_integral=5"],
     "reward.soc_integral=5: integrates the SOC's distance from the trip line, needs "
     "reward.soc_ref=trip"),
    (["train", "experiment=cs", "env.observe_soc_integral=true"],
     "env.observe_soc_integral=true is the integral of the SOC's distance from the trip line"),
    (["simulate", "cycle=trip", "cycle.parts=[wltp_c3_low]", "cycle.crop_s=[5,2]"], "cycle.crop_s"),
    (["train", "reward=equivalent_fuel", "reward.electric_baseline=true"],
     "reward.electric_baseline=true needs agent.gamma=0 (not 0.95)"),
    (["train", "experiment=nope"], "Could not find 'experiment/nope'; allowed: cs"),
    (["tune", "tune.validation_cycles=[nope]"], "unknown cycle 'nope'"),
    (["tune", "tune.objective=foo"], "tune.objective='foo': allowed auto, energy, pareto, vs_dp"),
    (["optimal", "method=foo"], "method='foo'; allowed: dp, ecms"),
])
def test_bad_values_every_command(args, message, tmp_path):
    assert_refused(args, message, tmp_path)


@pytest.mark.parametrize(("args", "message"), [
    # numbers that must be non-negative or in a range
    (["train", "seed=-1"], "seed=-1: must be an integer from 0 to 2**63 - 1"),
    (["train", "env.cs_soc_margin=-0.1"], "env.cs_soc_margin=-0.1: must be a SOC share in [0, 1)"),
    (["train", "experiment=cs_engine", "env.residual_soc_band=1.5"],
     "env.residual_soc_band=1.5: must be a SOC distance in [0, 1) (0 = off)"),
    (["train", "env.residual_soc_band=0.01"],
     "env.residual_soc_band=0.01: applies to env.policy=aecms_engine (not direct); set it to 0"),
    (["train", "reward.soc_ref=2"], "reward.soc_ref=2: a SOC must lie in [0, 1]"),
    (["train", "experiment=cs_engine", "reward.aecms_variants=3"],
     "reward.aecms_variants=3: must be a mapping of aecms.variants or train.cycle_augment keys"),
    (["train", "experiment=cs_engine", "reward.aecms_soc_ref_kinetic_grid=[0.5,1.5]"],
     "reward.aecms_soc_ref_kinetic_grid=[0.5, 1.5]: must be a non-empty list of shares of the "
     "kinetic energy in [0, 1], or null"),
    (["train", "agent.mc_samples=1"], "agent.mc_samples=1: must be an integer >= 2"),
    (["train", "agent.action_prior=5"], "agent.action_prior=5: must be an action in [-1, 1]"),
    (["train", "agent.noise.ou_theta=-1"], "agent.noise.ou_theta=-1: must be a number >= 0"),
    (["train", "train.interrupt_at_step=-1"], "train.interrupt_at_step=-1: must be null or a"),
    # a setting of an option that is off is still checked
    (["train", "train.cycle_augment.crop_min_fraction=0"],
     "train.cycle_augment.crop_min_fraction=0.0: must be in (0, 1]"),
    (["train", "train.cycle_augment.noise_smoothing_s=-1"],
     "train.cycle_augment.noise_smoothing_s=-1: must be a whole number of seconds >= 1"),
    (["optimal", "cs_soc_tol=1"], "cs_soc_tol=1: a SOC share, must be below 1"),
    (["optimal", "env.cs_soc_margin=5"], "env.cs_soc_margin=5: a SOC share, must be below 1"),
    # env settings the benchmarks do not read are refused, not ignored
    (["optimal", "env.init_soc=cs"], "env.init_soc=cs is not read by hev-rl optimal, which "
                                     "reads only env.a_max, env.cs_soc_margin and "
                                     "env.load_shifting: the start is the command's own "
                                     "init_soc"),
    (["optimal", "env.shield=fill"], "env.shield=fill is not read by hev-rl optimal"),
    # a launcher that is not installed names the extra that brings them
    (["train", "-m", "hydra/launcher=nope", "seed=0,1"],
     "Could not find 'hydra/launcher/nope'; allowed: basic"),
    (["train", "-m", "hydra/launcher=nope", "seed=0,1"], "need: pip install -e '.[sweep]'"),
    (["tune", "tune.heartbeat_interval_s=0"], "tune.heartbeat_interval_s=0: must be a whole"),
    (["tune", "tune.grace_period_s=10"], "tune.grace_period_s=10: must be a whole number of "
                                         "seconds above tune.heartbeat_interval_s (30)"),
    (["tune", "tune.pruner.n_warmup_steps=-1"], "tune.pruner.n_warmup_steps=-1: must be an"),
    (["tune", "tune.miss_penalty_kwh_per_mps=-1"], "tune.miss_penalty_kwh_per_mps=-1: must be"),
    (["report", ".", "seed=-1"], "seed=-1: must be an integer from 0 to 2**63 - 1"),
    # lists that must not be empty
    (["train", "agent.actor_hidden=[]"], "agent.actor_hidden=[]: must be a non-empty list"),
    (["train", "agent.critic_hidden=[0]"], "agent.critic_hidden=[0]: must be a non-empty list"),
    (["transfer", "--cycles", ","], "--cycles ',' names no cycle"),
    (["transfer", "--cycles", " , "], "--cycles ' , ' names no cycle"),
    (["tune", "tune.validation_cycles=[]"], "tune.validation_cycles is empty"),
    (["tune", "tune.study_name=''"], "tune.study_name is empty"),
    # paths and storage URLs
    (["tune", "tune.storage=sqlite:////proc/nope/study.db"],
     "tune.storage=sqlite:////proc/nope/study.db: its folder /proc/nope cannot be created"),
    (["tune", "tune.storage=sqlite://"], "an SQLite storage needs a file"),
    (["tune", "tune.storage=foo://bar"], "database 'foo'; allowed sqlite, postgresql, mysql"),
    (["tune", "tune.storage=notaurl"], "tune.storage='notaurl' is not a database URL"),
    (["tune", "tune.storage=postgresql://u:p@127.0.0.1:1/db"], "cannot open it"),
    (["simulate", "vehicle=nope.csv"], "nope.csv: no such file"),
    (["train", "train.resume=/nonexistent/run"], "train.resume=/nonexistent/run: no config.yaml"),
    (["report", "/nonexistent/dir"], "/nonexistent/dir is not a folder"),
])
def test_the_rest_of_the_class(args, message, tmp_path):
    """The three a new user hit (a negative seed, an empty --cycles, an SQLite file where no
    folder can be made) and the rest of their class: numbers out of range, empty lists, paths
    and storage URLs, each one line before anything is written."""
    assert_refused(args, message, tmp_path)


@pytest.mark.parametrize("command", ["train", "simulate", "optimal", "tune"])
def test_run_dir_that_cannot_be_created(command, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    assert_refused([command, f"run_dir={blocker / 'run'}", "train.progress=false"][:2],
                   f"run_dir={blocker / 'run'} cannot be created: {blocker} is not a folder",
                   tmp_path)
    # a file system where nothing can be made (the kernel's /proc)
    assert_refused([command, "run_dir=/proc/hev-rl-test/run"],
                   "run_dir=/proc/hev-rl-test/run cannot be created", tmp_path)


def training_folder(tmp_path: Path, name: str) -> Path:
    """A run folder as `hev-rl train` leaves it when it stops before its first checkpoint."""
    run = tmp_path / name
    run.mkdir()
    cfg = compose("train", [f"run_dir={run}"])
    (run / "config.yaml").write_text(to_yaml(cfg))
    return run


def test_transfer_of_a_run_without_checkpoints(tmp_path):
    run = training_folder(tmp_path, "unfinished")
    assert_refused(["transfer", "--run", str(run), "--cycles", "udds"],
                   f"{run} has no checkpoints (episode_1.pt, final.pt under checkpoints/, or "
                   "last.pt to resume from): its policies are gone; train it again", tmp_path)


def test_transfer_and_resume_of_broken_or_foreign_folders(tmp_path):
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "config.yaml").write_text("vehicle: [\n")
    assert_refused(["transfer", "--run", str(broken)], "config.yaml is not a readable config",
                   tmp_path)
    simulated = tmp_path / "simulated"
    simulated.mkdir()
    (simulated / "config.yaml").write_text(to_yaml(compose("simulate", [])))
    assert_refused(["transfer", "--run", str(simulated)],
                   "is not a training run (its config.yaml has no env, reward, agent)", tmp_path)
    assert_refused(["train", f"train.resume={simulated}"], "no checkpoints/last.pt", tmp_path)
    run = training_folder(tmp_path, "damaged")
    (run / "checkpoints").mkdir()
    (run / "metrics.csv").write_text("episode\n1\n")
    (run / "checkpoints" / "final.pt").write_bytes(b"\x00not a checkpoint")
    assert_refused(["transfer", "--run", str(run), "--cycles", "udds"],
                   "final.pt is corrupt or not an hev-rl checkpoint", tmp_path)


def test_type_check_against_defaults():
    defaults = {"seed": 0, "lr": 1e-3, "flag": True, "sizes": [100], "name": "x", "opt": None,
                "group": {"n": 1}}
    check_types({"seed": 3, "lr": 1, "flag": False, "sizes": [], "name": 5, "opt": "cs",
                 "group": {"n": 2, "extra": "kept for the code that reads it"}}, defaults)
    for bad, message in [({"seed": True}, "seed=True: must be an integer"),
                         ({"lr": "fast"}, "lr='fast': must be a number"),
                         ({"flag": 1}, "flag=1: allowed true, false"),
                         ({"sizes": [1, 2.5]}, "sizes[1]=2.5: must be an integer"),
                         ({"group": {"n": "two"}}, "group.n='two': must be an integer")]:
        with pytest.raises(HevRlError, match=message.replace("[", r"\[").replace("]", r"\]")):
            check_types(bad, defaults)


def _cycle_csv(folder: Path, grade: float = 0.0, top_speed: float = 10.0) -> Path:
    path = folder / "route.csv"
    path.write_text("time_s,speed_mps,grade\n0,0,0\n1,5,0\n"
                    f"2,{top_speed},{grade}\n3,8,0\n4,0,0\n")
    return path


@pytest.mark.parametrize(("grade", "speed", "message"), [
    (0.3, 10, None),  # 30 %: steep, and possible
    (-0.35, 10, None),
    (0.4, 10, "route.csv, line 4: grade=0.4 is outside [-0.35, 0.35]; grade is rise over run "
              "(0.05 is a 5 % climb, 0.35 about the steepest public roads)"),
    (30, 10, "grade=30.0 is outside [-0.35, 0.35]; grade is rise over run (0.05 is a 5 % climb, "
             "0.35 about the steepest public roads); the column looks like percent: divide it "
             "by 100"),
    (0, 130, "route.csv, line 4: speed_mps=130.0 is above 100 m/s (360 km/h); speeds are in m/s; "
             "the column looks like km/h: divide it by 3.6"),
])
def test_a_cycle_files_grade_and_speed_are_range_checked_with_their_units(grade, speed, message,
                                                                          tmp_path):
    path = _cycle_csv(tmp_path, grade, speed)
    if message is None:
        out = runner.invoke(app, ["simulate", f"cycle={path}", "--json"])
        assert out.exit_code == 0, out.output
        return
    assert_refused(["simulate", f"cycle={path}"], message, tmp_path)


def test_a_cycle_built_in_python_is_checked_as_a_file_is():
    import numpy as np

    from hev_rl.sim.cycle import Cycle

    with pytest.raises(HevRlError, match="cycle hill, sample 1: grade=3.0 is outside"):
        Cycle("hill", np.arange(3.0), np.array([0.0, 1.0, 0.0]), np.array([0.0, 3.0, 0.0]))
    with pytest.raises(HevRlError, match="have 3, 2 and 3 samples"):
        Cycle("short", np.arange(3.0), np.zeros(2), np.zeros(3))


@pytest.mark.parametrize(("content", "suffix", "message"), [
    ("a: 1\n", ".yaml", "is not a FASTSim vehicle file: its one entry is not a FASTSim 2 "
                         "vehicle parameter"),
    ("a: 1\nb: 2\n", ".yaml", "none of its 2 entries is a FASTSim 2 vehicle parameter"),
    ("", ".yaml", "is empty: give a mapping of FASTSim 2 vehicle parameters"),
    ("", ".csv", "is empty: a FASTSim vehicle CSV starts with ',Param Name,Param Value,...'"),
    ("\n\n", ".csv", "is empty"),
    ("fc_max_kw: 90\n", ".yaml", "no value for "),
])
def test_a_file_that_is_no_vehicle_is_called_so_in_a_short_line(content, suffix, message,
                                                                 tmp_path):
    path = tmp_path / f"car{suffix}"
    path.write_text(content)
    assert_refused(["simulate", f"vehicle={path}"], message, tmp_path)
    out = runner.invoke(app, ["simulate", f"vehicle={path}"])
    assert len(out.stderr) < 400, out.stderr  # not a list of 50 parameters
    if "no value for" in message:
        assert "more (FASTSim 2 names, as in" in out.stderr


def test_an_env_setting_is_named_as_the_user_wrote_it(tmp_path):
    assert_refused(["train", "env.init_soc=1.2"], "env.init_soc=1.2 is outside 2017 Prius "
                   "Prime's SOC range: allowed 0.25 to 0.9 (a fraction of the battery's "
                   "capacity), or cs", tmp_path)


@pytest.mark.parametrize(("content", "message"), [
    # a time column in ms, a gap in the record while moving: minutes of driving in one step
    ("time_s,speed_mps\n0,0\n1000,1\n2000,2\n3000,0\n",
     "route.csv, line 3: time_s jumps 1000 s (from 0) while the vehicle moves; steps are in "
     "seconds, at most 60 s unless it stands still; the column looks like milliseconds: divide "
     "it by 1000"),
    ("time_s,speed_mps\n0,0\n1,2\n2,3\n1000000,3\n1000001,0\n",
     "route.csv, line 5: time_s jumps 999998 s (from 2) while the vehicle moves"),
    # blank lines are skipped and still counted
    ("time_s,speed_mps\n0,0\n1,1\n\n\n2,abc\n", "route.csv, line 6: speed_mps='abc' is not a number"),
    ("time_s;speed_mps\n0;0\n1;1\n", "the file looks separated by semicolons or tabs: use commas"),
    ("Time_s,Speed_mps\n0,0\n1,1\n", "column names are case-sensitive"),
])
def test_a_cycle_files_time_steps_and_layout_get_the_line_and_the_hint(content, message,
                                                                       tmp_path):
    path = tmp_path / "route.csv"
    path.write_text(content)
    assert_refused(["simulate", f"cycle={path}"], message, tmp_path)


def test_a_long_stop_is_no_gap(tmp_path):
    path = tmp_path / "stop.csv"
    path.write_text("time_s,speed_mps\n0,0\n1,2\n2,0\n900,0\n901,2\n902,0\n")
    out = runner.invoke(app, ["simulate", f"cycle={path}", "--json"])
    assert out.exit_code == 0, out.output


@pytest.mark.parametrize(("args", "message"), [
    (["simulate", "strategy=nan"], "strategy=nan: not a finite number"),
    (["simulate", "strategy=inf"], "strategy=inf: not a finite number"),
    (["simulate", "cycle=fastsim"], "cycle=fastsim needs cycle.file=NAME"),
    (["simulate", "+foo=1"], "'+foo=1': a leading + adds a key that no command reads"),
    (["train", "train.episode=1"], "unknown config key 'train.episode' (did you mean "
                                   "train.episodes"),
    (["simulate", "vehicle.foo=1"], "unknown vehicle parameter 'foo'; the 56 parameters are"),
])
def test_messages_say_what_the_user_typed_and_what_to_do(args, message, tmp_path):
    assert_refused(args, message, tmp_path)
    out = runner.invoke(app, args)
    assert len(out.stderr) < 300, out.stderr


def test_a_path_with_spaces_brackets_or_equals_signs_can_be_given(tmp_path):
    source = tmp_path / "base.csv"
    source.write_text("time_s,speed_mps\n0,0\n1,2\n2,3\n3,0\n")
    for name in ("my route (v2).csv", "route=1.csv"):
        path = tmp_path / name
        path.write_text(source.read_text())
        for given in (str(path), f"'{path}'"):
            out = runner.invoke(app, ["simulate", f"cycle={given}", "--json"])
            assert out.exit_code == 0, (given, out.output)
            assert path.stem in out.stdout
