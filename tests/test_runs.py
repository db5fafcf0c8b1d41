"""Run folders and results written atomically get the permissions an ordinary write would."""

import os
import stat

import pytest

from hev_rl.runs import staged_dir, write_atomic


@pytest.fixture(params=[0o022, 0o077, 0o002])
def umask(request):
    previous = os.umask(request.param)
    yield request.param
    os.umask(previous)


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_an_atomic_write_has_the_mode_a_plain_write_has(tmp_path, umask):
    plain = tmp_path / "plain.csv"
    plain.write_text("a\n")
    atomic = tmp_path / "atomic.csv"
    write_atomic(atomic, "a\n")
    assert _mode(atomic) == _mode(plain) == 0o666 & ~umask
    write_atomic(atomic, b"b\n")  # a replaced file too
    assert _mode(atomic) == 0o666 & ~umask


def test_a_staged_run_folder_has_the_mode_a_plain_folder_has(tmp_path, umask):
    plain = tmp_path / "plain"
    plain.mkdir()
    final = tmp_path / "run"
    with staged_dir(final) as staging:
        (staging / "metrics.csv").write_text("x\n")
    assert _mode(final) == _mode(plain) == 0o777 & ~umask
