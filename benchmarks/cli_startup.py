"""Start-up time of the command line: this checkout against another one, interleaved.

Runs ``python -m quadsim ARGS`` from this checkout and from ``--baseline`` (another checkout,
e.g. ``git archive main | tar -x -C /tmp/main``) in turn, so both see the same load on a shared
machine, and prints the medians and the range of the per-pair ratio (this / baseline). The
commands that only parse options (``--version``, ``--help``) show what the option parsers and
their imports cost; nothing is simulated.

    python benchmarks/cli_startup.py --baseline /tmp/main --repeat 15
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]


def _seconds(tree: Path, args: list[str]) -> float:
    start = time.perf_counter()
    # Run from the tree's root: python -m puts it first on sys.path, so its quadsim is used.
    subprocess.run([sys.executable, "-m", "quadsim", *args], cwd=tree, capture_output=True)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, required=True, help="another checkout")
    parser.add_argument("--repeat", type=int, default=15, help="pairs of runs per command")
    options = parser.parse_args()
    for args in (["--version"], ["sweep", "--help"], ["tune", "--help"]):
        ours, theirs = [], []
        for _ in range(options.repeat):
            theirs.append(_seconds(options.baseline, args))
            ours.append(_seconds(HERE, args))
        ratios = [a / b for a, b in zip(ours, theirs, strict=True)]
        print(
            f"quadsim {' '.join(args):<12} this {statistics.median(ours):.3f} s, "
            f"baseline {statistics.median(theirs):.3f} s (medians); this/baseline per pair "
            f"{min(ratios):.2f} .. {max(ratios):.2f}, median {statistics.median(ratios):.2f}"
        )


if __name__ == "__main__":
    main()
