"""Provenance: the versions, commit and plugins that computed a set of results.

Every manifest quadsim writes records :func:`provenance`, so a table can be traced to the code
and environment that produced it.
"""

from __future__ import annotations

import importlib.metadata
import json
import platform
import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__

#: quadsim's package folder (the parent of this module's folder).
PACKAGE_DIR = Path(__file__).resolve().parents[1]


def git_commit(start: Path | None = None) -> str | None:
    """The current commit of the git checkout holding ``start`` (``+dirty`` if modified).

    ``start`` defaults to quadsim's own package folder, which counts only if git tracks
    quadsim's files there: an installed copy inside some other repository (a virtual
    environment in a project's folder) must not report that repository's commit.
    """
    where = start or PACKAGE_DIR

    def git(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(["git", *args], cwd=where, capture_output=True, text=True, timeout=5)

    try:
        if start is None and git("ls-files", "--error-unmatch", "__init__.py").returncode != 0:
            return None
        commit = git("rev-parse", "HEAD")
        if commit.returncode != 0:
            return None
        dirty = git("status", "--porcelain", "--untracked-files=no")
        return commit.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


#: Written into the built package by setup.py (build_py) when the source was a git checkout.
BUILD_INFO = PACKAGE_DIR / "_build_info.json"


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

    from ..controllers.registry import plugin_sources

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
