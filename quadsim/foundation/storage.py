"""The one writer of quadsim: atomic writes, Parquet columns, folder locks and result folders.

Everything quadsim writes goes through this module, and every command checks its outputs
first with the rules of :mod:`quadsim.foundation.paths` (re-exported here). A failure while
writing (a full disk, a quota, a refused permission) is a :class:`StorageError` naming the
path and the fix; the temporary is removed first, so nothing is left half-written.

Every file is written to a temporary name in its final folder and renamed into place
(``os.replace`` is atomic on POSIX), and a result folder itself is assembled under a temporary
name and renamed last: an interrupted run leaves no half-written file under a final name and
never touches a result folder that already exists.

A process killed while writing cannot clean up after itself, so what it leaves is removed by
the next process that writes there, and only what is provably quadsim's own and abandoned: a
temporary result folder ``.<name>.<random>.partial`` holds an owner file
(:data:`OWNER_FILE`: pid, host and process start time) and is removed once that process is gone
(:func:`clean_abandoned_partials`); temporary files inside a sweep folder are removed by the
process holding the sweep's lock (:class:`FolderLock`, :func:`remove_abandoned_temps`).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import shutil
import socket
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: folders are not locked
    fcntl = None  # type: ignore[assignment]

import numpy as np

from .errors import FieldProblem
from .paths import (  # noqa: F401 (the output checks are part of the writer's API)
    StorageError,
    check_name,
    check_output_files,
    check_output_folder,
    write_error,
)

if TYPE_CHECKING:
    import pandas as pd


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: Mode of written files: what ``open()`` would give (mkstemp alone gives 0600).
FILE_MODE = 0o666 & ~_umask()


def _make_folders(folder: Path) -> list[Path]:
    """Create ``folder`` and missing parents; returns those created, outermost first."""
    missing = []
    for candidate in (folder, *folder.parents):
        if candidate.is_dir():
            break
        missing.append(candidate)
    folder.mkdir(parents=True, exist_ok=True)
    return missing[::-1]


def _remove_empty(folders: Sequence[Path]) -> None:
    """Remove ``folders`` (innermost last in the list) where they are empty."""
    for folder in reversed(folders):
        try:
            folder.rmdir()
        except OSError:
            return


def make_folder(folder: str | Path, option: str = "--out") -> Path:
    """Create ``folder`` (and its parents) or raise :class:`StorageError` saying why not."""
    folder = Path(folder)
    try:
        _make_folders(folder)
    except OSError as exc:
        raise write_error(folder, exc, option) from None
    return folder


def atomic_write(path: Path, write: Callable[[Path], None], *, replace: bool = True) -> None:
    """Call ``write(tmp)`` for a temporary sibling of ``path``, then rename it to ``path``.

    Parameters
    ----------
    path : Path
        The final file.
    write : callable
        Writes the file's content to the path it is given.
    replace : bool
        Replace ``path`` if it exists (a file this job writes again: a sweep's manifest). If
        False, ``path`` is created only if it does not exist, without a window in which
        another process's file of the same name could be replaced (a hard link, which fails
        if the name is taken).

    Raises
    ------
    StorageError
        For an ``OSError`` while writing (:func:`write_error`): the temporary is removed and
        ``path`` is as it was; so are folders this call created, where they are empty.
    """
    try:
        created = _make_folders(path.parent)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
    except OSError as exc:
        raise write_error(path, exc) from None
    tmp = Path(tmp_name)
    try:
        write(tmp)
        os.chmod(tmp, FILE_MODE)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        if replace:
            os.replace(tmp, path)
        else:
            _place_new(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        _remove_empty(created)
        if isinstance(exc, OSError):
            raise write_error(path, exc) from None
        raise


def _place_new(tmp: Path, path: Path) -> None:
    """Give ``tmp`` the name ``path`` unless that name is taken; ``tmp`` is gone after."""
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise _taken(path) from None
    except OSError as exc:
        # No hard links on this file system (e.g. FAT, some network file systems): the
        # name was free when checked, so take it the ordinary way.
        no_links = (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK, errno.EXDEV)
        if exc.errno not in no_links:
            raise
        if path.exists() or path.is_symlink():
            raise _taken(path) from None
        os.replace(tmp, path)
        return
    tmp.unlink()


def _taken(path: Path) -> StorageError:
    problem = FieldProblem(
        "file",
        "exists already (it appeared while quadsim wrote it); quadsim never overwrites a file "
        "it did not write for this job",
        "remove it, or choose another name",
    )
    return StorageError(str(path), [problem])


def write_parquet(frame: pd.DataFrame, path: Path) -> None:
    atomic_write(path, lambda tmp: frame.to_parquet(tmp, index=False, engine="pyarrow"))


def write_columns(columns: dict[str, np.ndarray | list], path: Path) -> None:
    """Write a table given as columns (name to values) to Parquet without importing pandas.

    The file holds the table :func:`write_parquet` writes for ``pandas.DataFrame(columns)``,
    type for type and null for null (strings as ``large_string``, NaN as null), without
    pandas' schema metadata; ``pandas.read_parquet`` gives back the same frame. (pyarrow's
    own conversions, ``pyarrow.array`` and ``pyarrow.table``, import pandas when it is
    installed: 0.2 s, a sixth of ``quadsim run``.)
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_arrays(
        [arrow_array(values) for values in columns.values()], names=list(columns)
    )
    atomic_write(path, lambda tmp: pq.write_table(table, tmp))


def arrow_array(values: np.ndarray | list) -> Any:
    """A column as a ``pyarrow.Array``, built from its buffers (see :func:`write_columns`).

    Parameters
    ----------
    values : list of str, or 1-D array of float64, int64 or bool
        Floats' NaN become nulls, as pandas' ``to_parquet`` makes them.
    """
    import pyarrow as pa

    if isinstance(values, list) and all(isinstance(v, str) for v in values):
        encoded = [v.encode() for v in values]
        offsets = np.zeros(len(encoded) + 1, dtype=np.int64)
        np.cumsum([len(e) for e in encoded], out=offsets[1:])
        buffers = [None, pa.py_buffer(offsets), pa.py_buffer(b"".join(encoded))]
        return pa.Array.from_buffers(pa.large_string(), len(encoded), buffers)
    array = np.ascontiguousarray(values)
    if array.ndim != 1:
        raise TypeError(f"a column must be one-dimensional, got shape {array.shape}")
    n = array.shape[0]
    if array.dtype == np.bool_:
        bits = pa.py_buffer(np.packbits(array, bitorder="little"))
        return pa.Array.from_buffers(pa.bool_(), n, [None, bits])
    if array.dtype == np.float64:
        missing = np.isnan(array)
        n_missing = int(missing.sum())
        valid = pa.py_buffer(np.packbits(~missing, bitorder="little")) if n_missing else None
        return pa.Array.from_buffers(
            pa.float64(), n, [valid, pa.py_buffer(array)], null_count=n_missing
        )
    if array.dtype == np.int64:
        return pa.Array.from_buffers(pa.int64(), n, [None, pa.py_buffer(array)])
    raise TypeError(f"no Parquet column for values of dtype {array.dtype}")


def write_text(text: str, path: Path, *, replace: bool = True) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (``replace``: see :func:`atomic_write`)."""

    def write(tmp: Path) -> None:
        tmp.write_text(text, encoding="utf-8")

    atomic_write(path, write, replace=replace)


def write_json(data: Any, path: Path) -> None:
    write_text(json.dumps(data, indent=2, sort_keys=True, default=_json_default) + "\n", path)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


# -- what a killed process leaves behind ------------------------------------------------------

#: Owner file inside a temporary result folder: which process is assembling it.
OWNER_FILE = ".quadsim-owner.json"

#: Name of a temporary result folder made by :func:`publish_folder` (mkdtemp's 8 characters).
_PARTIAL_NAME = re.compile(r"^\..+\.[a-z0-9_]{8}\.partial$")


def _start_ticks(pid: int) -> int | None:
    """Start time of process ``pid`` in clock ticks since boot (Linux ``/proc``), if known.

    With the pid it names a process uniquely: a pid reused by a later process has a later start.
    """
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    # Field 22; the command name (field 2) is in parentheses and may itself hold spaces.
    try:
        return int(stat.rsplit(")", 1)[1].split()[19])
    except (IndexError, ValueError):
        return None


def owner_record() -> dict[str, Any]:
    """This process, as an owner file records it."""
    return {
        "tool": "quadsim",
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "start_ticks": _start_ticks(os.getpid()),
    }


def owner_gone(record: dict[str, Any]) -> bool:
    """True only if the process of an owner ``record`` provably no longer runs.

    A record from another host cannot be checked from here (the folder may be on a shared
    file system) and counts as running, as does a process that exists but belongs to another
    user.
    """
    if record.get("tool") != "quadsim" or record.get("host") != socket.gethostname():
        return False
    pid = record.get("pid")
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    started = record.get("start_ticks")
    now = _start_ticks(pid)
    return started is not None and now is not None and now != started  # pid reused


def clean_abandoned_partials(parent: Path) -> list[Path]:
    """Remove the temporary result folders in ``parent`` whose writing process is gone.

    Only folders named as :func:`publish_folder` names them *and* holding its owner file of a
    dead process are removed; anything else (a folder without owner file, e.g. of an older
    quadsim, or of a process still running) is left alone. Returns the folders removed.
    """
    removed: list[Path] = []
    try:
        entries = list(Path(parent).iterdir())
    except OSError:
        return removed
    for entry in entries:
        if not _PARTIAL_NAME.match(entry.name) or entry.is_symlink() or not entry.is_dir():
            continue
        try:
            record = json.loads((entry / OWNER_FILE).read_text())
        except (OSError, ValueError):
            continue
        if isinstance(record, dict) and owner_gone(record):
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(entry)
    return removed


# Temporary names of atomic_write: ".<final name>.<mkstemp's 8 characters>.tmp".
def _temp_name(final_names: str) -> re.Pattern[str]:
    return re.compile(rf"^\.(?:{final_names})\.[a-z0-9_]{{8}}\.tmp$")


def remove_abandoned_temps(folder: Path, final_names: str, subfolders: list[str]) -> int:
    """Remove :func:`atomic_write` temporaries of the files ``final_names`` (a regular
    expression) in ``folder`` and its ``subfolders`` (glob patterns); returns bytes freed.

    The caller must hold the folder's :class:`FolderLock`: no other quadsim process writes
    there then, so every such temporary is one a killed process left.
    """
    pattern = _temp_name(final_names)
    freed = 0
    for place in [folder, *(p for g in subfolders for p in folder.glob(g))]:
        if place.is_symlink() or not place.is_dir():
            continue
        for entry in place.iterdir():
            if pattern.match(entry.name) and entry.is_file() and not entry.is_symlink():
                try:
                    size = entry.stat().st_size
                    entry.unlink()
                except OSError:
                    continue
                freed += size
    return freed


class FolderLockedError(RuntimeError):
    """Another process holds the lock of a folder."""

    def __init__(self, path: Path, holder: str):
        self.path = path
        self.holder = holder
        super().__init__(f"{path} is locked by {holder}")


class FolderLock:
    """Exclusive, non-blocking ``flock`` on ``folder/name``, held while the context is open.

    The kernel drops the lock when its holder exits, however it exits (SIGKILL included), so
    a lock never outlives its process and needs no clean-up. The lock file stays; it holds the
    holder's pid, for the message to a second process. Raises :class:`FolderLockedError` if
    the lock is held. Without ``fcntl`` (not POSIX) nothing is locked.
    """

    def __init__(self, folder: Path, name: str = ".quadsim.lock"):
        self.path = Path(folder) / name
        self._fd: int | None = None

    def __enter__(self) -> FolderLock:
        if fcntl is None:  # pragma: no cover
            return self
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as exc:
            raise write_error(self.path, exc) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode(errors="replace").strip()
            os.close(fd)
            raise FolderLockedError(self.path, holder or "another process") from None
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"quadsim pid {os.getpid()} on {socket.gethostname()}\n".encode(), 0)
        except OSError as exc:  # e.g. a full disk: the lock would be held, but say why not
            os.close(fd)
            raise write_error(self.path, exc) from None
        self._fd = fd
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the last descriptor releases the flock
            self._fd = None


def publish_folder(final: Path, fill: Callable[[Path], None]) -> Path:
    """Build a result folder under a temporary name with ``fill(tmp)``, then rename it.

    If ``final`` exists already it is kept and the new results go to ``final`` with a
    numeric suffix: results already written are never overwritten. Temporary folders that
    killed runs left in the same parent are removed first (:func:`clean_abandoned_partials`).
    """
    try:
        created = _make_folders(final.parent)
        clean_abandoned_partials(final.parent)
        tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".partial", dir=final.parent))
    except OSError as exc:
        raise write_error(final, exc) from None
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        # First, so a folder of this process is never without its owner for longer than
        # this one write (and one without an owner file is never removed by anyone).
        write_json(owner_record(), tmp / OWNER_FILE)
        fill(tmp)
        target = final
        n = 1
        while True:
            try:
                os.rename(tmp, target)  # fails if target exists and is not empty
                break
            except OSError:
                if not target.exists():
                    raise
                n += 1
                target = final.with_name(f"{final.name}.{n}")
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_empty(created)
        if isinstance(exc, OSError):
            raise write_error(final, exc) from None
        if isinstance(exc, StorageError) and exc.source.startswith(str(tmp)):
            # Name the file where the user will look for it, not the temporary folder.
            where = str(final) + exc.source[len(str(tmp)) :]
            raise StorageError(where, exc.problems) from None
        raise
    # After the rename the folder is no longer temporary; the owner file has done its job.
    (target / OWNER_FILE).unlink(missing_ok=True)
    return target
