"""Every registered controller type is complete: preset, schema, sweep names, memory estimate,
compiled loop; the registry refuses duplicates and takes a controller registered in-process.

The walk covers plugins too (whatever is installed registers through the entry point). The
checks themselves are :mod:`quadsim.testing`'s, which a plugin's own tests call on its type.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
import pytest
from pydantic import Field

from quadsim import testing
from quadsim.controllers import (
    Controller,
    ControllerSpecBase,
    ParamLayout,
    controller_types,
    registry,
)
from quadsim.controllers.base import COS_TILT, E_DOT, GRAVITY, MASS, E, label_field
from quadsim.foundation.errors import ScenarioError
from quadsim.foundation.fields import PositivePerChannel
from quadsim.foundation.jit import jit
from quadsim.schema.targets import resolve_target
from quadsim.simulation.batch import BatchSimulation
from quadsim.simulation.loop import compiled_loop

TYPES = sorted(controller_types())


def _builtin(cls: type[Controller]) -> bool:
    return cls.__module__.startswith("quadsim.")


def _scenario(controllers: list, duration: float = 0.2, **extra: Any) -> Any:
    return testing.check_scenario(controllers, duration, **extra)


# -- every registered type (the checks of quadsim.testing, which plugins run on their own) ------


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
    assert testing.preset_problems(type_name) == []


@pytest.mark.parametrize("type_name", TYPES)
def test_schema(type_name):
    assert testing.schema_problems(type_name) == []


@pytest.mark.parametrize("type_name", TYPES)
def test_sweep_names_resolve(type_name):
    assert testing.sweep_problems(type_name) == []


@pytest.mark.parametrize("type_name", TYPES)
def test_declaration_is_consistent(type_name):
    # What the loop relies on: the parameter rows, the state rows, the operators' orders, the
    # law's first-use check and diagnostics that do not collide with the cascade's.
    assert testing.declaration_consistency_problems(type_name) == []


@pytest.mark.parametrize("type_name", TYPES)
def test_memory_estimate(type_name):
    # Every type (built-ins and the stsmc plugin) is covered: the estimate lies between what a
    # lane costs and twice it; a type whose fractional operators went uncounted falls below.
    assert testing.memory_problems(type_name) == []


@pytest.mark.parametrize("type_name", TYPES)
def test_loop_compiles_and_runs(type_name):
    cls = controller_types()[type_name]
    dispatcher = compiled_loop(cls)
    assert compiled_loop(cls) is dispatcher  # once per process
    assert testing.run_problems(type_name) == []
    assert len(dispatcher.signatures) == 1  # this dispatcher ran, compiled once


def test_the_checks_find_what_they_check(scratch_registry):
    # Each check fails on a declaration that breaks what it checks (a check that cannot fail
    # proves nothing): a field without a unit, a sweep name of no field, a preset of another
    # type, a state that init makes the wrong size.
    class NoUnitSpec(HoldSpec):
        type: Literal["toy_hold"] = Field(description="controller type")
        gain: float = Field(1.0, description="a gain")

    no_unit = type("NoUnit", (Hold,), {"spec": NoUnitSpec})
    assert any("names no unit" in p for p in testing.schema_problems(no_unit))
    stray = type("Stray", (Hold,), {"sweep_names": {"kq": "kq"}})
    assert any("no field of the spec" in p for p in testing.schema_problems(stray))
    other = type("Other", (Hold,), {"preset": "fbl_paper"})
    assert testing.preset_problems(other) == ["preset 'fbl_paper' is of another type"]
    short = type("Short", (Hold,), {"init": classmethod(lambda cls, p: np.zeros((len(p), 3)))})
    registry.register(short)  # in-process registration runs the static checks only
    assert any("state_size = 1" in p for p in testing.declaration_consistency_problems(short))


# -- registration -------------------------------------------------------------------------------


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
