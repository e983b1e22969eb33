"""The memory-realisation study: FOSMC on paper_square under each fractional method.

Run from the repository root (about 3-4 minutes on two shared cores; needs the ``plot``
extra for the figure)::

    python benchmarks/memory_realisation.py

It flies ``scenarios/studies/memory_realisation.yaml`` (2 kg design, 4 kg plant, the square at
7 m, 60 s at dt = 1 ms, the paper's FOSMC) once per variant of ``VARIANTS`` and prints a
Markdown table for the README:

* altitude steady-state error [m] (last 10 % of the run), altitude overshoot [%], thrust and
  pitch-torque chattering [N/s, N m/s] (total variation per second at the full rate), from the
  run's summary;
* operator state per lane [kB]: the per-lane buffers of the controller's two operators as the
  compiled loop holds them (history, far-field accumulator, recursion states, per-row
  bookkeeping; shared per-order coefficients are listed apart);
* cost per step [us]: the two operators alone (4 channels each, one lane, the compiled step
  plus the far-field FFTs between chunks), and the whole closed loop of one lane per sample;
  best of three, wall clock, on whatever else the machine runs: read ratios, not digits.

and draws ``docs/figures/memory_realisation.png``: the altitude error over the run per
method, and the steady-state error against the state per lane.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # single-core figures, as bench_fractional
os.environ.setdefault("QUADSIM_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from quadsim.foundation.jit import compiled, jit  # noqa: E402
from quadsim.fractional.compiled import step4  # noqa: E402
from quadsim.schema import load_scenario, scenario_from_dict  # noqa: E402
from quadsim.simulation.batch import BatchSimulation, summarize  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "studies" / "memory_realisation.yaml"
FIGURE = ROOT / "docs" / "figures" / "memory_realisation.png"
BAND = {"w_b": 1e-3, "w_h": 1e3}  # rad/s; see the scenario file for the choice

#: (label, fractional spec); the first is the exact reference.
VARIANTS = [
    ("exact (partitioned)", {"method": "partitioned"}),
    ("soe (tol 1e-10)", {"method": "soe"}),
    ("window ℓ = 0.1 s", {"method": "window", "options": {"length": 100}}),
    ("window ℓ = 1 s", {"method": "window", "options": {"length": 1000}}),
    ("window ℓ = 10 s", {"method": "window", "options": {"length": 10_000}}),
    ("oustaloup N = 2", {"method": "oustaloup", "options": {**BAND, "n": 2}}),
    ("oustaloup N = 4", {"method": "oustaloup", "options": {**BAND, "n": 4}}),
    ("oustaloup N = 8", {"method": "oustaloup", "options": {**BAND, "n": 8}}),
    ("refined_oustaloup N = 4", {"method": "refined_oustaloup", "options": {**BAND, "n": 4}}),
    (
        "oustaloup N = 4, [1e-2, 1e2]",
        {"method": "oustaloup", "options": {"w_b": 1e-2, "w_h": 1e2, "n": 4}},
    ),
]
METRICS = ["z_ss_error_abs", "z_overshoot_pct", "u1_chattering", "u_theta_chattering"]


@jit
def _drive(bank, n0, n1, x, y):
    """Push samples n0 <= n < n1 of one lane's four channels (a smooth input)."""
    for n in range(n0, n1):
        value = np.sin(1e-3 * n)
        for c in range(4):
            x[c] = value
        step4(bank, 0, n, x, y)


def operator_time(spec: dict, n_samples: int, order: float = -0.5) -> float:
    """Seconds per sample of one operator (one lane, four channels) in the compiled step."""
    from quadsim.fractional import make_online_operator

    best = np.inf
    for _ in range(3):
        op = make_online_operator(
            spec["method"], order, 1e-3, (1, 4), n_samples, **spec.get("options", {})
        )
        bank = op.compiled_bank()
        x, y = np.zeros(4), np.zeros(4)
        chunk = op.chunk_length or n_samples
        start = time.perf_counter()
        for n0 in range(0, n_samples, chunk):
            n1 = min(n_samples, n0 + chunk)
            compiled(_drive)(bank, n0, n1, x, y)
            op.after_chunk(n1)
        best = min(best, time.perf_counter() - start)
    return best / n_samples


def state_bytes(sim: BatchSimulation) -> tuple[float, float]:
    """Per-lane and shared bytes of the controller's operators, as the compiled loop holds them."""
    per_lane = shared = 0.0
    for _, ids, _, _, operators in sim._groups:
        rows = 4 * len(ids)
        for op in operators:
            bank = op.compiled_bank()
            for name in ("history", "far", "modes", "wrow", "scale"):
                array = getattr(bank, name)
                if array.shape[0] == rows:  # not a 1 x 1 placeholder of an unused field
                    per_lane += array.nbytes / len(ids)
            for name in ("weights", "decay", "gain", "feedthrough"):
                shared += getattr(bank, name).nbytes
            spectra = getattr(op, "_spectra", None)  # the partitioned far-field spectra
            shared += spectra.nbytes if spectra is not None else 0
    return per_lane, shared


def variant(base: dict, spec: dict):
    return scenario_from_dict({**base, "fractional": spec})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--no-figure", action="store_true", help="skip the figure")
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args()

    base = load_scenario(SCENARIO).resolved()
    rows, series = [], {}
    for label, spec in VARIANTS:
        scenario = variant(base, spec)
        best = np.inf
        for _ in range(3):  # the first call may compile; the best of three is timed
            sim = BatchSimulation([scenario])
            start = time.perf_counter()
            records = sim.run()
            best = min(best, time.perf_counter() - start)
        summary = summarize(sim, records).iloc[0]
        per_lane, shared = state_bytes(sim)
        cost = 2 * operator_time(spec, scenario.n_steps + 1)
        rows.append((label, summary, per_lane, shared, cost, best / (scenario.n_steps + 1)))
        t = sim.t
        error = sim.ref_pos[:, 0, 2] - records["states"][:, 0, 2]
        series[label] = (t, error)
        print(f"  {label}: {best:.2f} s", flush=True)

    print()
    print(
        "| method | z ss error [m] | z overshoot [%] | u1 chattering [N/s] "
        "| u_θ chattering [N m/s] | state per lane [kB] | shared [kB] "
        "| operators [µs/step] | closed loop [µs/step] |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for label, summary, per_lane, shared, cost, loop in rows:
        print(
            f"| {label} | {summary['z_ss_error_abs']:.3g} | {summary['z_overshoot_pct']:.2f} "
            f"| {summary['u1_chattering']:.1f} | {summary['u_theta_chattering']:.1f} "
            f"| {per_lane / 1e3:.3g} | {shared / 1e3:.3g} | {cost * 1e6:.2f} | {loop * 1e6:.2f} |"
        )

    if args.json is not None:
        write_json(rows, args.json)
    if not args.no_figure:
        figure(rows, series)
        print(f"\nwrote {FIGURE.relative_to(ROOT)}")


def write_json(rows: list, path: Path) -> None:
    """The table's figures as JSON (``python -m tools.gendocs`` makes docs/results from it)."""
    import json

    variants = [
        {
            "label": label,
            **{m: float(summary[m]) for m in METRICS},
            "state_kb": per_lane / 1e3,
            "shared_kb": shared / 1e3,
            "operator_us": cost * 1e6,
            "closed_loop_us": loop * 1e6,
        }
        for label, summary, per_lane, shared, cost, loop in rows
    ]
    path.write_text(json.dumps({"variants": variants}, indent=1, ensure_ascii=False) + "\n")


def figure(rows: list, series: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.6), constrained_layout=True)
    shown = [label for label, *_ in rows if "[1e-2" not in label and "refined" not in label]
    for label in shown:
        t, error = series[label]
        style = "-" if label.startswith(("exact", "soe")) else "--" if "window" in label else "-."
        width = 2.2 if label.startswith("exact") else 1.1  # soe lies on top of it
        left.semilogy(t, np.maximum(np.abs(error), 1e-7), style, lw=width, label=label)
    left.set_xlabel("t [s]")
    left.set_ylabel("|z_ref − z| [m]")
    left.set_title("FOSMC altitude error, 2 kg design / 4 kg plant, paper_square")
    left.legend(fontsize=7, ncol=2)
    left.grid(True, which="major", alpha=0.3)
    for label, summary, per_lane, *_ in rows:
        marker = "o" if label.startswith(("exact", "soe")) else "s" if "window" in label else "^"
        right.loglog(per_lane, summary["z_ss_error_abs"], marker, ms=7)
        below = label.endswith("N = 8")  # next to N = 4: label it underneath
        right.annotate(label, (per_lane, summary["z_ss_error_abs"]), fontsize=7,
                       xytext=(5, -10 if below else 3), textcoords="offset points")  # fmt: skip
    right.set_xlabel("operator state per lane [bytes]")
    right.set_ylabel("altitude steady-state error [m]")
    right.set_title("accuracy against memory")
    right.grid(True, which="major", alpha=0.3)
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURE, dpi=110)


if __name__ == "__main__":
    main()
