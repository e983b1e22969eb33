"""Is a registered controller type complete? The checks quadsim runs on its own built-ins.

Each ``*_problems`` function returns a list of sentences (empty: nothing wrong), so a test can
assert that it is empty and a failure reads as the list; :func:`check_controller` runs them all
and raises one ``AssertionError``. They need only an installed quadsim: a plugin's own test
suite calls them on its type, exactly as quadsim's ``tests/controllers/test_registry.py``
calls them on every registered type.
"""

from __future__ import annotations

import copy
import tracemalloc
from typing import Any

import numpy as np

from ..controllers import registry
from ..controllers.base import Controller
from ..controllers.checks import behaviour_problems, declaration_problems, sweep_name_problems
from ..foundation.errors import ControllerError
from ..schema import Scenario, presets, scenario_from_dict
from ..schema.targets import resolve_target
from ..simulation.batch import BatchSimulation, bytes_per_lane, simulate
from ..simulation.memory import LANE_BYTES

__all__ = [
    "check_controller",
    "check_scenario",
    "declaration_consistency_problems",
    "default_entry",
    "memory_problems",
    "preset_problems",
    "run_problems",
    "schema_problems",
    "sweep_problems",
]


def _class(controller: str | type[Controller]) -> type[Controller]:
    return registry.get(controller) if isinstance(controller, str) else controller


def _builtin(cls: type[Controller]) -> bool:
    return cls.__module__.startswith("quadsim.")


def default_entry(controller: str | type[Controller]) -> str | dict[str, Any]:
    """A scenario's controller entry of this type: its preset, else ``{"type": ...}``."""
    cls = _class(controller)
    return cls.preset if cls.preset is not None else {"type": cls.type}


def check_scenario(controllers: list, duration: float = 0.2, **extra: Any) -> Scenario:
    """A short scenario of the checks: a 2 kg design flying a 2.5 kg plant through a small
    step (0.2, 0.1, 0.2 m at 20 ms over 0.1 s) from hover at 1 m, 1 ms samples."""
    return scenario_from_dict(
        {
            "name": "checks",
            "duration": duration,
            "dt": 0.001,
            "vehicle": "paper_2kg",
            "plant": {"mass": 2.5},
            "trajectory": {
                "type": "hover",
                "position": [0.0, 0.0, 1.0],
                "step": {"time": 0.02, "position": [0.2, 0.1, 1.2], "transition_time": 0.1},
            },
            "controllers": controllers,
            "output": {"timeseries": False},
            **extra,
        },
        source="<quadsim.testing>",
    )


def _other(cls: type[Controller]) -> str:
    """A built-in preset of another type, to fly next to ``cls``."""
    return "fbl_paper" if cls.type != "fbl" else "pid"


def preset_problems(controller: str | type[Controller]) -> list[str]:
    """A built-in ships a preset of its type; a plugin has a preset or complete defaults."""
    cls = _class(controller)
    problems = []
    if cls.preset is None:
        if _builtin(cls):
            problems.append(f"built-in {cls.type} has no preset in configs/controllers")
    elif cls.preset not in presets.available("controllers"):
        problems.append(f"preset {cls.preset!r} is not in configs/controllers")
    elif presets.load_preset("controllers", cls.preset).get("type") != cls.type:
        problems.append(f"preset {cls.preset!r} is of another type")
    if problems:
        return problems
    try:
        spec = check_scenario([default_entry(cls)]).controllers[0]
    except ValueError as error:
        return [f"{default_entry(cls)!r} is no complete controller entry: {error}"]
    # `type` is the discriminator every registered spec declares; the base spec has none.
    if not (isinstance(spec, cls.spec) and spec.type == cls.type):  # type: ignore[attr-defined]
        return [f"{default_entry(cls)!r} validates to {type(spec).__name__}, not {cls.spec}"]
    return []


def schema_problems(controller: str | type[Controller]) -> list[str]:
    """The declaration's static checks, and the type in a scenario next to another type,
    with an unknown key refused."""
    cls = _class(controller)
    problems = declaration_problems(cls)
    others = {t: c for t, c in registry.controller_types().items() if t != cls.type}
    problems += sweep_name_problems(cls, registry.sweep_names_of(others),
                                    registry.RESERVED_SHORT_NAMES)  # fmt: skip
    if problems:
        return problems
    scenario = check_scenario([_other(cls), default_entry(cls)])
    if scenario.controllers[1].type != cls.type:
        return [f"the second controller validated as {scenario.controllers[1].type}"]
    bad = copy.deepcopy(scenario.resolved()["controllers"][1])
    bad["no_such_gain"] = 1.0
    try:
        check_scenario([bad])
    except ValueError as error:
        if "no_such_gain" not in str(error):
            return [f"an unknown key is refused without being named: {error}"]
        return []
    return ["an unknown key (no_such_gain) is accepted: derive the spec from ControllerSpecBase"]


def sweep_problems(controller: str | type[Controller]) -> list[str]:
    """Every sweep short name reaches its field of this type's controller in a scenario."""
    cls = _class(controller)
    scenario = check_scenario([_other(cls), default_entry(cls)])
    data = scenario.resolved()
    problems = []
    for short, field in cls.sweep_names.items():
        addresses = resolve_target(short, data).dotted()
        if f"controllers[1].{field}" not in addresses:
            problems.append(f"sweep name {short!r} reaches {addresses}, not controllers[1].{field}")
    return problems


def declaration_consistency_problems(controller: str | type[Controller]) -> list[str]:
    """What the loop relies on, run on the default entry in a batch (:func:`check_scenario`):
    parameter rows (of the ParamLayout's width), state rows, operators' orders, the law's
    first-use check."""
    cls = _class(controller)
    try:
        sim = BatchSimulation([check_scenario([default_entry(cls)])])
    except ControllerError as error:  # the first-use check, where a batch is built
        return [p.format() for p in error.problems]
    problems = behaviour_problems(cls, sim.scenarios[0].controllers[0])
    params = cls.params([sim.scenarios[0].controllers[0]], sim.design, sim.dt)
    if not np.all(np.isfinite(params)):
        problems.append("params() of the default entry has non-finite values")
    return problems


def _peak_bytes(scenario: Scenario) -> int:
    """Peak traced allocation of simulate() (numpy reports its buffers to tracemalloc)."""
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        simulate(scenario)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def memory_problems(controller: str | type[Controller]) -> list[str]:
    """The memory estimate of a lane covers what a lane costs, and at most twice it.

    Without a time series only the fractional operators' histories (exact GL) grow with the
    run, so the estimate of a 2 s run exceeds that of a 1 s run exactly when the type has
    fractional operators. Measured over 10 s runs: the peak of three lanes minus one lane's,
    halved. The estimate decides when a batch fits and how sweeps chunk: it must not
    undercount a lane, nor overcount by 2x (beyond the fixed part of a lane,
    :data:`~quadsim.simulation.memory.LANE_BYTES`) and halve the chunks. Takes a few seconds
    (three simulations of 10 s).
    """
    cls = _class(controller)
    short, long = (
        check_scenario([default_entry(cls)], 1.0),
        check_scenario([default_entry(cls)], 2.0),
    )
    grows = cls.n_fractional > 0
    small, large = bytes_per_lane(short, cls.type), bytes_per_lane(long, cls.type)
    if not 0 < small <= large:
        return [f"the memory estimate of a 1 s run ({small} B) exceeds a 2 s run's ({large} B)"]
    if (small < large) != grows:
        return [
            "the memory estimate "
            + (
                "does not grow with the run's length, but the type has fractional operators"
                if grows
                else "grows with the run's length without a time series"
            )  # fmt: skip
        ]
    entries = []
    for i in range(3):
        entry = default_entry(cls)
        entry = {"preset": entry} if isinstance(entry, str) else dict(entry)
        entries.append({**entry, "name": f"lane{i}"})
    one, three = check_scenario(entries[:1], 10.0), check_scenario(entries, 10.0)
    simulate(one)  # compiled and warm: the compilation's allocations are not the run's
    measured = (_peak_bytes(three) - _peak_bytes(one)) / 2
    estimate = bytes_per_lane(one, cls.type)
    if not measured <= estimate <= 2 * measured + LANE_BYTES:
        return [
            f"memory estimate {estimate} B for a measured {measured:.0f} B per lane, outside "
            f"[measured, 2 x measured + {LANE_BYTES}]"
        ]
    return []


def run_problems(controller: str | type[Controller]) -> list[str]:
    """The type's loop compiles and flies the check scenario without diverging."""
    cls = _class(controller)
    summary = simulate(check_scenario([default_entry(cls)])).summary_columns
    problems = []
    if list(summary["controller_type"]) != [cls.type]:
        problems.append(f"the summary's controller_type is {list(summary['controller_type'])}")
    if any(summary["diverged"]):
        problems.append("the check scenario's lane diverged")
    if not np.all(np.isfinite(np.asarray(summary["z_rmse"], dtype=float))):
        problems.append("z_rmse is not finite")
    return problems


def check_controller(controller: str | type[Controller], *, memory: bool = True) -> None:
    """Run every check of this module on a type; one ``AssertionError`` listing all problems.

    Parameters
    ----------
    controller : str or type of Controller
        A registered type.
    memory : bool
        Include :func:`memory_problems` (a few seconds).
    """
    cls = _class(controller)
    checks = [preset_problems, schema_problems, sweep_problems,
              declaration_consistency_problems, run_problems]  # fmt: skip
    if memory:
        checks.append(memory_problems)
    problems = []
    for check in checks:
        problems += [f"{check.__name__}: {p}" for p in check(cls)]
        if problems and check in (preset_problems, schema_problems):
            break  # the later checks build scenarios of the type
    if problems:
        raise AssertionError(f"{cls.type} is incomplete:\n  " + "\n  ".join(problems))
