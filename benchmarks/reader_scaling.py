"""Time of ``quadsim validate`` on a scenario holding one unbroken token of 10 kB, 100 kB, 1 MB.

Usage::

    python benchmarks/reader_scaling.py [--sizes 10000,100000,1000000] [--repeats 3]

Prints, per size, the wall time of the whole command (a fresh process: import, read, validate,
print) and of the reader alone (:func:`quadsim.foundation.files.load_yaml_file`), min and max
over the repeats, sizes interleaved within each repeat so that machine load hits all alike.
Linear time shows as a reader time that grows tenfold per row, and a command time of a fixed
start-up cost plus that.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from quadsim.foundation.files import load_yaml_file

SCENARIO = """\
name: long_token
duration: 1.0
vehicle: paper_2kg
trajectory: {type: hover, position: [0.0, 0.0, 1.0]}
controllers: [fbl_paper]
description: %s
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10000,100000,1000000")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    with tempfile.TemporaryDirectory() as folder:
        paths = {}
        for size in sizes:
            paths[size] = Path(folder) / f"token_{size}.yaml"
            paths[size].write_text(SCENARIO % ("x" * size))
        command: dict[int, list[float]] = {s: [] for s in sizes}
        reader: dict[int, list[float]] = {s: [] for s in sizes}
        for _ in range(args.repeats):
            for size in sizes:
                start = time.perf_counter()
                load_yaml_file(paths[size])
                reader[size].append(time.perf_counter() - start)
                start = time.perf_counter()
                done = subprocess.run(
                    [sys.executable, "-m", "quadsim", "validate", str(paths[size])],
                    capture_output=True,
                    check=False,
                )
                command[size].append(time.perf_counter() - start)
                assert done.returncode == 0, done.stderr.decode()
    print(f"{'token':>10}  {'reader [s]':>17}  {'quadsim validate [s]':>21}")
    for size in sizes:
        r, c = reader[size], command[size]
        print(f"{size:>10}  {min(r):7.3f} - {max(r):7.3f}  {min(c):9.3f} - {max(c):9.3f}")
    if args.json is not None:
        rows = [{"size": s, "reader_s": reader[s], "validate_s": command[s]} for s in sizes]
        args.json.write_text(json.dumps({"repeats": args.repeats, "sizes": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
