"""Error of the band-limited online methods against the exact Grünwald–Letnikov operator.

Run from the repository root (about a minute)::

    python benchmarks/oustaloup_accuracy.py

For ``oustaloup`` and ``refined_oustaloup`` (and ``window`` with a 1 s memory, for scale), at
dt = 1 ms over 60 s, orders a = -0.5 (the integral of FOSMC's reaching law) and a = 0.5 (its
surface derivative), three inputs: a constant, a ramp and a sign-switching square wave
sgn(sin(pi t)) (the k sgn S term). The reference is :func:`quadsim.fractional.grunwald_letnikov`
(exact GL, FFT). Printed as Markdown tables for ``docs/fractional.md``: the largest and the RMS
error over t in [1, 60] s, next to the largest GL value there. The first second is left out:
the GL derivative of a jump is h^-a times the jump at that sample, a filter's is its
high-frequency gain, and both say more about dt and w_h than about the memory. For the same
reason the largest error of a derivative of the square wave sits at its switches; the RMS
error is the informative number there.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from quadsim.fractional import grunwald_letnikov, make_online_operator

DT = 1e-3
DURATION = 60.0
ORDERS = (-0.5, 0.5)
BANDS = ((1e-3, 1e3), (1e-2, 1e2))
CONFIGS = [
    (method, {"w_b": w_b, "w_h": w_h, "n": n})
    for method in ("oustaloup", "refined_oustaloup")
    for (w_b, w_h) in BANDS
    for n in (2, 4, 8)
] + [("window", {"length": 1000})]


def inputs(t: np.ndarray) -> dict[str, np.ndarray]:
    return {"constant 1": np.ones_like(t), "ramp t": t, "sgn sin(pi t)": np.sign(np.sin(np.pi * t))}


def label(method: str, options: dict) -> str:
    if method == "window":
        return f"window ℓ = {options['length'] * DT:g} s"
    return f"{method} N = {options['n']}, [{options['w_b']:g}, {options['w_h']:g}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args()
    found: dict = {"inputs": [], "orders": []}
    n = int(round(DURATION / DT)) + 1
    t = np.arange(n) * DT
    signals = inputs(t)
    x = np.stack(list(signals.values()))
    late = t >= 1.0
    found["inputs"] = list(signals)
    for order in ORDERS:
        exact = grunwald_letnikov(x, order, DT)
        entry = {"order": order, "scale": np.abs(exact[:, late]).max(axis=1).tolist(), "rows": []}
        found["orders"].append(entry)
        header = " | ".join(f"{name}: max / RMS error" for name in signals)
        print(f"\n### order a = {order:g}\n")
        print(f"| method | {header} |")
        print("|---|" + "---|" * len(signals))
        values = " | ".join(f"max \\|GL\\| {v:.4g}" for v in np.abs(exact[:, late]).max(axis=1))
        print(f"| exact GL (scale) | {values} |")
        for method, options in CONFIGS:
            op = make_online_operator(method, order, DT, (len(signals),), n, **options)
            y = np.stack([op.step(x[:, k]) for k in range(n)], axis=1)
            error = np.abs(y - exact)
            rms = np.sqrt(np.mean(error[:, late] ** 2, axis=1))
            cells = " | ".join(
                f"{error[i, late].max():.3g} / {rms[i]:.3g}" for i in range(len(signals))
            )
            print(f"| {label(method, options)} | {cells} |")
            entry["rows"].append(
                {
                    "label": label(method, options),
                    "max": error[:, late].max(axis=1).tolist(),
                    "rms": rms.tolist(),
                }
            )
    if args.json is not None:
        args.json.write_text(json.dumps(found, indent=1, ensure_ascii=False) + "\n")


if __name__ == "__main__":
    main()
