"""Module structure: imports point one way, and start-up imports only what a command needs."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "quadsim"


def _import_graph() -> dict[str, set[str]]:
    """Static import graph of quadsim's modules (deferred imports count too)."""
    modules: dict[str, set[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        if is_package:
            parts = parts[:-1]
        here = parts if is_package else parts[:-1]
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = here[: len(here) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                deps.add(target)
                deps.update(f"{target}.{alias.name}" for alias in node.names)
            elif isinstance(node, ast.Import):
                deps.update(alias.name for alias in node.names)
        modules[".".join(parts)] = deps

    # A package's __init__ re-exporting its own submodules is not a dependency cycle.
    def own(m: str, d: str) -> bool:
        return d in modules and d != m and not d.startswith(m + ".") and d != "quadsim"

    return {m: {d for d in deps if own(m, d)} for m, deps in modules.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    found, state, stack = [], {}, []

    def visit(module: str) -> None:
        state[module] = 1
        stack.append(module)
        for dep in sorted(graph[module]):
            if state.get(dep) == 1:
                found.append([*stack[stack.index(dep) :], dep])
            elif dep not in state:
                visit(dep)
        stack.pop()
        state[module] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module)
    return found


def test_no_import_cycle_among_quadsim_modules():
    assert _cycles(_import_graph()) == []


#: The layers of the package, lowest first: a module may import its own layer and those below.
LAYERS = (
    "foundation",
    "plant",
    "fractional",
    "controllers",
    "schema",
    "simulation",
    "experiments",
    "results",
    "gate",
    "cli",
)
#: Public import paths kept for plugins and users; quadsim's own layers import the real modules.
SHIMS = ("quadsim.jit", "quadsim.model", "quadsim.errors", "quadsim.io", "quadsim.schema.common")


def _layer(module: str) -> int | None:
    parts = module.split(".")
    return LAYERS.index(parts[1]) if len(parts) > 1 and parts[1] in LAYERS else None


def test_every_module_belongs_to_a_layer_or_is_public_api():
    top = {m for m in _import_graph() if _layer(m) is None}
    # The package itself, its command entry point, the shims and the public testing kit.
    allowed = {"quadsim", "quadsim.__main__", "quadsim.testing", *SHIMS}
    top = {m for m in top if not m.startswith("quadsim.testing.")}  # the kit's own modules
    assert top <= allowed, f"modules outside the layer folders: {sorted(top - allowed)}"


def test_imports_point_down_the_layers():
    graph = _import_graph()
    upward = [
        f"{module} -> {dep}"
        for module, deps in graph.items()
        if (here := _layer(module)) is not None and module not in SHIMS
        for dep in deps
        if (there := _layer(dep)) is not None and there > here
    ]
    assert not upward, "imports that point up a layer:\n" + "\n".join(sorted(upward))


def test_layers_do_not_import_the_shims():
    graph = _import_graph()
    through = [
        f"{module} -> {dep}"
        for module, deps in graph.items()
        if _layer(module) is not None and module not in SHIMS
        for dep in deps
        if dep in SHIMS or any(dep.startswith(s + ".") for s in SHIMS)
    ]
    assert not through, "import the real module, not its public path:\n" + "\n".join(through)


#: The simulation's modules, lowest first: each imports only those before it (the metrics'
#: settings and the records under the online metrics, under the loop, under its threaded driver,
#: under the tables and the memory estimate, under the batch).
SIMULATION_ORDER = ("metric_settings", "records", "online_metrics", "metrics", "loop", "driver",
                    "summary", "timeseries", "memory", "batch")  # fmt: skip


def test_the_simulation_modules_point_one_way():
    graph = _import_graph()
    for i, name in enumerate(SIMULATION_ORDER):
        above = [f"quadsim.simulation.{m}" for m in SIMULATION_ORDER[i + 1 :]]
        deps = graph[f"quadsim.simulation.{name}"]
        bad = sorted(d for d in deps if any(d == a or d.startswith(a + ".") for a in above))
        assert not bad, f"quadsim.simulation.{name} imports from above it: {bad}"


def _imported_after(args: list[str]) -> set[str]:
    code = (
        "import sys\n"
        f"sys.argv = ['quadsim', *{args!r}]\n"
        "from quadsim.cli.app import app\n"
        "try:\n    app()\nexcept SystemExit:\n    pass\n"
        "print(' '.join(sorted(set(sys.modules) | {m.split('.')[0] for m in sys.modules})))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    return set(done.stdout.strip().splitlines()[-1].split())


def test_version_help_and_validate_import_neither_numba_nor_pandas_nor_matplotlib():
    # scipy.signal pulls in scipy.stats, about a second: only the Oustaloup operators need it.
    heavy = {"numba", "pandas", "matplotlib", "pyarrow", "scipy.signal", "scipy.stats"}
    for args in (["--version"], ["--help"], ["validate", "scenarios/paper_square.yaml"]):
        assert not heavy & _imported_after(args), args


def test_run_imports_neither_pandas_nor_matplotlib(tmp_path):
    # quadsim run writes its tables with pyarrow alone (quadsim.foundation.storage.write_columns):
    # pandas is a fifth of the command's start-up.
    args = ["run", "scenarios/hover.yaml", "--quiet", "--out", str(tmp_path),
            "--set", "duration=0.5"]  # fmt: skip
    imported = _imported_after(args)
    assert "numba" in imported  # the command did run
    assert not {"pandas", "matplotlib"} & imported
