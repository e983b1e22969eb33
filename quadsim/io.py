"""Writing results: Parquet tables, the resolved scenario and a provenance manifest.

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

import importlib.metadata
import json
import os
import platform
import re
import shutil
import socket
import subprocess
import sys
import tempfile
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: folders are not locked
    fcntl = None  # type: ignore[assignment]

import numpy as np
import yaml

from . import __version__

if TYPE_CHECKING:
    import pandas as pd


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: Mode of written files: what ``open()`` would give (mkstemp alone gives 0600).
FILE_MODE = 0o666 & ~_umask()


def check_output_folder(out: str | Path, option: str = "--out") -> Path:
    """Check, before any work, that results can be written to the folder ``out``.

    ``out`` may exist (as a folder) or not (its nearest existing ancestor must be a folder
    quadsim may write in). Checking first means a bad ``--out`` costs no simulation time.

    Raises
    ------
    InputError
        Naming ``out`` and ``option`` when ``out`` or an ancestor is a file, or the folder
        that would hold the results is not writable.
    """
    from .errors import FieldProblem, InputError

    out = Path(out)
    # A dangling symlink does not "exist" but blocks mkdir all the same.
    existing = next((p for p in (out, *out.parents) if p.exists() or p.is_symlink()), Path("."))
    if not existing.is_dir():
        where = "exists" if existing == out else f"is inside {existing}, which exists"
        problem = FieldProblem(
            option, f"{where} and is not a folder", "a folder (created if missing); choose another"
        )
        raise InputError(str(out), [problem])
    if not os.access(existing, os.W_OK | os.X_OK):
        problem = FieldProblem(option, f"{existing} is not writable", "a folder you may write in")
        raise InputError(str(out), [problem])
    return out


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp)`` for a temporary sibling of ``path``, then rename it to ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        write(tmp)
        os.chmod(tmp, FILE_MODE)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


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


def write_text(text: str, path: Path) -> None:
    atomic_write(path, lambda tmp: tmp.write_text(text))


def write_json(data: Any, path: Path) -> None:
    write_text(json.dumps(data, indent=2, sort_keys=True, default=_json_default) + "\n", path)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def git_commit(start: Path | None = None) -> str | None:
    """The current commit of the git checkout holding ``start`` (``+dirty`` if modified).

    ``start`` defaults to quadsim's own package folder, which counts only if git tracks
    quadsim's files there: an installed copy inside some other repository (a virtual
    environment in a project's folder) must not report that repository's commit.
    """
    where = start or Path(__file__).resolve().parent

    def git(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(["git", *args], cwd=where, capture_output=True, text=True, timeout=5)

    try:
        if start is None and git("ls-files", "--error-unmatch", "io.py").returncode != 0:
            return None
        commit = git("rev-parse", "HEAD")
        if commit.returncode != 0:
            return None
        dirty = git("status", "--porcelain", "--untracked-files=no")
        return commit.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


#: Written into the built package by setup.py (build_py) when the source was a git checkout.
BUILD_INFO = Path(__file__).with_name("_build_info.json")


def _installed_direct_url() -> dict[str, Any]:
    """The installed distribution's ``direct_url.json`` (PEP 610), or {}."""
    from importlib import metadata

    try:
        text = metadata.distribution("quadsim").read_text("direct_url.json")
        data = json.loads(text) if text else {}
    except (metadata.PackageNotFoundError, ValueError, OSError):
        return {}
    return data if isinstance(data, dict) else {}


def source_commit() -> tuple[str | None, str | None]:
    """The commit of the quadsim code that runs, and how it is known.

    Returns ``(commit, how)``; ``how`` is, in the order tried:

    ``"checkout"``
        quadsim runs from a git checkout (or an editable install of one): its HEAD now.
    ``"build"``
        stamped into the package when it was built from a checkout (setup.py).
    ``"vcs_url"``
        installed from a VCS URL (``pip install git+...``): the commit pip recorded.
    ``"install_source_now"``
        installed from a local folder that is a git checkout, with no stamp: that folder's
        HEAD *now*, which may have moved since the install.

    ``(None, None)`` when none of these applies (e.g. a wheel built from an sdist).
    """
    commit = git_commit()
    if commit is not None:
        return commit, "checkout"
    try:
        stamped = json.loads(BUILD_INFO.read_text()).get("git_commit")
    except (OSError, ValueError, AttributeError):
        stamped = None
    if isinstance(stamped, str) and stamped:
        return stamped, "build"
    direct = _installed_direct_url()
    vcs = direct.get("vcs_info") or {}
    if vcs.get("vcs") == "git" and vcs.get("commit_id"):
        return str(vcs["commit_id"]), "vcs_url"
    url = str(direct.get("url", ""))
    if url.startswith("file://") and "dir_info" in direct:
        folder = Path(url.removeprefix("file://"))
        if folder.is_dir():
            commit = git_commit(folder)
            if commit is not None:
                return commit, "install_source_now"
    return None, None


def provenance() -> dict[str, Any]:
    """Versions and environment recorded in every manifest.

    ``quadsim`` is always the version; ``git_commit`` the commit where it can be known, and
    ``git_commit_source`` how (see :func:`source_commit`); ``controller_plugins`` the
    controller types that installed plugins provide, with their distribution and version.
    """
    import pyarrow
    import pydantic
    import scipy

    from .controllers.registry import plugin_sources

    commit, how = source_commit()
    return {
        "quadsim": __version__,
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "pandas": importlib.metadata.version("pandas"),  # not imported by `quadsim run`
        "pyarrow": pyarrow.__version__,
        "pydantic": pydantic.__version__,
        "platform": platform.platform(),
        "git_commit": commit,
        "git_commit_source": how,
        "controller_plugins": plugin_sources(),
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }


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
    removed = []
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
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode(errors="replace").strip()
            os.close(fd)
            raise FolderLockedError(self.path, holder or "another process") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"quadsim pid {os.getpid()} on {socket.gethostname()}\n".encode(), 0)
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
    final.parent.mkdir(parents=True, exist_ok=True)
    clean_abandoned_partials(final.parent)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".partial", dir=final.parent))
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
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    # After the rename the folder is no longer temporary; the owner file has done its job.
    (target / OWNER_FILE).unlink(missing_ok=True)
    return target


def write_run(result, out_dir: Path, overrides: list[dict[str, Any]] | None = None) -> Path:
    """Write a :class:`~quadsim.simulation.SimulationResult` of one scenario.

    Layout: ``out_dir/<name>-<fingerprint>/`` with ``timeseries.parquet``,
    ``summary.parquet``, ``manifest.json`` and the resolved ``scenario.yaml``.

    ``overrides`` are the ``--set`` items applied to the file (:mod:`quadsim.overrides`); they
    are recorded in the manifest and as a comment heading ``scenario.yaml`` (whose values
    already include them).
    """
    scenario = result.scenarios[0]
    final = Path(out_dir) / f"{scenario.name}-{scenario.fingerprint()}"
    resolved = scenario.resolved()
    header = "".join(
        f"# --set {o['set']}  ->  {', '.join(o['addresses'])}\n" for o in overrides or []
    )
    if header:
        header = "# Resolved scenario, with these command-line overrides applied:\n" + header

    def fill(folder: Path) -> None:
        write_columns(result.summary_columns, folder / "summary.parquet")
        if scenario.output.timeseries:
            write_columns(result.timeseries_columns, folder / "timeseries.parquet")
        write_text(header + yaml.safe_dump(resolved, sort_keys=False), folder / "scenario.yaml")
        write_json(
            {
                "kind": "run",
                "overrides": list(overrides or []),
                "scenario_name": scenario.name,
                "fingerprint": scenario.fingerprint(),
                "scenario": resolved,
                "wall_time_s": round(result.wall_time, 4),
                "backend": getattr(result, "backend", "numpy"),
                "n_steps": scenario.n_steps,
                "lanes": len(result.lanes),
                "files": sorted(
                    ["summary.parquet", "scenario.yaml", "manifest.json"]
                    + (["timeseries.parquet"] if scenario.output.timeseries else [])
                ),
                "provenance": provenance(),
            },
            folder / "manifest.json",
        )

    return publish_folder(final, fill)
