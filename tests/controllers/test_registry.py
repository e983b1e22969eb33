"""Every registered controller type is complete: preset, schema, sweep names, memory estimate,
compiled loop; the registry refuses duplicates and takes a controller registered in-process.

The walk covers plugins too (whatever is installed registers through the entry point), so a
plugin's author gets the same checks by running this file.
"""

from __future__ import annotations

import copy
import re
import tracemalloc
import types
import typing
from typing import Any, Literal

import numpy as np
import pytest
from pydantic import BaseModel, Field

from quadsim.controllers import (
    Controller,
    ControllerSpecBase,
    ParamLayout,
    controller_types,
    registry,
)
from quadsim.controllers.base import COS_TILT, E_DOT, GRAVITY, MASS, E, label_field
from quadsim.foundation.errors import ScenarioError
from quadsim.foundation.fields import PositivePerChannel, _Channels
from quadsim.foundation.jit import jit
from quadsim.schema import presets, scenario_from_dict
from quadsim.schema.targets import resolve_target
from quadsim.simulation.batch import BatchSimulation, bytes_per_lane, simulate
from quadsim.simulation.loop import STANDARD_DIAGNOSTICS, compiled_loop
from quadsim.simulation.memory import LANE_BYTES

TYPES = sorted(controller_types())
UNIT = re.compile(r"\[[^\]]+\]|\bunitless\b|\bdimensionless\b")


def _builtin(cls: type[Controller]) -> bool:
    return cls.__module__.startswith("quadsim.")


def _entry(type_name: str) -> Any:
    """A scenario entry of this type: its preset, else the spec's defaults."""
    cls = controller_types()[type_name]
    return cls.preset if cls.preset is not None else {"type": type_name}


def _scenario(controllers: list, duration: float = 0.2, **extra: Any) -> Any:
    return scenario_from_dict(
        {
            "name": "registry",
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
        }
    )


def _strip(annotation: Any) -> Any:
    """The type inside Annotated[...] and Optional[...]."""
    while True:
        origin = typing.get_origin(annotation)
        if origin is typing.Annotated:
            annotation = typing.get_args(annotation)[0]
            continue
        if origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(annotation) if a is not type(None)]
            if len(args) == 1:
                annotation = args[0]
                continue
        return annotation


def _numeric(annotation: Any) -> bool:
    """A float, an int, a per-channel gain or a tuple of them: a quantity with a unit."""
    annotation = _strip(annotation)
    if annotation in (float, int):
        return True
    if isinstance(annotation, type) and issubclass(annotation, _Channels):
        return True
    if typing.get_origin(annotation) is tuple:
        return all(_numeric(a) for a in typing.get_args(annotation))
    return False


def _undocumented(model: type[BaseModel], path: str) -> list[str]:
    """Fields without a description, and quantities whose description names no unit."""
    problems = []
    for name, field in model.model_fields.items():
        where = f"{path}.{field.alias or name}"
        annotation = _strip(field.annotation)
        description = field.description or ""
        if not description.strip():
            problems.append(f"{where}: no description")
        elif _numeric(annotation) and not UNIT.search(description):
            problems.append(f"{where}: no unit in {description!r}")
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            if not issubclass(annotation, _Channels):
                problems += _undocumented(annotation, where)
    return problems


# -- every registered type ----------------------------------------------------------------------


def test_the_builtins_and_the_registry_agree():
    builtin = {t for t, cls in controller_types().items() if _builtin(cls)}
    assert builtin == {
        "fbl", "pid", "smc", "fosmc", "robust_fosmc", "adaptive_fosmc", "fopid", "ft_fosmc"
    }  # fmt: skip
    for type_name, cls in controller_types().items():
        assert cls.type == type_name
        assert registry.get(type_name) is cls


@pytest.mark.parametrize("type_name", TYPES)
def test_preset(type_name):
    cls = controller_types()[type_name]
    if cls.preset is None:
        # Plugins may rely on their spec's defaults instead; built-ins ship a preset.
        assert not _builtin(cls), f"built-in {type_name} has no preset in configs/controllers"
    else:
        assert cls.preset in presets.available("controllers")
        data = presets.load_preset("controllers", cls.preset)
        assert data["type"] == type_name
    spec = _scenario([_entry(type_name)]).controllers[0]
    assert isinstance(spec, cls.spec) and spec.type == type_name


@pytest.mark.parametrize("type_name", TYPES)
def test_schema(type_name):
    cls = controller_types()[type_name]
    field = cls.spec.model_fields["type"]
    assert typing.get_origin(field.annotation) is Literal
    assert typing.get_args(field.annotation) == (type_name,)
    assert issubclass(cls.spec, ControllerSpecBase)
    assert _undocumented(cls.spec, type_name) == []
    # Next to another type in one scenario, and with an unknown key refused.
    other = "fbl_paper" if type_name != "fbl" else "pid"
    scenario = _scenario([other, _entry(type_name)])
    assert scenario.controllers[1].type == type_name
    bad = copy.deepcopy(scenario.resolved()["controllers"][1])
    bad["no_such_gain"] = 1.0
    with pytest.raises(ValueError, match="no_such_gain"):
        _scenario([bad])


@pytest.mark.parametrize("type_name", TYPES)
def test_sweep_names_resolve(type_name):
    cls = controller_types()[type_name]
    scenario = _scenario(["fbl_paper" if type_name != "fbl" else "pid", _entry(type_name)])
    data = scenario.resolved()
    aliases = {f.alias or n for n, f in cls.spec.model_fields.items()}
    for short, field in cls.sweep_names.items():
        assert field in aliases, f"{type_name}: sweep name {short} -> unknown field {field}"
        addresses = resolve_target(short, data).dotted()
        assert f"controllers[1].{field}" in addresses, (short, addresses)


@pytest.mark.parametrize("type_name", TYPES)
def test_declaration_is_consistent(type_name):
    # What the loop relies on: the parameter rows, the state rows, the operators' orders, and
    # diagnostics that do not collide with the cascade's.
    cls = controller_types()[type_name]
    sim = BatchSimulation([_scenario([_entry(type_name)])])
    specs = [sim.scenarios[0].controllers[0]]
    params = cls.params(specs, sim.design, sim.dt)
    assert params.ndim == 2 and params.shape[0] == 1 and np.all(np.isfinite(params))
    assert cls.init(params).shape == (1, cls.state_size)
    orders = cls.fractional_orders(params)
    assert len(orders) == cls.n_fractional
    for order in orders:
        assert order.shape == (1, 4) and np.all(np.abs(order) <= 1)
    assert len(set(cls.diagnostics)) == len(cls.diagnostics)
    assert not set(cls.diagnostics) & set(STANDARD_DIAGNOSTICS)


def _peak_bytes(scenario: Any) -> int:
    """Peak traced allocation of simulate() (numpy reports its buffers to tracemalloc)."""
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        simulate(scenario)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("type_name", TYPES)
def test_memory_estimate(type_name):
    short, long = _scenario([_entry(type_name)], 1.0), _scenario([_entry(type_name)], 2.0)
    estimate = bytes_per_lane(long, type_name)
    # Without a time series only the operators' histories (exact GL) grow with the run.
    grows = controller_types()[type_name].n_fractional > 0
    assert 0 < bytes_per_lane(short, type_name) <= estimate
    assert (bytes_per_lane(short, type_name) < estimate) == grows
    # Measured against what a lane really costs: the peak of three lanes minus one lane's,
    # halved, over a 10 s run.
    entries = []
    for i in range(3):
        entry = _entry(type_name)
        entry = {"preset": entry} if isinstance(entry, str) else dict(entry)
        entries.append({**entry, "name": f"lane{i}"})
    one, three = _scenario(entries[:1], 10.0), _scenario(entries, 10.0)
    simulate(one)  # compiled and warm: the compilation's allocations are not the run's
    measured = (_peak_bytes(three) - _peak_bytes(one)) / 2
    # The estimate decides when a batch fits and how sweeps chunk: it must not undercount a
    # lane, nor overcount by 2x (beyond the fixed part of a lane, LANE_BYTES) and halve the
    # chunks. The fractional built-ins measured 1.50 (history and far field of each channel,
    # and the weight spectra of the lane's order, which lanes of one order share); a type
    # whose fractional operators went uncounted would fall to about 0.001.
    estimate = bytes_per_lane(one, type_name)
    assert measured <= estimate <= 2 * measured + LANE_BYTES, f"{estimate} for {measured}"


@pytest.mark.parametrize("type_name", TYPES)
def test_loop_compiles_and_runs(type_name):
    cls = controller_types()[type_name]
    dispatcher = compiled_loop(cls)
    assert compiled_loop(cls) is dispatcher  # once per process
    result = simulate(_scenario([_entry(type_name)]))
    assert len(dispatcher.signatures) >= 1  # this dispatcher ran, compiled
    summary = result.summary
    assert list(summary["controller_type"]) == [type_name]
    assert not summary["diverged"].any()
    assert np.isfinite(summary["z_rmse"]).all()


# -- registration -------------------------------------------------------------------------------


@pytest.fixture
def scratch_registry():
    """Types registered inside the test are gone afterwards (the schema union rebuilt)."""
    saved = dict(registry.controller_types())
    yield
    registry._types.clear()
    registry._types.update(saved)
    for callback in registry._listeners:
        callback()


def test_a_second_class_with_a_known_type_is_refused(scratch_registry):
    fosmc = controller_types()["fosmc"]
    impostor = type("Impostor", (fosmc,), {})
    with pytest.raises(ValueError, match="registered twice"):
        registry.register(impostor)
    registry.register(fosmc)  # the same class again is no error
    assert controller_types()["fosmc"] is fosmc


def test_a_spec_without_its_literal_type_is_refused(scratch_registry):
    class LooseSpec(ControllerSpecBase):
        type: str = Field("loose", description="controller type")

    loose = type("Loose", (Controller,), {"type": "loose", "spec": LooseSpec, "law": _hold_law})
    with pytest.raises(TypeError, match="Literal"):
        registry.register(loose)
    assert "loose" not in controller_types()


class HoldSpec(ControllerSpecBase):
    """A toy: PD on altitude with hover feedforward, level attitude."""

    type: Literal["toy_hold"] = Field(description="controller type")
    name: str = label_field("toy_hold")
    kp: PositivePerChannel = Field(4.0, description="altitude gain [1/s^2], > 0")
    kd: PositivePerChannel = Field(4.0, description="altitude rate gain [1/s], > 0")


HOLD = ParamLayout(kp=4, kd=4)
HOLD_KP, HOLD_KD = HOLD.kp, HOLD.kd  # compile-time constants of the law


@jit
def _hold_law(params, state, signals, ops, lane, k, u, diag, work):
    """u1 = m (g + kp e + kd e_dot) / cos tilt, no torques; diag = the count of samples."""
    accel = params[HOLD_KP] * signals[E] + params[HOLD_KD] * signals[E_DOT]
    u[0] = signals[MASS] * (signals[GRAVITY] + accel) / signals[COS_TILT]
    u[1] = 0.0
    u[2] = 0.0
    u[3] = 0.0
    state[0] += 1.0
    diag[0] = state[0]


class Hold(Controller):
    type = "toy_hold"
    spec = HoldSpec
    law = _hold_law
    state_size = 1
    diagnostics = ("toy_samples",)
    sweep_names = {"kp": "kp"}

    @classmethod
    def params(cls, specs, design, dt):
        return HOLD.pack(len(specs), kp=cls.per_channel(specs, "kp"),
                         kd=cls.per_channel(specs, "kd"))  # fmt: skip


def test_an_in_process_controller_validates_sweeps_and_runs(scratch_registry):
    with pytest.raises(ValueError, match="toy_hold"):
        _scenario([{"type": "toy_hold"}])  # not registered yet
    registry.register(Hold)
    scenario = _scenario(
        ["fbl_paper", {"type": "toy_hold", "kp": {"z": 9.0, "roll": 1.0, "pitch": 1.0, "yaw": 1.0}}]
    )
    assert isinstance(scenario.controllers[1], HoldSpec)
    # kp now reaches FBL, PID and the toy alike.
    assert resolve_target("kp", scenario.resolved()).dotted() == [
        "controllers[0].kp", "controllers[1].kp"
    ]  # fmt: skip
    sim = BatchSimulation([_scenario([{"type": "toy_hold", "kp": 9.0, "kd": 6.0}], 5.0)])
    rec = sim.run()
    # Its state counts the samples: the loop hands the law the same row every sample.
    np.testing.assert_array_equal(rec["toy_samples"][:, 0], np.arange(1, 5002))
    # Plant 2.5 kg, design 2 kg: z'' = (m_hat/m)(g + kp e + kd e') - g settles where
    # kp e = g (m/m_hat - 1) (FBL's closed form). Poles of s^2 + 4.8 s + 7.2 at -2.4 +- 1.2j:
    # the transient decays as e^-2.4t, from about 0.5 m to below 1e-5 m after 5 s.
    error = 1.2 - rec["states"][-1, 0, 2]
    assert error == pytest.approx(9.8 * (2.5 / 2.0 - 1) / 9.0, rel=1e-3)


def test_an_unknown_type_says_a_plugin_may_be_missing_or_broken(monkeypatch):
    # A saved scenario.yaml of a plugin's controller, read where the plugin is not installed
    # (or failed to import), must say so rather than only "unknown type".
    with pytest.raises(ScenarioError) as missing:
        _scenario([{"type": "not_installed_law"}])
    assert "entry-point group quadsim.controllers" in str(missing.value)
    broken = {"stsmc_broken": "pkg.mod:Cls: ImportError: No module named 'pkg'"}
    monkeypatch.setattr(registry, "plugin_errors", lambda: broken)
    with pytest.raises(ScenarioError) as failed:
        _scenario([{"type": "not_installed_law"}])
    assert "stsmc_broken: pkg.mod:Cls: ImportError" in str(failed.value)
