"""Writing results: Parquet tables, the resolved scenario and a provenance manifest.

Every file is written to a temporary name in its final folder and renamed into place
(``os.replace`` is atomic on POSIX), and a result folder itself is assembled under a temporary
name and renamed last: an interrupted run leaves no half-written file under a final name and
never touches a result folder that already exists.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from . import __version__


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: Mode of written files: what ``open()`` would give (mkstemp alone gives 0600).
FILE_MODE = 0o666 & ~_umask()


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
    """The current commit of the quadsim checkout (with ``+dirty`` if modified), if any."""
    where = start or Path(__file__).resolve().parent
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=5
        )
        if commit.returncode != 0:
            return None
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=where,
            capture_output=True,
            text=True,
            timeout=5,
        )
        return commit.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def provenance() -> dict[str, Any]:
    """Versions and environment recorded in every manifest."""
    import pyarrow
    import pydantic
    import scipy

    return {
        "quadsim": __version__,
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "pandas": pd.__version__,
        "pyarrow": pyarrow.__version__,
        "pydantic": pydantic.__version__,
        "platform": platform.platform(),
        "git_commit": git_commit(),
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def publish_folder(final: Path, fill: Callable[[Path], None]) -> Path:
    """Build a result folder under a temporary name with ``fill(tmp)``, then rename it.

    If ``final`` exists already it is kept and the new results go to ``final`` with a
    numeric suffix: results already written are never overwritten.
    """
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".partial", dir=final.parent))
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        fill(tmp)
        target = final
        n = 1
        while True:
            try:
                os.rename(tmp, target)  # fails if target exists and is not empty
                return target
            except OSError:
                if not target.exists():
                    raise
                n += 1
                target = final.with_name(f"{final.name}.{n}")
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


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
        write_parquet(result.summary, folder / "summary.parquet")
        if scenario.output.timeseries:
            write_parquet(result.timeseries, folder / "timeseries.parquet")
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
