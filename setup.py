"""Build hook: stamp the git commit of the source tree into the built package.

Everything else about the build is in pyproject.toml. A wheel (``pip install .``) carries no
``.git``, so without this stamp a run made with it could not record which commit it ran
(``quadsim.simulation.provenance.source_commit``); an editable install reads the checkout's HEAD at run time
instead and gets no stamp.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent


def _git(*args: str) -> str | None:
    try:
        done = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


class BuildPyWithCommit(build_py):
    """``build_py`` that also writes ``quadsim/_build_info.json`` into the build."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return
        commit = _git("rev-parse", "HEAD")
        # Only a checkout of quadsim itself: an sdist unpacked inside another repository
        # must not be stamped with that repository's commit.
        if commit is None or _git("ls-files", "--error-unmatch", "quadsim/__init__.py") is None:
            return
        dirty = _git("status", "--porcelain", "--untracked-files=no")
        stamp = commit + ("+dirty" if dirty else "")
        target = Path(self.build_lib) / "quadsim" / "_build_info.json"
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(json.dumps({"git_commit": stamp}) + "\n")


setup(cmdclass={"build_py": BuildPyWithCommit})
