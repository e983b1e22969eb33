"""Compile time: cold and re-edit ``quadsim run`` per scenario, and where a loop's compile goes.

Usage::

    python benchmarks/bench_compile.py                  # all three parts below, one invocation
    python benchmarks/bench_compile.py --part runs      # cold and warm `quadsim run`
    python benchmarks/bench_compile.py --part edit      # re-run after editing a plugin's law
    python benchmarks/bench_compile.py --part passes    # per controller type: numba's passes
    python benchmarks/bench_compile.py --part inlining  # what inlining costs, and buys
    python benchmarks/bench_compile.py --part targets --against CHECKOUT --json PATH
        # runs and edit of this checkout and of another, in turn, written to PATH

``runs``
    ``quadsim run SCENARIO`` as a subprocess, first with a fresh temporary numba cache (cold:
    every loop compiles), then again with that cache (warm: every loop loads); the difference
    is what compilation costs a first-time user.
``edit``
    The super-twisting example plugin, copied into a temporary folder and installed there (a
    module on ``PYTHONPATH`` and its metadata): a cold run of ``stsmc_hover.yaml``, then the
    same run after appending a statement to the law (what an author does between runs), then
    a warm run.
``passes``
    In this process, with a fresh cache: the compile of each built-in type's loop (and of a
    loop whose law only writes its outputs, the share every type pays), split into numba's
    own passes (``pipeline_times``) and the time under LLVM's lock; the loops' signatures
    (one per type: the hardware blocks are run-time branches of one loop, not variants).
``inlining``
    Copies of quadsim in which the shared helpers (plant, RK stages, rotors, sensors, cascade)
    and the fractional step are compiled once and called instead of inlined into every
    type's loop: the compile CPU time per type, and the loop's CPU time per vehicle-step
    (one thread), each variant in its own process, in turn.

Compile time depends on the machine's load: figures measured while other work shares the
cores are marked so in ``docs/benchmarks.md``; compare figures of one invocation only. To
measure another checkout, put it first: ``PYTHONPATH=/path/to/checkout python
benchmarks/bench_compile.py`` (every command runs in a scratch folder, so this checkout does
not shadow it; the script prints which quadsim it measured).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("scenarios/paper_square.yaml", "scenarios/os4_rotors_sensors.yaml")
EXAMPLE = ROOT / "examples" / "plugins"


class Timing(NamedTuple):
    """Wall time and CPU time (user + system, the process and its threads) [s]."""

    wall: float
    cpu: float

    def __sub__(self, other: Timing) -> Timing:
        return Timing(self.wall - other.wall, self.cpu - other.cpu)

    def __format__(self, spec: str) -> str:
        return format(f"{self.wall:.1f} ({self.cpu:.1f})", spec)


def _run(args: list[str], env: dict[str, str], cwd: Path) -> Timing:
    """Wall and CPU time of one ``quadsim`` command (a failure ends the benchmark).

    Compilation runs on one thread at a time (numba's compiler lock), so on a quiet machine
    its CPU time is its wall time; on a shared one the CPU time is the steadier figure. ``cwd``
    is a scratch folder, not the checkout: ``python -m`` puts the working directory first on
    the path, which would shadow a quadsim given on ``PYTHONPATH`` (another checkout measured
    with this script).
    """
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "quadsim", *args], env=env, cwd=cwd,
                          capture_output=True, text=True)  # fmt: skip
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"quadsim {' '.join(args)} failed:\n{done.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return Timing(wall, cpu)


def _env(cache: Path, checkout: Path | None = None, first: str = "") -> dict[str, str]:
    """The environment of a measured command: its own numba cache, and ``first`` then
    ``checkout`` ahead of the inherited ``PYTHONPATH``."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["QUADSIM_CACHE_DIR"] = str(cache)
    path = [first, str(checkout) if checkout else "", os.environ.get("PYTHONPATH", "")]
    if any(path[:2]):
        env["PYTHONPATH"] = os.pathsep.join(p for p in path if p)
    return env


def _seconds(t: Timing) -> dict[str, float]:
    return {"wall_s": round(t.wall, 2), "cpu_s": round(t.cpu, 2)}


def runs(scratch: Path, checkout: Path | None = None) -> dict:
    print("cold and warm `quadsim run` (fresh numba cache per scenario): wall (CPU) [s]")
    print(f"{'scenario':<36} {'cold':>14} {'warm':>12} {'compile (cold - warm)':>22}")
    found = {}
    for scenario in SCENARIOS:
        cache = Path(tempfile.mkdtemp(prefix="cache-", dir=scratch))
        out = scratch / "out"
        args = ["run", str(ROOT / scenario), "--quiet", "--out", str(out)]
        cold = _run(args, _env(cache, checkout), scratch)
        warm = _run(args, _env(cache, checkout), scratch)
        print(f"{scenario:<36} {cold:>14} {warm:>12} {cold - warm:>22}")
        shutil.rmtree(out, ignore_errors=True)
        found[scenario] = {"cold": _seconds(cold), "warm": _seconds(warm)}
    return found


def _install_example(site: Path) -> Path:
    """The example plugin's package and metadata in ``site``; returns the law's module."""
    package = site / "quadsim_stsmc"
    shutil.copytree(EXAMPLE / "quadsim-stsmc" / "src" / "quadsim_stsmc", package)
    info = site / "quadsim_stsmc-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: quadsim-stsmc\nVersion: 0.1.0\n")
    (info / "entry_points.txt").write_text(
        "[quadsim.controllers]\nstsmc = quadsim_stsmc.controller:SuperTwisting\n"
    )
    return package / "controller.py"


def edit(scratch: Path, checkout: Path | None = None) -> dict:
    site = Path(tempfile.mkdtemp(prefix="site-", dir=scratch))
    law = _install_example(site)
    cache = Path(tempfile.mkdtemp(prefix="cache-", dir=scratch))
    env = _env(cache, checkout, first=str(site))
    args = ["run", str(EXAMPLE / "stsmc_hover.yaml"), "--quiet", "--out", str(scratch / "out")]
    cold = _run(args, env, scratch)
    # An edit of the law's body: the loop of stsmc must compile again, FOSMC's not.
    text = law.read_text()
    marker = "    correction = work[0:4]"
    assert marker in text
    law.write_text(text.replace(marker, "    scale = 1.0\n" + marker, 1))
    edited = _run(args, env, scratch)
    warm = _run(args, env, scratch)
    print("`quadsim run examples/plugins/stsmc_hover.yaml` (stsmc + fosmc): wall (CPU) [s]")
    print(f"  cold {cold}, after editing the stsmc law {edited}, warm {warm} "
          f"(re-edit compile {edited - warm})")  # fmt: skip
    return {"cold": _seconds(cold), "edited": _seconds(edited), "warm": _seconds(warm)}


PASSES = textwrap.dedent(
    """
    import json, sys, time
    from quadsim.controllers import registry
    from quadsim.schema import scenario_from_dict
    from quadsim.simulation import loop
    from quadsim.simulation.batch import simulate

    presets = sys.argv[1].split(",")
    base = {"name": "compile", "duration": 0.01, "dt": 0.001, "vehicle": "paper_2kg",
            "trajectory": {"type": "hover", "position": [0, 0, 1]},
            "output": {"timeseries": False}}
    if "outputs_only" in presets:  # a law that writes its outputs and nothing else
        from typing import Literal
        import numpy as np
        from pydantic import Field
        from quadsim.controllers import Controller, ControllerSpecBase
        from quadsim.controllers.base import label_field
        from quadsim.jit import jit

        class OutputsOnlySpec(ControllerSpecBase):
            type: Literal["outputs_only"] = Field(description="controller type")
            name: str = label_field("outputs_only")

        @jit
        def outputs_only(params, state, signals, ops, lane, k, u, diag, work):
            for c in range(4):
                u[c] = 0.0

        class OutputsOnly(Controller):
            type = "outputs_only"
            spec = OutputsOnlySpec
            law = outputs_only

            @classmethod
            def params(cls, specs, design, dt):
                return np.zeros((len(specs), 1))

        registry.register(OutputsOnly)
        presets[presets.index("outputs_only")] = {"type": "outputs_only"}
    rows = []
    for preset in presets:
        scenario = scenario_from_dict({**base, "controllers": [preset]})
        cls = registry.get(scenario.controllers[0].type)
        start, cpu = time.perf_counter(), time.process_time()
        simulate(scenario)
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu
        dispatcher = loop.compiled_loop(cls)
        meta = dispatcher.get_metadata(dispatcher.signatures[0])
        passes = {k.split("_", 1)[1]: v.init + v.run + v.finalize
                  for k, v in meta["pipeline_times"]["nopython"].items()}
        rows.append({"preset": str(preset.get("type") if isinstance(preset, dict) else preset),
                     "wall": wall, "cpu": cpu, "llvm": meta["timers"]["llvm_lock"],
                     "compiler": meta["timers"]["compiler_lock"], "passes": passes,
                     "signatures": len(dispatcher.signatures)})
    print(json.dumps(rows))
    """
)


def passes(scratch: Path) -> list[dict]:
    presets = ["outputs_only", "fbl_paper", "smc_classical", "pid", "fosmc_paper", "fopid",
               "robust_fosmc", "adaptive_fosmc", "ft_fosmc"]  # fmt: skip
    cache = Path(tempfile.mkdtemp(prefix="cache-", dir=scratch))
    script = scratch / "compile_passes.py"
    script.write_text(PASSES)
    done = subprocess.run([sys.executable, str(script), ",".join(presets)], env=_env(cache),
                          cwd=scratch, capture_output=True, text=True)  # fmt: skip
    if done.returncode != 0:
        raise SystemExit(done.stderr)
    rows = json.loads(done.stdout.strip().splitlines()[-1])
    top = ("native_lowering", "inline_inlinables", "nopython_type_inference",
           "nopython_rewrites", "reconstruct_ssa")  # fmt: skip
    print(
        "first simulate() of each type in one process, fresh cache [s]: CPU time, wall time, "
        "numba's own timers (wall: under numba's compiler lock, under LLVM's, per pass); "
        "outputs_only is a law that only writes u, the loop every type compiles around its law "
        "(its row also pays what a process compiles once)"
    )
    print(
        f"{'preset':<16} {'cpu':>6} {'wall':>6} {'numba':>6} {'llvm':>6} "
        + " ".join(f"{name[:16]:>16}" for name in top)
        + f" {'signatures':>10}"
    )
    for row in rows:
        print(f"{row['preset']:<16} {row['cpu']:>6.1f} {row['wall']:>6.1f} {row['compiler']:>6.1f} "
              f"{row['llvm']:>6.1f} "
              + " ".join(f"{row['passes'].get(name, 0.0):>16.2f}" for name in top)
              + f" {row['signatures']:>10}")  # fmt: skip
    return rows


#: Decorators the ``inlining`` part rewrites: the shared helpers every loop inlines, and the
#: fractional step each operator of a law inlines.
HELPERS = {
    "plant/model.py": ("attitude_trig", "plant_derivative_trig"),
    "plant/integrators.py": ("stage_state", "combine"),
    "plant/rotors.py": ("mix_one", "rotor_command", "rotor_speed_at"),
    "plant/sensors.py": ("sensor_measure",),
    "controllers/base.py": ("cascade_signals", "attitude_command", "filter_update"),
}
STEP = {"fractional/compiled.py": ("step4",)}

COMPILE_AND_RUN = textwrap.dedent(
    """
    import os, sys, time
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    import numpy as np
    from quadsim.schema import scenario_from_dict
    from quadsim.simulation import driver
    from quadsim.simulation.batch import BatchSimulation, simulate

    def batch(controller, n, steps):
        return [scenario_from_dict({"name": "b", "duration": steps * 0.001, "dt": 0.001,
                "vehicle": "paper_2kg", "plant": {"mass": float(m)},
                "trajectory": {"type": "hover", "position": [0, 0, 1], "step": {"time": 0.2,
                "position": [0.5, 0.0, 1.5], "transition_time": 0.5}},
                "controllers": [controller], "output": {"timeseries": False}})
                for m in np.linspace(1.5, 5.0, n)]

    driver.set_threads(1)
    compiled, ns = [], []
    for controller in sys.argv[1].split(","):
        start = time.process_time()
        simulate(batch(controller, 1, 10))
        compiled.append(time.process_time() - start)
    for controller in sys.argv[2].split(","):
        scenarios, cpus = batch(controller, 256, 1000), []
        for _ in range(5):
            sim = BatchSimulation(scenarios)
            start = time.process_time()
            sim.run()
            cpus.append(time.process_time() - start)
        ns.append(1e9 * min(cpus) / (256 * 1000))
    print(" ".join(f"{c:.1f}" for c in compiled), "|", " ".join(f"{n:.0f}" for n in ns))
    """
)


def _variant(scratch: Path, name: str, decorators: dict) -> Path:
    """A copy of quadsim whose listed ``@jit(inline="always")`` functions are compiled on their
    own and called (``@jit(nogil=True, _nrt=False)``, as the far-field blocks already are)."""
    folder = scratch / name
    shutil.copytree(ROOT / "quadsim", folder / "quadsim")
    shutil.copytree(ROOT / "configs", folder / "configs")
    for path, names in decorators.items():
        module = folder / "quadsim" / path
        text = module.read_text()
        for function in names:
            old = f'@jit(inline="always")\ndef {function}('
            assert old in text, (path, function)
            text = text.replace(old, f"@jit(nogil=True, _nrt=False)\ndef {function}(")
        module.write_text(text)
    return folder


def inlining(scratch: Path) -> None:
    compile_types = ["fbl_paper", "smc_classical", "pid", "fosmc_paper", "robust_fosmc"]
    loop_types = ["fbl_paper", "fosmc_paper"]
    variants = {
        "inlined (as shipped)": None,
        "step4 called": _variant(scratch, "step", STEP),
        "helpers + step4 called": _variant(scratch, "helpers", {**HELPERS, **STEP}),
    }
    script = scratch / "compile_and_run.py"
    script.write_text(COMPILE_AND_RUN)
    print(
        "inlined or called: CPU time of each type's first simulate() in one process (fresh "
        "cache; the os4 scenario's types) [s], and of the loop, one thread, 256 lanes x 1000 "
        "steps, best of 5 [ns per vehicle-step]; variants measured in turn, twice"
    )
    print(
        f"{'variant':<24} "
        + " ".join(f"{t.split('_')[0]:>7}" for t in compile_types)
        + f" {'sum':>6} | "
        + " ".join(f"{t.split('_')[0]:>7}" for t in loop_types)
    )
    for _ in range(2):
        for name, folder in variants.items():
            env = _env(Path(tempfile.mkdtemp(prefix="cache-", dir=scratch)))
            if folder is not None:
                env["PYTHONPATH"] = os.pathsep.join(
                    p for p in (str(folder), os.environ.get("PYTHONPATH", "")) if p
                )
            done = subprocess.run(
                [sys.executable, str(script), ",".join(compile_types), ",".join(loop_types)],
                env=env, cwd=scratch, capture_output=True, text=True,
            )  # fmt: skip
            if done.returncode != 0:
                raise SystemExit(done.stderr)
            compiled, ns = done.stdout.strip().splitlines()[-1].split("|")
            seconds = [float(v) for v in compiled.split()]
            print(
                f"{name:<24} "
                + " ".join(f"{v:>7.1f}" for v in seconds)
                + f" {sum(seconds):>6.1f} | "
                + " ".join(f"{v:>7}" for v in ns.split())
            )


def _which(scratch: Path, checkout: Path | None) -> dict[str, str]:
    """The quadsim a command in ``scratch`` imports, and its checkout's commit."""
    probe = [sys.executable, "-c", "import quadsim; print(quadsim.__file__)"]
    env = _env(scratch, checkout)
    where = subprocess.run(probe, cwd=scratch, env=env, capture_output=True, text=True)
    folder = Path(where.stdout.strip()).parent
    commit = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=folder,
                            capture_output=True, text=True).stdout.strip()  # fmt: skip
    return {"quadsim": str(folder), "commit": commit or "unknown"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--part", choices=("runs", "edit", "passes", "inlining", "targets", "all"),
                        default="all", help="targets: runs and edit")  # fmt: skip
    parser.add_argument("--against", type=Path, default=None,
                        help="another checkout: its runs and edit measured in turn")  # fmt: skip
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    args = parser.parse_args()
    found: dict = {}
    with tempfile.TemporaryDirectory(prefix="quadsim-compile-") as folder:
        scratch = Path(folder)
        sides = {"this": None} | ({"against": args.against.resolve()} if args.against else {})
        for side, checkout in sides.items():
            found[side] = _which(scratch, checkout)
            print(f"{side}: quadsim {found[side]['quadsim']} (commit {found[side]['commit']})")
        print(f"cpus usable: {len(os.sched_getaffinity(0))}, load average "
              f"{os.getloadavg()[0]:.2f} at start")  # fmt: skip
        for side, checkout in sides.items():  # in turn: the load changes alike for both
            if args.part in ("runs", "targets", "all"):
                print(f"-- {side}")
                found[side]["runs"] = runs(scratch, checkout)
            if args.part in ("edit", "targets", "all"):
                found[side]["edit"] = edit(scratch, checkout)
        if args.part in ("passes", "all"):
            found["this"]["passes"] = passes(scratch)
        if args.part in ("inlining", "all"):
            inlining(scratch)
        print(f"load average {os.getloadavg()[0]:.2f} at the end")
    if args.json is not None:
        args.json.write_text(json.dumps(found, indent=1) + "\n")


if __name__ == "__main__":
    main()
