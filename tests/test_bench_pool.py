"""scripts/_bench.py's worker pool: a benchmark killed by a signal it does not handle (as `pkill
-f compare_peers` does) takes its workers with it. A plain ProcessPoolExecutor's worker runs the
cell it holds to its end (two did, for 14 and 11 min of CPU, beside the next grid)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parent.parent / "scripts"

# The benchmark: a pool of one worker holding a 120 s cell, which writes its pid first.
PARENT = """
import multiprocessing, sys, time
sys.path.insert(0, sys.argv[1])
from _bench import worker_pool

def cell(path, notes_sigterm):
    import os, signal, time
    if notes_sigterm:  # as training does: SIGTERM noted, the step finished, a checkpoint written
        signal.signal(signal.SIGTERM, lambda signum, frame: None)
    with open(path + ".tmp", "w") as f:
        f.write(str(os.getpid()))
    os.replace(path + ".tmp", path)
    time.sleep(120)

if __name__ == "__main__":
    pool = worker_pool(1, multiprocessing.get_context(sys.argv[3]))
    pool.submit(cell, sys.argv[2], sys.argv[4] == "1")
    time.sleep(120)
"""


def _running(pid: int) -> bool:
    """Alive and not a zombie (an orphan's zombie may wait for a PID 1 that never reaps)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
@pytest.mark.parametrize("context", ["spawn", "fork"])
@pytest.mark.parametrize("notes_sigterm", [False, True])
def test_workers_end_when_the_benchmark_is_killed(context, notes_sigterm, tmp_path):
    """Also a worker whose cell handles SIGTERM, as a training does (it stops after the step and
    checkpoints): asked for SIGTERM at its parent's death, such a worker went on to the cells
    already queued for it (two bench_cs trainings ran on after the benchmark was killed)."""
    pid_file, script = tmp_path / "worker.pid", tmp_path / "benchmark.py"
    script.write_text(PARENT)  # a file, not -c: a spawned worker imports its __main__ by path
    parent = subprocess.Popen([sys.executable, str(script), str(SCRIPTS), str(pid_file), context,
                               "1" if notes_sigterm else "0"])
    worker = None
    try:
        deadline = time.monotonic() + 60
        while not pid_file.is_file():
            assert parent.poll() is None, "the benchmark ended before its worker started"
            assert time.monotonic() < deadline, "the worker never started"
            time.sleep(0.05)
        worker = int(pid_file.read_text())
        assert _running(worker)
        parent.send_signal(signal.SIGTERM)  # not handled: no executor shutdown runs
        parent.wait(timeout=60)
        deadline = time.monotonic() + 60  # the worker's own cell would hold it for 120 s
        while _running(worker) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _running(worker), "the worker outlived the benchmark"
    finally:
        if parent.poll() is None:
            parent.kill()
        if worker is not None and _running(worker):
            os.kill(worker, signal.SIGKILL)


def _kept_references():
    sys.path.insert(0, str(SCRIPTS))
    from _bench import kept_references

    return kept_references


def test_references_kept_as_each_vehicle_ends(tmp_path):
    """A benchmark cut short keeps the references it finished: refs.csv holds the earlier calls'
    rows and every vehicle whose future ended, even when a later one fails."""
    import threading
    from concurrent.futures import Future

    import pandas as pd

    refs_path = tmp_path / "refs.csv"
    done = pd.DataFrame([{"vehicle": "prius", "cycle": "udds", "fuel_kwh": 1.0}])
    finished, failing = Future(), Future()
    finished.set_result([{"vehicle": "yaris", "cycle": "udds", "fuel_kwh": 2.0}])

    def fail_once_written():  # the second vehicle fails after the first one's rows are on disk
        # (or after 120 s, so that a helper which writes only at the end fails the test, not
        # hangs it)
        for _ in range(12000):
            if refs_path.exists():
                break
            threading.Event().wait(0.01)
        failing.set_exception(RuntimeError("DP ran out of memory"))

    threading.Thread(target=fail_once_written, daemon=True).start()
    with pytest.raises(RuntimeError, match="out of memory"):
        _kept_references()(refs_path, done, [finished, failing])
    kept = pd.read_csv(refs_path)
    assert list(zip(kept.vehicle, kept.fuel_kwh, strict=True)) == [("prius", 1.0), ("yaris", 2.0)]
    assert not list(tmp_path.glob(".refs.csv.*"))  # written whole (temporary file, then rename)


def test_references_all_kept(tmp_path):
    from concurrent.futures import Future

    import pandas as pd

    futures = []
    for vehicle in ("volt", "i3"):
        futures.append(Future())
        futures[-1].set_result([{"vehicle": vehicle, "cycle": c, "fuel_kwh": len(c)}
                                for c in ("udds", "us06x")])
    empty = pd.DataFrame(columns=["vehicle", "cycle"])
    refs = _kept_references()(tmp_path / "refs.csv", empty, futures)
    on_disk = pd.read_csv(tmp_path / "refs.csv")
    assert sorted(zip(refs.vehicle, refs.cycle, strict=True)) == sorted(
        zip(on_disk.vehicle, on_disk.cycle, strict=True))
    assert len(on_disk) == 4 and set(on_disk.vehicle) == {"volt", "i3"}
