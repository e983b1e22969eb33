"""Parallel efficiency of a real Dask cluster: two single-thread workers against one local thread.

The script starts a ``dask scheduler`` and two ``dask worker --nthreads 1 --nworkers 1``
processes on 127.0.0.1 (and stops them at the end, however it ends), then times the same job
run locally on one thread and on the cluster, interleaved (local, dask, dask, local, ...) so
that a change of the machine's load hits both alike::

    efficiency = T(local, 1 thread) / (2 x T(dask, 2 workers))

The job is a sweep of a FOSMC hover step (one lane per point), or with ``--tune`` a tuning run
of FOSMC's order and surface gain over a robustness set of plant masses (FOSMC rather than FBL,
which runs about 3.5 times as many lane-steps per second: its generations are mostly the
driver's bookkeeping); both run through the same runner and launcher as ``quadsim sweep`` and
``quadsim tune`` do. The workers get ``QUADSIM_NUM_THREADS=1`` and
``NUMBA_NUM_THREADS=1`` and this process's numba cache folder (``QUADSIM_CACHE_DIR``), and a
first, untimed run on each side loads the compiled loop there (it is reported as the cold
start). Besides the wall times the script reports what the efficiency is lost to: the
chunks' own compute time summed over the workers (from the manifest), the CPU time each side
spent (local: this process; dask: this process, which decorates and writes the chunks and
serialises the scenarios, the workers with their nannies, and the scheduler; read from
``/proc``), and the load average of the machine during each run. On a machine shared with other
jobs the wall times follow the load; the CPU ratio local / dask follows it less (it is the
overhead of running on the cluster, without the waits), and the workers' busy fraction (chunk
time over the cluster's wall time) says how much of the wall the cluster waited for the driver,
the scheduler or the last chunk. ``--lean`` turns Dask's background work down (:data:`LEAN`);
``--chunk-points N`` gives both sides the same chunks (by default the local run chunks by the
memory budget alone, the cluster into four chunks per worker).

For a sweep the script also times a *pair*: two local single-thread processes started together,
each on half the points, with no Dask at all. ``T(local) / (2 x T(pair))`` is what the two
cores give two independent jobs: the ceiling of any launcher on this machine (two threads of
one physical core, or two cores sharing a cache and memory bus, give less than twice one), and
``T(pair) / T(dask)`` how close the cluster comes to it.

Run::

    python benchmarks/bench_dask.py                         # sweep, 4 repeats
    python benchmarks/bench_dask.py --points 256 --duration 10 --repeats 6
    python benchmarks/bench_dask.py --tune

Prints one line per run and the efficiency range; ``--json PATH`` writes them
(``python -m tools.gendocs measure bench_dask_sweep`` and ``bench_dask_tune`` record them with
the machine, load, date and commit in docs/results/).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from bench_sweep import base as hover_step  # the sweep benchmark's FOSMC hover step

ROOT = Path(__file__).resolve().parents[1]


#: Dask settings of ``--lean``: no statistical profiler in the workers (it samples every thread
#: every 10 ms) and the system and memory monitors every few seconds instead of 0.1-0.5 s. Idle,
#: a default worker with its nanny used 0.055 of a core here, a lean one 0.038.
LEAN = {
    "DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False",
    "DASK_DISTRIBUTED__ADMIN__SYSTEM_MONITOR__INTERVAL": "5s",
    "DASK_DISTRIBUTED__WORKER__MEMORY__MONITOR_INTERVAL": "1s",
    "DASK_DISTRIBUTED__NANNY__MEMORY__MONITOR_INTERVAL": "1s",
}


def _quiet_env(lean: bool = False) -> dict[str, str]:
    """One thread everywhere: the compiled loop, numba's own pool and the BLAS (and, ``lean``,
    Dask's background work turned down: :data:`LEAN`)."""
    from quadsim.foundation.jit import cache_dir

    env = dict(os.environ)
    if lean:
        env.update(LEAN)
    env.update(
        QUADSIM_NUM_THREADS="1",
        NUMBA_NUM_THREADS="1",
        OMP_NUM_THREADS="1",
        OPENBLAS_NUM_THREADS="1",
        MKL_NUM_THREADS="1",
    )
    folder = cache_dir()
    if folder is not None:
        env["QUADSIM_CACHE_DIR"] = str(folder)  # the driver's warm cache
    return env


def group_cpu(groups: list[int]) -> float:
    """CPU time (user + system) of every live process in the process ``groups`` [s] (Linux)."""
    ticks = os.sysconf("SC_CLK_TCK")
    total = 0
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) in groups:  # pgrp; utime and stime are fields 14 and 15
            total += int(fields[11]) + int(fields[12])
    return total / ticks


@contextmanager
def loopback_cluster(workers: int, folder: Path, lean: bool = False):
    """A ``dask scheduler`` and ``workers`` single-thread ``dask worker`` processes on
    127.0.0.1; yields the scheduler file and the process groups (the scheduler's first).
    Every process is stopped on the way out."""
    dask = shutil.which("dask", path=str(Path(sys.executable).parent)) or "dask"
    scheduler_file = folder / "scheduler.json"
    log = open(folder / "cluster.log", "w")  # noqa: SIM115 - closed below
    env = _quiet_env(lean)
    common = {"env": env, "stdout": log, "stderr": subprocess.STDOUT, "start_new_session": True}
    procs = [
        subprocess.Popen(
            [
                dask,
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(scheduler_file),
            ],
            **common,
        )  # fmt: skip
    ]
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.exists():
            if time.monotonic() > deadline or procs[0].poll() is not None:
                raise RuntimeError(f"the scheduler did not start; see {folder / 'cluster.log'}")
            time.sleep(0.1)
        for _ in range(workers):
            procs.append(
                subprocess.Popen(
                    [
                        dask,
                        "worker",
                        "--scheduler-file",
                        str(scheduler_file),
                        "--nthreads",
                        "1",
                        "--nworkers",
                        "1",
                        "--host",
                        "127.0.0.1",
                        "--no-dashboard",
                    ],
                    **common,
                )  # fmt: skip
            )
        from distributed import Client

        with Client(scheduler_file=str(scheduler_file), timeout=60) as client:
            client.wait_for_workers(workers, timeout=120)
        yield scheduler_file, [proc.pid for proc in procs]
    finally:
        for proc in reversed(procs):
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in procs:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        log.close()


def sweep_job(args: argparse.Namespace):
    """The sweep, as ``run(launch, out) -> (wall s, chunk compute s, chunks)``."""
    from quadsim.experiments.sweep import SweepSpec, expand
    from quadsim.experiments.sweep_run import run_sweep
    from quadsim.schema import scenario_from_dict

    base = {**hover_step(args.duration, args.dt), "name": "bench_dask"}
    spec = SweepSpec(name="bench_dask", params={"beta": f"linspace(0.05,0.95,{args.points})"})
    plan = expand(spec, scenario_from_dict(base))
    steps = sum(s.n_steps * len(s.controllers) for s in plan.scenarios)

    def run(launch, out: Path) -> tuple[float, float, int]:
        start = time.perf_counter()
        result = run_sweep(plan, out, max_points=args.chunk_points, launch=launch)
        wall = time.perf_counter() - start
        return wall, result.manifest["chunk_time_s"], result.chunks_run

    label = (
        f"sweep: {plan.n_points} points x {plan.scenarios[0].n_steps} steps of FOSMC "
        f"({steps:,} vehicle-steps), chunks of {args.chunk_points or 'auto'} points"
    )
    return run, label


def _half(args: argparse.Namespace) -> None:
    """A process of the pair (``--half K``): the local sweep of half the points on one thread,
    run once to warm up, then again, timed, when the parent says go."""
    from quadsim.experiments.launch import LaunchSpec
    from quadsim.simulation import driver

    driver.set_threads(1)
    args.points //= 2
    run, _ = sweep_job(args)
    folder = Path(args.half_folder)
    run(LaunchSpec(), folder / f"warm-{args.half}")
    (folder / f"ready-{args.half}").touch()
    while not (folder / "go").exists():
        time.sleep(0.002)
    wall = run(LaunchSpec(), folder / f"run-{args.half}")[0]
    (folder / f"wall-{args.half}").write_text(f"{wall}\n")


def pair_run(args: argparse.Namespace, folder: Path) -> tuple[float, float, int]:
    """Two local processes at once, each on half the points (``--half``), started together:
    what the machine's two cores give two independent single-thread jobs, with no Dask. Returns
    (wall s, the two processes' own sweep times summed, 2)."""
    folder.mkdir()
    job = ["--points", str(args.points), "--duration", str(args.duration), "--dt", str(args.dt)]
    if args.chunk_points:
        job += ["--chunk-points", str(args.chunk_points)]
    procs = [
        subprocess.Popen(
            [sys.executable, __file__, *job, "--half", str(k), "--half-folder", str(folder)],
            env=_quiet_env(),
        )
        for k in range(2)
    ]
    try:
        while not all((folder / f"ready-{k}").exists() for k in range(2)):
            if any(p.poll() is not None for p in procs):
                raise RuntimeError("a process of the pair ended before it was ready")
            time.sleep(0.01)
        start = time.perf_counter()
        (folder / "go").touch()
        for proc in procs:
            proc.wait()
        wall = time.perf_counter() - start
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
    own = sum(float((folder / f"wall-{k}").read_text()) for k in range(2))
    return wall, own, 2


def tune_job(args: argparse.Namespace):
    """The tuning run, as ``run(launch, out) -> (wall s, simulation s, batches)``."""
    from quadsim.experiments.tuning import TuneSpec, build_tune, run_tune
    from quadsim.schema import scenario_from_dict

    base = {**hover_step(args.duration, args.dt), "name": "bench_tune"}
    members = args.members
    spec = TuneSpec(
        name="bench_tune",
        controller="fosmc",
        params={"beta": "linear(0.2, 0.9)", "lambda": "log(1, 20)"},
        objective="mean(z_itae)",
        robustness={"params": {"mass": f"linspace(2.5, 5, {members})"}},
        population=args.population,
        budget=args.population * members * args.generations,
        tol=0.0,
    )
    plan = build_tune(spec, scenario_from_dict(base))

    def run(launch, out: Path) -> tuple[float, float, int]:
        start = time.perf_counter()
        result = run_tune(plan, out, max_sims=args.chunk_sims, launch=launch, plot=False)
        wall = time.perf_counter() - start
        timing = result.manifest["timing"]
        return wall, timing["simulation_s"], result.manifest["batches"]

    label = (
        f"tune: {args.generations} generations of {args.population} candidates x {members} "
        f"members ({plan.base.n_steps} steps each), chunks of {args.chunk_sims or 'all'} sims"
    )
    return run, label


def _spread(values: list[float]) -> str:
    median = sorted(values)[len(values) // 2]
    listed = ", ".join(f"{v:.1%}" for v in values)
    return f"{listed} (min {min(values):.1%}, median {median:.1%}, max {max(values):.1%})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tune", action="store_true", help="a tuning run instead of a sweep")
    parser.add_argument("--points", type=int, default=512, help="sweep points")
    parser.add_argument("--duration", type=float, default=10.0, help="scenario length [s]")
    parser.add_argument("--dt", type=float, default=0.001, help="[s]")
    parser.add_argument("--chunk-points", type=int, default=None, help="sweep: points/chunk")
    parser.add_argument("--population", type=int, default=16, help="tune: candidates")
    parser.add_argument("--members", type=int, default=4, help="tune: robustness members")
    parser.add_argument("--generations", type=int, default=6, help="tune: generations")
    parser.add_argument("--chunk-sims", type=int, default=16, help="tune: simulations/chunk")
    parser.add_argument("--repeats", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2, help="Dask workers (1 thread each)")
    parser.add_argument("--lean", action="store_true", help="Dask's background work turned down")
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    parser.add_argument("--half", type=int, help=argparse.SUPPRESS)  # a process of the pair
    parser.add_argument("--half-folder", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.half is not None:
        _half(args)
        return

    from quadsim.experiments.launch import LaunchSpec
    from quadsim.simulation import driver

    driver.set_threads(1)  # the local reference: one thread
    run, label = (tune_job if args.tune else sweep_job)(args)
    print(label, flush=True)
    runs: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="bench-dask-") as tmp:
        tmp_path = Path(tmp)
        with loopback_cluster(args.workers, tmp_path, args.lean) as (scheduler_file, groups):
            dask = LaunchSpec("dask", scheduler_file=str(scheduler_file), timeout=30)
            local = LaunchSpec()
            cold = {}
            for name, launch in (("local", local), ("dask", dask)):
                cold[name] = run(launch, tmp_path / f"cold-{name}")[0]
            print(f"cold start (first run, untimed): local {cold['local']:.2f} s, "
                  f"dask {cold['dask']:.2f} s", flush=True)  # fmt: skip
            order = [("local", local), ("dask", dask)]
            if not args.tune:  # a tuning run cannot be split in two independent halves
                order.append(("pair", None))
            for rep in range(args.repeats):
                for name, launch in order if rep % 2 == 0 else order[::-1]:
                    load = os.getloadavg()[0]
                    cpu = time.process_time()
                    scheduler_cpu, workers_cpu = group_cpu(groups[:1]), group_cpu(groups[1:])
                    if name == "pair":
                        wall, compute, pieces = pair_run(args, tmp_path / f"pair-{rep}")
                    else:
                        wall, compute, pieces = run(launch, tmp_path / f"{name}-{rep}")
                    entry = {
                        "repeat": rep,
                        "executor": name,
                        "wall_s": round(wall, 3),
                        "compute_s": round(compute, 3),
                        "pieces": pieces,
                        "driver_cpu_s": round(time.process_time() - cpu, 3),
                        "scheduler_cpu_s": round(group_cpu(groups[:1]) - scheduler_cpu, 3),
                        "workers_cpu_s": round(group_cpu(groups[1:]) - workers_cpu, 3),
                        "load_before": round(load, 2),
                        "load_after": round(os.getloadavg()[0], 2),
                    }
                    runs.append(entry)
                    print(
                        f"repeat {rep} {name:>5}: wall {wall:6.2f} s, compute {compute:6.2f} s "
                        f"in {pieces} piece(s); CPU: driver {entry['driver_cpu_s']:.2f} s, "
                        f"workers {entry['workers_cpu_s']:.2f} s, scheduler "
                        f"{entry['scheduler_cpu_s']:.2f} s; load {load:.1f} -> "
                        f"{entry['load_after']:.1f}",
                        flush=True,
                    )
    efficiencies, cpu_ratios, busy = [], [], []
    for rep in range(args.repeats):
        by = {r["executor"]: r for r in runs if r["repeat"] == rep}
        efficiencies.append(by["local"]["wall_s"] / (args.workers * by["dask"]["wall_s"]))
        # How much of the cluster's wall time its workers spent inside chunks.
        busy.append(by["dask"]["compute_s"] / (args.workers * by["dask"]["wall_s"]))
        # The CPU the job cost on each side: the local run is the driver's; the cluster's is
        # the driver's, the workers' (nannies included) and the scheduler's.
        dask_cpu = sum(by["dask"][k] for k in ("driver_cpu_s", "workers_cpu_s", "scheduler_cpu_s"))
        cpu_ratios.append(by["local"]["driver_cpu_s"] / dask_cpu)
    print(f"efficiency T(local, 1 thread) / ({args.workers} x T(dask, {args.workers} workers)): "
          + _spread(efficiencies))  # fmt: skip
    print("CPU of the job, local / dask (driver + workers + scheduler): " + _spread(cpu_ratios))
    if not args.tune:  # (a tuning run's "compute" is the driver's simulation phase)
        print("workers busy (chunk time / (workers x wall)): " + _spread(busy))
    ceiling, of_ceiling = [], []
    if not args.tune:
        for rep in range(args.repeats):
            wall = {r["executor"]: r["wall_s"] for r in runs if r["repeat"] == rep}
            ceiling.append(wall["local"] / (2 * wall["pair"]))
            of_ceiling.append(wall["pair"] / wall["dask"])
        print("two independent processes, T(local) / (2 x T(pair)): " + _spread(ceiling))
        print("dask against them, T(pair) / T(dask): " + _spread(of_ceiling))
    if args.json is not None:
        record = {
            "job": label,
            "workers": args.workers,
            "dask_settings": LEAN if args.lean else "defaults",
            "cold_start_s": {k: round(v, 3) for k, v in cold.items()},
            "runs": runs,
            "efficiency": [round(e, 4) for e in efficiencies],
            "cpu_ratio": [round(e, 4) for e in cpu_ratios],
            "workers_busy": [round(e, 4) for e in busy],
            "pair_efficiency": [round(e, 4) for e in ceiling],
            "dask_of_pair": [round(e, 4) for e in of_ceiling],
        }
        args.json.write_text(json.dumps(record, indent=1) + "\n")


if __name__ == "__main__":
    main()
