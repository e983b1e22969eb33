"""The allocator tuning: applied once per process, and left alone when asked to."""

from __future__ import annotations

import subprocess
import sys

import pytest

_PROBE = "from quadsim.allocator import tune_allocator as t; print(t(), t())"


def _probe(env_value: str | None) -> str:
    import os

    env = {k: v for k, v in os.environ.items() if k != "QUADSIM_MALLOC_TUNING"}
    if env_value is not None:
        env["QUADSIM_MALLOC_TUNING"] = env_value
    done = subprocess.run(
        [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, check=True
    )
    return done.stdout.strip()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_tuning_applies_once_on_glibc():
    import platform

    if platform.libc_ver()[0] != "glibc":
        pytest.skip("not glibc")
    assert _probe(None) == "True True"


def test_tuning_can_be_switched_off():
    assert _probe("0") == "False False"
