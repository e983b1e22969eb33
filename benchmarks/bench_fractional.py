"""Benchmarks of the fractional operators: cost per step, scaling, memory, exactness, peers.

Run from the repository root::

    .venv/bin/python benchmarks/bench_fractional.py           # full, a few minutes
    .venv/bin/python benchmarks/bench_fractional.py --quick   # reduced sizes, ~1 minute
    .venv/bin/python benchmarks/bench_fractional.py --long-direct  # also direct at 1e6 steps

BLAS is pinned to one thread before numpy is imported: the direct method is BLAS
matrix-vector products, and on a shared two-core machine a multi-threaded OpenBLAS made them
5-20x slower and erratic. Every figure is therefore single-core. Times are wall-clock
medians/means of single runs on whatever else the machine is doing; read ratios, not digits.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.special import gamma  # noqa: E402

from quadsim.fractional import (  # noqa: E402
    gl_weights,
    grunwald_letnikov,
    make_online_operator,
)

DT = 1e-3
WINDOW_LENGTH = 1000  # 1 s of memory at 1 ms
METHOD_OPTIONS = {"window": {"length": WINDOW_LENGTH}}


#: Every table printed, for ``--json``: {"title", "header", "rows"} with the printed cells.
TABLES: list[dict] = []


def print_table(title: str, header: Sequence[str], rows: Sequence[Sequence[object]]) -> None:
    """Print a fixed-width text table (Markdown-compatible)."""
    cells = [[str(c) for c in header]] + [[str(c) for c in row] for row in rows]
    TABLES.append({"title": title, "header": cells[0], "rows": cells[1:]})
    widths = [max(len(row[i]) for row in cells) for i in range(len(header))]
    print(f"\n### {title}\n")
    for k, row in enumerate(cells):
        print("| " + " | ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)) + " |")
        if k == 0:
            print("|" + "|".join("-" * (w + 2) for w in widths) + "|")


def fmt_time(seconds: float) -> str:
    if seconds < 1e-3:
        return f"{seconds * 1e6:.1f} us"
    if seconds < 1.0:
        return f"{seconds * 1e3:.2f} ms"
    return f"{seconds:.2f} s"


def term_scale(order: float, samples: np.ndarray) -> np.ndarray:
    """dt^-a sum_{j<=n} |w_j| max|x| for a single-lane signal: the round-off reference."""
    cumulative = np.cumsum(np.abs(gl_weights(order, samples.size)))
    return DT**-order * cumulative * np.abs(samples).max()


def run_timed(method: str, order, shape, samples: np.ndarray, **options):
    """Push all samples (time on the last axis); return outputs and per-step wall times."""
    n_steps = samples.shape[-1]
    op = make_online_operator(method, order, DT, shape, n_steps, **options)
    outputs = np.empty_like(samples)
    step_times = np.empty(n_steps)
    clock = time.perf_counter
    for k in range(n_steps):
        start = clock()
        outputs[..., k] = op.step(samples[..., k])
        step_times[k] = clock() - start
    return outputs, step_times, op


def bench_cost_vs_step_index(quick: bool) -> None:
    checkpoints = [10**3, 10**4, 10**5] if quick else [10**3, 10**4, 10**5, 10**6]
    direct_limit = 10**4 if quick else 10**5
    rng = np.random.default_rng(0)
    rows = []
    for method in ("direct", "partitioned", "soe", "window"):
        n_steps = min(checkpoints[-1], direct_limit) if method == "direct" else checkpoints[-1]
        samples = rng.standard_normal((1, n_steps))
        _, times, _ = run_timed(method, -0.5, (1,), samples, **METHOD_OPTIONS.get(method, {}))
        row = [method]
        for n in checkpoints:
            if n > n_steps:
                row.append("-")
                continue
            window = times[n // 2 : n]
            row.append(f"{fmt_time(window.mean())} / {fmt_time(window.max())}")
        rows.append(row)
    print_table(
        "Per-step cost vs step index n (batch 1, order -0.5): mean / max over steps [n/2, n)",
        ["method"] + [f"n = {n:.0e}" for n in checkpoints],
        rows,
    )


def bench_total_time_ratio(quick: bool, long_direct: bool) -> None:
    rng = np.random.default_rng(1)
    if long_direct:
        direct_pair = (10**5, 10**6)
    else:
        direct_pair = (10**3, 10**4) if quick else (10**4, 10**5)
    pairs = {
        "direct": direct_pair,
        "partitioned": (10**4, 10**5) if quick else (10**5, 10**6),
        "soe": (10**4, 10**5) if quick else (10**5, 10**6),
    }
    repeats = 1 if quick else 2
    rows = []
    for method, (short, long) in pairs.items():
        totals = []
        for n_steps in (short, long):
            samples = rng.standard_normal((1, n_steps))
            best = np.inf
            for _ in range(repeats):  # the fastest repeat is the least disturbed by others
                start = time.perf_counter()
                run_timed(method, -0.5, (1,), samples)
                best = min(best, time.perf_counter() - start)
            totals.append(best)
        rows.append(
            [method, f"{short:.0e}", fmt_time(totals[0]), f"{long:.0e}", fmt_time(totals[1]),
             f"{totals[1] / totals[0]:.1f}x"]
        )  # fmt: skip
    print_table(
        "Total time (construction + all steps; best of 2 in full mode), batch 1, 10x more steps",
        ["method", "N short", "time", "N long", "time", "ratio"],
        rows,
    )


def bench_cost_vs_batch(quick: bool) -> None:
    n_steps = 2000 if quick else 10**4
    batches = [1, 16, 256, 4096]
    direct_max_batch = 16 if quick else 256
    rng = np.random.default_rng(2)
    rows = []
    cases = [(m, False) for m in ("direct", "partitioned", "soe", "window")]
    cases += [("partitioned", True), ("soe", True)]
    for method, per_lane in cases:
        label = f"{method}, per-lane orders" if per_lane else method
        row_time, row_memory = [label], [label]
        for batch in batches:
            if method == "direct" and batch > direct_max_batch:
                row_time.append("-")
                row_memory.append(f"{batch * n_steps * 8 / 1e6:.1f} MB*")
                continue
            samples = rng.standard_normal((batch, n_steps))
            # Per-lane: every lane its own order (a sweep over orders), the worst case.
            order = np.linspace(-0.95, 0.95, batch) if per_lane else -0.5
            _, times, op = run_timed(
                method, order, (batch,), samples, **METHOD_OPTIONS.get(method, {})
            )
            row_time.append(f"{fmt_time(times.mean())}")
            row_memory.append(f"{op.nbytes / 1e6:.2f} MB")
        rows.append(row_time)
        rows.append([f"  memory ({label})"] + row_memory[1:])
    print_table(
        f"Mean per-step cost vs number of lanes (batch x channels), N = {n_steps} steps, order "
        "-0.5 unless per-lane; memory = nbytes (* estimated, not run)",
        ["method"] + [f"B = {b}" for b in batches],
        rows,
    )


def bench_near_field(quick: bool) -> None:
    n_steps = 2 * 10**4 if quick else 10**5
    rng = np.random.default_rng(3)
    rows = []
    for batch in (1, 256):
        samples = rng.standard_normal((batch, n_steps))
        row = [f"B = {batch}"]
        for near_field in (16, 32, 64, 128, 256):
            _, times, _ = run_timed("partitioned", -0.5, (batch,), samples, near_field=near_field)
            row.append(fmt_time(times.mean()))
        rows.append(row)
    print_table(
        f"partitioned: mean per-step cost vs near_field, N = {n_steps}",
        ["batch", "16", "32", "64 (default)", "128", "256"],
        rows,
    )


def bench_exactness(quick: bool) -> None:
    n_steps = 2 * 10**4 if quick else 10**5
    rng = np.random.default_rng(4)
    t = DT * np.arange(n_steps)
    signals = {
        "random": rng.standard_normal(n_steps),
        "sgn": np.sign(np.sin(2 * np.pi * 1.3 * t + 0.4)),
        "smooth": np.sin(2 * np.pi * 0.7 * t) + 0.3 * t,
    }
    rows = []
    for kind, signal in signals.items():
        samples = signal[None, :]
        for order in (-0.95, -0.5, 0.5, 0.95):
            direct, _, _ = run_timed("direct", order, (1,), samples)
            scale = term_scale(order, signal)
            errors = []
            for method in ("partitioned", "soe"):
                values, _, _ = run_timed(method, order, (1,), samples)
                errors.append(f"{(np.abs(values[0] - direct[0]) / scale).max():.1e}")
            rows.append([kind, order, *errors])
    print_table(
        f"Max |method - direct| / (dt^-a sum_j<=n |w_j| max|x|) over N = {n_steps} steps, batch 1",
        ["signal", "order", "partitioned", "soe (tol 1e-10)"],
        rows,
    )


def bench_offline(quick: bool) -> None:
    try:
        import differint.differint as differint
    except ImportError:  # optional peer (pip install differint==1.0.0)
        differint = None
    sizes = [10**3, 10**4] if quick else [10**3, 10**4, 10**5]
    order = 0.5
    rows = []
    for n in sizes:
        t = np.linspace(0.0, 1.0, n)  # n even: differint's GL keeps its last point
        dt = t[1]
        x = t**2
        exact_last = 2.0 / gamma(3.0 - order) * t[-1] ** (2.0 - order)

        def timed(function: Callable[[], np.ndarray]) -> tuple[np.ndarray, float]:
            start = time.perf_counter()
            value = function()
            return value, time.perf_counter() - start

        ours, t_ours = timed(lambda x=x, dt=dt: grunwald_letnikov(x, order, dt))
        weights = gl_weights(order, n)
        numpy_direct, t_numpy = timed(
            lambda x=x, dt=dt, w=weights: dt**-order * np.convolve(w, x)[: len(x)]
        )
        scale = dt**-order * np.abs(weights).sum() * np.abs(x).max()
        agreement = np.abs(ours - numpy_direct).max() / scale
        row = [n, fmt_time(t_ours), fmt_time(t_numpy), f"{agreement:.1e}",
               f"{abs(ours[-1] - exact_last):.1e}"]  # fmt: skip
        if differint is not None:
            theirs, t_theirs = timed(lambda x=x, n=n: differint.GL(order, x, 0.0, 1.0, n))
            wrong = np.abs(theirs - ours) > 1e-9 * np.abs(ours).max()
            _, t_point = timed(lambda x=x, n=n: differint.GLpoint(order, x, 0.0, 1.0, n))
            row += [
                fmt_time(t_theirs),
                f"{wrong.sum()} / {n}",
                f"{abs(theirs[-1] - ours[-1]) / scale:.1e}",
                fmt_time(t_point),
            ]
        else:
            row += ["n/a"] * 4
        rows.append(row)
    print_table(
        "Offline D^0.5 of t^2 on [0, 1], all n points: grunwald_letnikov vs numpy direct "
        "(np.convolve) vs differint 1.0.0",
        ["n", "ours (FFT)", "numpy direct", "|ours-direct|/scale", "ours err @1",
         "differint GL", "GL wrong pts", "GL last pt diff", "GLpoint (1 pt)"],
        rows,
    )  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="reduced sizes (about a minute)")
    parser.add_argument(
        "--long-direct",
        action="store_true",
        help="time the direct method for 1e5 and 1e6 steps (adds a few minutes)",
    )
    parser.add_argument("--json", type=Path, help="also write the tables to this JSON file")
    args = parser.parse_args()
    print(
        f"# bench_fractional ({'quick' if args.quick else 'full'}): Python "
        f"{platform.python_version()}, numpy {np.__version__}, {platform.machine()}, "
        f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}"
    )
    bench_cost_vs_step_index(args.quick)
    bench_total_time_ratio(args.quick, args.long_direct)
    bench_cost_vs_batch(args.quick)
    bench_near_field(args.quick)
    bench_exactness(args.quick)
    bench_offline(args.quick)
    if args.json is not None:
        mode = "quick" if args.quick else "full"
        args.json.write_text(json.dumps({"mode": mode, "tables": TABLES}, indent=1) + "\n")


if __name__ == "__main__":
    main()
