"""What exact fractional memory costs a bare compiled loop: the floor's FOSMC proxy with its
64-lag Grünwald–Letnikov sums, and the same loop with the exact sums over the whole history.

Usage::

    python benchmarks/floor_exact_memory.py [--lanes 4096] [--steps 500] [--repeats 5]

``../shared/tools/numba_floor.py`` times a bare compiled per-lane loop of quadsim's per-step
work: a 12-state plant, RK4 with held inputs, a PD-type law and, for its FOSMC proxy, eight dot
products of length 64 standing for the GL near fields (a 64-sample ring per channel). The
operators of quadsim's FOSMC are exact: sample n sums all n + 1 lags of its channel's history,
whatever the method that orders the work (``partitioned``: the same products as the direct sum,
reordered). This script runs the floor's loop three ways, in one process and interleaved, on all
threads:

* ``pd``: the law without memory (the floor's PD figure);
* ``proxy``: eight 64-lag sums per step, a ring of 64 samples per channel (the floor's proxy);
* ``exact``: eight sums over lags 0..n, the whole history per channel, in order (the exact
  operator summed directly: the products any exact method makes; the partitioned method's far
  field reorders these sums, and an FFT of a few hundred samples measured no faster, see
  ``quadsim.fractional.compiled.LOOP_SEGMENT``);
* ``exact_simd``: the same sums with their additions reordered into SIMD partial sums, as
  quadsim's operators sum them (``fastmath={"reassoc"}``), the proxy's sums left in order.

It prints vehicle-steps/s of each and each exact kind over the proxy: what a bare loop with
exact memory reaches of the proxy without an asymptotically cheaper convolution. Nothing of
quadsim is imported; the plant, law and weights are the floor's.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numba as nb
import numpy as np
from numba import njit, prange

PROXY_LAGS = 64
CHANNELS = 8


@njit(inline="always")
def _deriv(x, u, m, out):
    g = 9.8
    kt = 0.01
    kr = 0.012
    ix = 1.2416
    iy = 1.2416
    iz = 2.4832
    sf, cf = np.sin(x[6]), np.cos(x[6])
    st, ct = np.sin(x[7]), np.cos(x[7])
    sp, cp = np.sin(x[8]), np.cos(x[8])
    p, q, r = x[9], x[10], x[11]
    out[0] = x[3]
    out[1] = x[4]
    out[2] = x[5]
    out[3] = u[0] / m * (cf * st * cp + sf * sp) - kt / m * x[3]
    out[4] = u[0] / m * (cf * st * sp - sf * cp) - kt / m * x[4]
    out[5] = u[0] / m * cf * ct - kt / m * x[5] - g
    out[6] = p + (q * sf + r * cf) * st / ct
    out[7] = q * cf - r * sf
    out[8] = (q * sf + r * cf) / ct
    out[9] = ((iy - iz) * q * r - kr * p + u[1]) / ix
    out[10] = ((iz - ix) * p * r - kr * q + u[2]) / iy
    out[11] = ((ix - iy) * p * q - kr * r + u[3]) / iz


@njit(fastmath={"reassoc"}, nogil=True)
def _dot_reassoc(w, row, n):
    """sum_{j<=n} w_j row_{n-j}, its additions reordered into SIMD partial sums (as quadsim's
    near and far fields are, quadsim.fractional.compiled._near4); not inlined, so that the
    flag applies."""
    s = 0.0
    for j in range(n + 1):
        s += w[j] * row[n - j]
    return s


@njit(parallel=True, fastmath=False)
def _run(states, masses, n_steps, dt, memory):
    """memory 0: none; 1: the floor's 64-lag ring; 2: every lag of the whole history, summed
    in order; 3: the same sums in SIMD partial sums."""
    lanes = states.shape[0]
    length = PROXY_LAGS if memory == 1 else max(n_steps, 1)
    w = np.empty(length)
    for j in range(length):
        w[j] = 1.0 / (j + 1.0)
    for lane in prange(lanes):
        x = states[lane].copy()
        u = np.empty(4)
        k1 = np.empty(12)
        k2 = np.empty(12)
        k3 = np.empty(12)
        k4 = np.empty(12)
        y = np.empty(12)
        hist = np.zeros((CHANNELS, length))
        m = masses[lane]
        for n in range(n_steps):
            ez = 1.0 - x[2]
            ezd = -x[5]
            corr = 0.0
            if memory == 1:
                for c in range(CHANNELS):
                    hist[c, n % PROXY_LAGS] = ez + c
                    s = 0.0
                    for j in range(PROXY_LAGS):
                        s += w[j] * hist[c, (n - j) % PROXY_LAGS]
                    corr += s * 1e-9
            elif memory == 2:
                for c in range(CHANNELS):
                    hist[c, n] = ez + c
                    s = 0.0
                    for j in range(n + 1):
                        s += w[j] * hist[c, n - j]
                    corr += s * 1e-9
            elif memory == 3:
                for c in range(CHANNELS):
                    hist[c, n] = ez + c
                    corr += _dot_reassoc(w, hist[c], n) * 1e-9
            u[0] = 2.0 * (9.8 + 100.0 * ez + 20.0 * ezd + corr) / (np.cos(x[6]) * np.cos(x[7]))
            u[1] = 1.2416 * (-100.0 * x[6] - 20.0 * x[9])
            u[2] = 1.2416 * (-100.0 * x[7] - 20.0 * x[10])
            u[3] = 2.4832 * (-100.0 * x[8] - 20.0 * x[11])
            _deriv(x, u, m, k1)
            for i in range(12):
                y[i] = x[i] + 0.5 * dt * k1[i]
            _deriv(y, u, m, k2)
            for i in range(12):
                y[i] = x[i] + 0.5 * dt * k2[i]
            _deriv(y, u, m, k3)
            for i in range(12):
                y[i] = x[i] + dt * k3[i]
            _deriv(y, u, m, k4)
            for i in range(12):
                x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        states[lane] = x


KINDS = {"pd": 0, "proxy": 1, "exact": 2, "exact_simd": 3}


def measure(lanes: int, steps: int, repeats: int) -> dict:
    """Vehicle-steps/s of each kind on all threads: the median of ``repeats`` interleaved
    rounds, each timing every kind once (the best of three calls)."""
    start = np.zeros((lanes, 12))
    start[:, 6] = 0.01
    masses = np.linspace(1.5, 5.0, lanes)
    for memory in KINDS.values():
        _run(start.copy(), masses, 10, 1e-3, memory)  # compile
    rates: dict[str, list[float]] = {kind: [] for kind in KINDS}
    for _ in range(repeats):
        for kind, memory in KINDS.items():
            best = np.inf
            for _ in range(3):
                states = start.copy()
                t0 = time.perf_counter()
                _run(states, masses, steps, 1e-3, memory)
                best = min(best, time.perf_counter() - t0)
            rates[kind].append(lanes * steps / best)
    out = {
        "lanes": lanes,
        "steps": steps,
        "threads": nb.get_num_threads(),
        "vehicle_steps_per_s": {k: statistics.median(v) for k, v in rates.items()},
        "mean_lags_exact": (steps + 1) / 2,
    }
    for kind in ("exact", "exact_simd"):
        ratios = [e / p for e, p in zip(rates[kind], rates["proxy"], strict=True)]
        out[f"{kind}_over_proxy"] = _median_range(ratios)
    return out


def _median_range(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lanes", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    args = parser.parse_args()
    out = measure(args.lanes, args.steps, args.repeats)
    rates = out["vehicle_steps_per_s"]
    print(f"{args.lanes} lanes x {args.steps} steps, threads={out['threads']}")
    for kind in KINDS:
        print(f"  {kind:>5}: {rates[kind]:.3g} vehicle-steps/s")
    print(f"  exact sums: {out['mean_lags_exact']:.0f} lags on average, the proxy's {PROXY_LAGS}")
    for kind in ("exact", "exact_simd"):
        ratio = out[f"{kind}_over_proxy"]
        print(f"  {kind} / proxy: {ratio['median']:.0%} ({ratio['min']:.0%}-{ratio['max']:.0%})")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
