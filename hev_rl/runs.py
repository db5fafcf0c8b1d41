"""Run folders, crash-safe writes and the record that tells a whole run from a damaged one.

Every file hev-rl writes goes to a temporary name first and is renamed into place, so a crash or
Ctrl-C never leaves a half-written file, and a file that existed is only ever replaced whole.

A run folder belongs to one command, however many start in the same second:
  * a folder filled at once (simulate, optimal) is filled under a hidden staging name and
    renamed into place when complete (`StagedDir`); a default name another command took
    meanwhile moves this one to the next free name (<name>-2, -3, ...);
  * a folder filled as the run goes (train, a sweep) is claimed by an exclusive mkdir
    (`claim_dir`), which only one process can win.

Each run folder ends with `run.json` (`write_record`), written after the files it lists: their
sizes and SHA-256 digests (and a CSV's row count). A reader checks a folder against it
(`check_record`): a file truncated, emptied, edited or removed after its command wrote it makes
the run damaged, said in one line.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import errno
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from hev_rl.errors import HevRlError

OUTPUT_ROOT = Path("outputs")


def timestamp() -> str:
    return dt.datetime.now().strftime("%Y%m%d-%H%M%S")


def default_run_dir(kind: str, *parts: str) -> Path:
    """outputs/<kind>/<part>__<part>__<time>, unsuffixed even if taken: the suffix (-2, -3, ...)
    is chosen only when the run claims its folder (`claim_dir`, `StagedDir`), counted from this
    base. Suffixed here as well, a name taken meanwhile would be suffixed twice (<name>-2-2)."""
    # a part may hold a path separator (a real trace: cmap/4107032_1/2007-05-23): one folder
    name = "__".join([*(str(p).replace("/", "-").replace("\\", "-") for p in parts),
                      timestamp()])
    return OUTPUT_ROOT / kind / name


def next_free(path: Path) -> Path:
    """`path`, or the first of <path>-2, <path>-3, ... that does not exist."""
    candidate, suffix = Path(path), 1
    while candidate.exists():
        suffix += 1
        candidate = path.with_name(f"{path.name}-{suffix}")
    return candidate


def check_new_run_dir(path: Path, key: str = "run_dir") -> Path:
    """A run folder that may be created: absent, or an empty folder, in a place we can write."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise HevRlError(f"{key}={path} is a file, not a folder; give a folder to write the run "
                         "into")
    if path.exists() and any(path.iterdir()):
        raise HevRlError(
            f"{key}={path} already exists and is not empty; choose another folder or remove it"
        )
    check_creatable(path, key)
    return path


def first_missing(path: Path) -> Path | None:
    """The outermost folder on the way to `path` that does not exist yet (None: it exists):
    what to remove to leave no trace of a folder made and then not used."""
    path, missing = Path(path), None
    while not path.exists() and path != path.parent:
        missing, path = path, path.parent
    return missing


def remove_unused(path: Path, outermost: Path | None) -> None:
    """Remove the empty folder `path` and its parents up to `outermost` (`first_missing` before
    it was made), as long as each is empty."""
    if outermost is None:
        return  # it existed before
    path, stop = Path(path), Path(outermost).parent
    while path != stop and path.is_dir() and not any(path.iterdir()):
        path.rmdir()
        path = path.parent


def claim_dir(path: Path, unique: bool, key: str = "run_dir") -> Path:
    """Create the run folder `path` for this process alone (an exclusive mkdir: of commands
    started together, one wins). `unique` (a default name): a name taken meanwhile moves to the
    next free one, which is returned. A name the user gave: an empty folder is taken as it is,
    anything else refused."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    candidate = path
    while True:
        try:
            os.mkdir(candidate)
            return candidate
        except FileExistsError:
            if not unique:
                return check_new_run_dir(candidate, key)
            candidate = next_free(path)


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


class StagedDir:
    """A run folder filled under a hidden staging name and renamed into place when the block
    completes (`with StagedDir(final, unique) as staging: ...`; then `.final` is where it went).
    Nothing is left if the block raises. `unique` (a default name): if another command took
    `final` meanwhile, the run goes to the next free name (<final>-2, ...); a name the user gave
    that another command filled meanwhile is an error that says where this run was kept."""

    def __init__(self, final: Path, unique: bool = False, key: str = "run_dir"):
        # A default name another command took since it was chosen is no error: see __exit__.
        self.final = Path(final)
        if unique:
            check_creatable(self.final, key)
        else:
            check_new_run_dir(self.final, key)
        self.unique, self.key = unique, key
        self.staging: Path | None = None

    def __enter__(self) -> Path:
        self.final.parent.mkdir(parents=True, exist_ok=True)
        self.staging = Path(tempfile.mkdtemp(prefix=f".{self.final.name}.", dir=self.final.parent))
        _as_if_created(self.staging, 0o777)
        return self.staging

    def __exit__(self, kind, value, traceback) -> None:
        if kind is not None:
            shutil.rmtree(self.staging, ignore_errors=True)
            return
        wanted = self.final
        while True:
            try:
                os.rename(self.staging, self.final)  # onto an absent or empty folder only
                return
            except OSError as exc:
                if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST, errno.ENOTDIR):
                    raise
            if not self.unique:
                kept = next_free(wanted.with_name(f"{wanted.name}-kept"))
                os.rename(self.staging, kept)
                raise HevRlError(f"{self.key}={wanted} was filled by another command while this "
                                 f"one ran; this run is kept in {kept}")
            self.final = next_free(wanted)


def staged_dir(final: Path, unique: bool = False) -> StagedDir:
    """`StagedDir(final, unique)`."""
    return StagedDir(final, unique)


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


def keep_previous(path: Path, also: list[Path] = ()) -> Path | None:
    """Rename an existing `path` to <stem>_<its modification time><suffix> (a counter added
    if that is taken), so that the file about to be written there does not replace it; the
    files in `also` (a figure beside a table) are kept under the same stamp. Returns the new
    name of `path`, or None if there was nothing."""
    path = Path(path)
    if not path.is_file():
        return None
    stamp = dt.datetime.fromtimestamp(path.stat().st_mtime).strftime("%Y%m%d-%H%M%S")
    group = [path, *(Path(p) for p in also if Path(p).is_file())]

    def names(tag: str) -> list[Path]:
        return [p.with_name(f"{p.stem}_{tag}{p.suffix}") for p in group]

    tag, k = stamp, 1
    while any(target.exists() for target in names(tag)):
        tag = f"{stamp}_{k}"
        k += 1
    for source, target in zip(group, names(tag), strict=True):
        os.replace(source, target)
    return names(tag)[0]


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


# --- the run's record: what tells a whole run folder from a damaged one ------------------------

RECORD = "run.json"


def _file_entry(path: Path) -> dict[str, Any]:
    data = path.read_bytes()
    entry: dict[str, Any] = {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    if path.suffix == ".csv":
        entry["rows"] = _csv_rows(data)
    return entry


def csv_rows(path: Path) -> int:
    """Data rows of a CSV file written by pandas (the header not counted)."""
    return _csv_rows(Path(path).read_bytes())


def _csv_rows(data: bytes) -> int:
    """Data rows of a CSV written by pandas (one line each; the header not counted)."""
    lines = [ln for ln in data.decode("utf-8", errors="replace").splitlines() if ln.strip()]
    return max(len(lines) - 1, 0)


def write_record(folder: Path, files: list[str], optional: Sequence[str] = (),
                 **info: Any) -> None:
    """Write `run.json` into `folder`, after the `files` it lists (paths relative to it): each
    file's size, digest and (a CSV) row count, and `info` (the command, episodes done, ...).
    A file listed by an earlier record and not in `files` keeps its entry if it is still as
    recorded (transfer adds transfer.csv to a training's record). An `optional` file (an
    evaluation a user may delete and run again) is checked only where it is present."""
    folder = Path(folder)
    previous = read_record(folder) or {}
    entries = {name: entry for name, entry in previous.get("files", {}).items()
               if name not in files and (folder / name).is_file()
               and _file_entry(folder / name) == {k: v for k, v in entry.items()
                                                  if k != "optional"}}
    entries.update({name: {**_file_entry(folder / name),
                           **({"optional": True} if name in optional else {})}
                    for name in files})
    record = {**{k: v for k, v in previous.items() if k != "files"}, **info,
              "files": dict(sorted(entries.items()))}
    write_json(folder / RECORD, record)


def read_record(folder: Path) -> dict[str, Any] | None:
    """A run folder's `run.json`, or None where it has none (a run written before records
    existed, or one whose command has not yet written any); a `HevRlError` if it is damaged."""
    path = Path(folder) / RECORD
    if not path.is_file():
        return None
    try:
        record = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        raise HevRlError(f"{folder}: its record {RECORD} is damaged (not readable JSON); the "
                         "run cannot be told whole") from None
    if not isinstance(record, dict) or not isinstance(record.get("files"), dict):
        raise HevRlError(f"{folder}: its record {RECORD} is damaged (no list of files)")
    return record


def check_record(folder: Path, required: tuple[str, ...] = (),
                 outputs: bool = True) -> dict[str, Any] | None:
    """Raise a one-line `HevRlError` if a file of the folder's record is missing or not as its
    command wrote it, or a `required` file is missing; returns the record (None: the folder has
    none, so only `required` was checked). `outputs` false: an evaluation's output (an optional
    file: transfer.csv) is not checked, for a command that does not read it."""
    folder = Path(folder)
    for name in required:
        if not (folder / name).is_file():
            raise HevRlError(f"{folder} is damaged: {name} is missing")
    record = read_record(folder)
    if record is None:
        return None
    for name, entry in record["files"].items():
        path = folder / name
        optional = entry.get("optional", False)
        entry = {k: v for k, v in entry.items() if k != "optional"}
        if optional and (not outputs or not path.is_file()):
            continue
        if not path.is_file():
            raise HevRlError(f"{folder} is damaged: {name} is missing (its record {RECORD} "
                             "lists it)")
        found = _file_entry(path)
        if found == entry:
            continue
        if "rows" in entry and found.get("rows") != entry["rows"]:
            detail = f"has {found['rows']} data rows where the run wrote {entry['rows']}"
        elif found["bytes"] != entry["bytes"]:
            detail = f"has {found['bytes']} bytes where the run wrote {entry['bytes']}"
        else:
            detail = "is not what the run wrote (same size, other content)"
        hint = "; it is an evaluation's output: remove it and run that again" if optional else ""
        raise HevRlError(f"{folder} is damaged: {name} {detail} (truncated, emptied or "
                         f"edited since; {RECORD} records what was written){hint}")
    return record


# --- a run folder in use, and the files it was made from ---------------------------------------

LOCK = ".hev-rl.lock"


@contextlib.contextmanager
def locked(folder: Path, what: str) -> Iterator[None]:
    """Hold the run folder for this command (`what`, e.g. "train" or "transfer"): another
    hev-rl command that asks for it meanwhile is refused in one line, naming who holds it. The
    lock is the kernel's (flock): it goes with the process, however it ends."""
    import fcntl

    folder = Path(folder)
    handle = open(folder / LOCK, "a+")
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            raise HevRlError(f"{folder} is in use by another hev-rl command ({holder}); wait "
                             "for it to finish") from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"{what}, pid {os.getpid()}")
        handle.flush()
        yield
    finally:
        handle.close()


def file_digest(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def check_inputs(folder: Path, record: dict[str, Any] | None) -> None:
    """The files a run was made from (a user's cycle CSV, a vehicle file: the record's
    `inputs`) still there and unchanged, or a one-line `HevRlError` saying which and why."""
    for path, digest in ((record or {}).get("inputs") or {}).items():
        if not Path(path).is_file():
            raise HevRlError(f"{folder} was made from {path}, which is gone: restore it (the run "
                             "cannot be evaluated or continued without it)")
        if file_digest(path) != digest:
            raise HevRlError(f"{folder} was made from {path}, which has changed since: restore "
                             "the file it was made from, or train a new run on this one")
