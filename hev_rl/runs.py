"""Run folders and crash-safe writes.

Every file hev-rl writes goes to a temporary name first and is renamed into place, so a crash or
Ctrl-C never leaves a half-written file, and a file that existed is only ever replaced whole.
A new run folder is filled under a hidden staging name and renamed when complete.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from hev_rl.errors import HevRlError

OUTPUT_ROOT = Path("outputs")


def timestamp() -> str:
    return dt.datetime.now().strftime("%Y%m%d-%H%M%S")


def default_run_dir(kind: str, *parts: str) -> Path:
    """outputs/<kind>/<part>__<part>__<time>, made unique if that name is taken."""
    name = "__".join([*parts, timestamp()])
    path = OUTPUT_ROOT / kind / name
    suffix = 1
    while path.exists():
        suffix += 1
        path = OUTPUT_ROOT / kind / f"{name}-{suffix}"
    return path


def check_new_run_dir(path: Path, key: str = "run_dir") -> Path:
    """A run folder that may be created: absent, or an empty folder, in a place we can write."""
    path = Path(path)
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise HevRlError(
            f"{key}={path} already exists and is not empty; choose another folder or remove it"
        )
    check_creatable(path, key)
    return path


def check_creatable(path: Path, key: str = "run_dir") -> None:
    """Refuse a folder that cannot be made (a file on its way, no permission, a read-only or
    virtual file system) before any work is done; nothing is left behind by the test."""
    path = Path(path)
    if path.is_dir():
        probe_parent = path
    else:
        probe_parent = path.parent
        while not probe_parent.exists() and probe_parent != probe_parent.parent:
            probe_parent = probe_parent.parent
        if not probe_parent.is_dir():
            raise HevRlError(f"{key}={path} cannot be created: {probe_parent} is not a folder")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".hev-rl-probe.", dir=probe_parent))
    except OSError as exc:
        raise HevRlError(f"{key}={path} cannot be created: {exc.strerror} ({probe_parent})") from None


@contextlib.contextmanager
def staged_dir(final: Path) -> Iterator[Path]:
    """Yield a staging folder that becomes `final` only if the block completes."""
    final = check_new_run_dir(Path(final))
    final.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{final.name}.", dir=final.parent))
    _as_if_created(staging, 0o777)
    try:
        yield staging
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    if final.exists():
        final.rmdir()  # empty, by check_new_run_dir
    os.replace(staging, final)


def write_atomic(path: Path, data: str | bytes) -> None:
    """Write `data` to `path` via a temporary file in the same folder and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mode = "wb" if isinstance(data, bytes) else "w"
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        _as_if_created(Path(tmp), 0o666)
        with os.fdopen(fd, mode) as handle:
            handle.write(data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def keep_previous(path: Path) -> Path | None:
    """Rename an existing `path` to <stem>_<its modification time><suffix> (a counter added
    if that is taken), so that the file about to be written there does not replace it; returns
    the new name, or None if there was nothing."""
    path = Path(path)
    if not path.is_file():
        return None
    stamp = dt.datetime.fromtimestamp(path.stat().st_mtime).strftime("%Y%m%d-%H%M%S")
    target = path.with_name(f"{path.stem}_{stamp}{path.suffix}")
    k = 1
    while target.exists():
        target = path.with_name(f"{path.stem}_{stamp}_{k}{path.suffix}")
        k += 1
    os.replace(path, target)
    return target


def _as_if_created(path: Path, mode: int) -> None:
    """Give a temporary file or folder the permissions an ordinary open() or mkdir() would
    (`mode` less the process's umask): tempfile makes them private (0600, 0700), and a run
    folder or result renamed from one would stay unreadable to the user's group and others."""
    os.chmod(path, mode & ~_umask())


def _umask() -> int:
    """The process's umask, read where the kernel shows it (Linux 4.7+), so that it is never
    set to 0 for a moment while another thread (TensorBoard's writer) may create a file;
    elsewhere, set and restored."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    umask = os.umask(0)
    os.umask(umask)
    return umask


def write_json(path: Path, payload: Any) -> None:
    write_atomic(path, json.dumps(payload, indent=2, default=_jsonable) + "\n")


def write_frame(path: Path, frame) -> None:
    """A pandas DataFrame as CSV, atomically."""
    write_atomic(path, frame.to_csv(index=False))


def save_figure(fig, path: Path, dpi: int = 120) -> None:
    """A matplotlib figure as PNG, atomically; the figure is closed."""
    import io

    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    write_atomic(path, buffer.getvalue())


def _jsonable(value: Any) -> Any:
    try:
        import numpy as np

        if isinstance(value, np.generic):
            return value.item()
        if isinstance(value, np.ndarray):
            return value.tolist()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot write {type(value).__name__} as JSON")
