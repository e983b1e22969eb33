r"""A compiled law against its author's numpy reference, sample by sample, on random signals.

:func:`compare_law` compiles the law alone, drives it over random samples of several lanes
(:func:`quadsim.controllers.dry_run.random_signals`: errors and rates of both signs, tilted
attitudes, per-lane design models), and feeds the same samples to a *reference*: the same law
written again by its author in numpy, vectorised over lanes, from the equations rather than
from the compiled code. Thrust, torques and every diagnostic must agree to ``rtol`` of each
signal's peak; the state is compared through its effect on later samples. Agreement is
round-off (1e-12 and below), so a wrong sign, a state updated before instead of after use, a
swapped channel or a wrong parameter offset fails by many orders of magnitude.

A reference is a class::

    class MyReference:
        def __init__(self, specs, design, dt): ...   # specs: one per lane; design: VehicleParams
        def step(self, inputs: LawInputs) -> tuple[np.ndarray, np.ndarray]:
            ...                                      # u (L, 4) [N, N m], diag (L, n_diag)

called once per sample, in order. Its fractional operators, if the law has any, can be
:func:`fractional_reference` operators (quadsim's direct Grünwald-Letnikov sum in numpy); the
compiled law's operators use the ``direct`` method too, so both sides compute the same sum.

The cascade (errors, command filter, position loop) and the plant are quadsim's and tested by
quadsim; what a law's author tests is the law.
"""

from __future__ import annotations

import types
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ..controllers import registry
from ..controllers.base import (
    ACC_D,
    COS_TILT,
    E_DOT,
    ETA_DOT,
    N_WORK,
    Controller,
    E,
    Y,
)
from ..controllers.checks import CHECK_DESIGN
from ..controllers.compile_errors import compile_error
from ..controllers.dry_run import random_signals
from ..foundation.jit import GuardedDispatcher, bind_dispatchers, numba_module
from ..fractional import make_online_operator
from ..fractional.online import OnlineFractionalOperator
from ..plant.model import VehicleParams
from ..schema import presets

__all__ = [
    "LawComparison",
    "LawInputs",
    "Reference",
    "compare_law",
    "fractional_reference",
    "lanes_design",
    "make_spec",
]


@dataclass(frozen=True)
class LawInputs:
    """What a law sees at sample k, for every lane, by name (arrays have a leading lane axis).

    Attributes
    ----------
    k : int
        Sample index.
    time, dt : float
        t_k = k dt and the sample time [s].
    error, error_rate, desired_acc : ndarray, shape (L, 4)
        e = reference - measured of the channels z, phi, theta, psi [m, rad], its rate
        [m/s, rad/s] and the reference's second derivative [m/s^2, rad/s^2].
    cos_tilt : ndarray, shape (L,)
        cos(phi) cos(theta), floored by the singularity guard [-].
    euler_rates : ndarray, shape (L, 3)
        Euler angle rates of the measured state [rad/s].
    state : ndarray, shape (L, 12)
        The measured state (``quadsim.plant.model`` order).
    design : VehicleParams
        The design model of each lane.
    signals : ndarray, shape (L, N_SIGNALS)
        The raw signal rows the compiled law reads.
    """

    k: int
    time: float
    dt: float
    error: np.ndarray
    error_rate: np.ndarray
    desired_acc: np.ndarray
    cos_tilt: np.ndarray
    euler_rates: np.ndarray
    state: np.ndarray
    design: VehicleParams
    signals: np.ndarray


class Reference(Protocol):
    """The numpy reference of a law (see the module docstring)."""

    def __init__(self, specs: list, design: VehicleParams, dt: float) -> None: ...

    def step(self, inputs: LawInputs) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class LawComparison:
    """What :func:`compare_law` compared: the compiled and reference outputs and the error.

    Attributes
    ----------
    names : tuple of str
        ``u1, u_phi, u_theta, u_psi`` and the diagnostics.
    compiled, reference : ndarray, shape (samples, L, len(names))
    relative_error : dict of str to float
        max |compiled - reference| over the peak |reference| of each output.
    """

    names: tuple[str, ...]
    compiled: np.ndarray
    reference: np.ndarray
    relative_error: dict[str, float]


def make_spec(cls: type[Controller], entry: Any = None) -> Any:
    """A spec of ``cls``: ``entry`` if it is one, else the mapping ``entry`` over the type's
    preset (or over its defaults, if it has no preset), validated."""
    if isinstance(entry, cls.spec):
        return entry
    base = presets.load_preset("controllers", cls.preset) if cls.preset else {}
    return cls.spec.model_validate({**base, "type": cls.type, **(entry or {})})


def lanes_design(n_lanes: int, design: VehicleParams | None = None) -> VehicleParams:
    """``n_lanes`` design models: ``design`` (default the paper's 2 kg airframe) with mass and
    inertia scaled by 1, 1.1, 1.2, ... per lane, so that a law that reads another lane's
    design model, or none, fails the comparison."""
    base = design if design is not None else CHECK_DESIGN
    rows = base.take(np.zeros(n_lanes, dtype=int))
    scale = 1.0 + 0.1 * np.arange(n_lanes)
    return VehicleParams(
        mass=rows.mass * scale,
        inertia=rows.inertia * scale[:, None],
        drag=rows.drag,
        rot_drag=rows.rot_drag,
        rotor_inertia=rows.rotor_inertia,
        gravity=rows.gravity,
    )


def fractional_reference(
    order: np.ndarray, dt: float, n_lanes: int, samples: int
) -> OnlineFractionalOperator:
    """A numpy Grünwald-Letnikov operator of ``order`` (L, 4) over ``samples`` samples:
    ``op.step(x)`` with x (L, 4) returns D^order x at this sample (the ``direct`` method's
    full sum)."""
    return make_online_operator("direct", order, dt, (n_lanes, 4), samples)


def _drive(params, state, signals, ops, u_out, diag_out, work):  # pragma: no cover (compiled)
    """Run ``law`` (a global bound per controller) over every sample, lanes in order."""
    for k in range(signals.shape[0]):
        for j in range(signals.shape[1]):
            law(params[j], state[j], signals[k, j], ops, j, k, u_out[k, j], diag_out[k, j],  # noqa: F821
                work)  # fmt: skip


_drivers: dict[type, Any] = {}


def _driver(cls: type[Controller]) -> Any:
    """The compiled driver of ``cls``'s law (once per process; not cached on disk)."""
    if cls in _drivers:
        return _drivers[cls]
    numba = numba_module()
    bind_dispatchers()
    law = getattr(cls.law, "py_func", cls.law)
    namespace = {"law": numba.njit(inline="always")(law)}
    function = types.FunctionType(_drive.__code__, namespace, "_drive")
    dispatcher = GuardedDispatcher(
        numba.njit(_nrt=False)(function),  # as the loop: a law allocates nothing
        f"the {cls.type} law alone (quadsim.testing)",
        lambda error: compile_error(cls, error),
        cached=False,
    )
    _drivers[cls] = dispatcher
    return dispatcher


def _inputs(signals: np.ndarray, k: int, design: VehicleParams, dt: float) -> LawInputs:
    return LawInputs(
        k=k,
        time=k * dt,
        dt=dt,
        error=signals[:, E : E + 4].copy(),
        error_rate=signals[:, E_DOT : E_DOT + 4].copy(),
        desired_acc=signals[:, ACC_D : ACC_D + 4].copy(),
        cos_tilt=signals[:, COS_TILT].copy(),
        euler_rates=signals[:, ETA_DOT : ETA_DOT + 3].copy(),
        state=signals[:, Y : Y + 12].copy(),
        design=design,
        signals=signals.copy(),
    )


def compare_law(
    controller: str | type[Controller],
    reference: type,
    specs: list | None = None,
    *,
    design: VehicleParams | None = None,
    dt: float = 0.001,
    samples: int = 200,
    seed: int = 0,
    rtol: float = 1e-12,
) -> LawComparison:
    """Compare a compiled law with its numpy reference on random samples (module docstring).

    Parameters
    ----------
    controller : str or type of Controller
        A registered type's tag, or the declaration itself (registered or not).
    reference : class
        ``reference(specs, design, dt)`` with ``step(inputs) -> (u, diag)``.
    specs : list, optional
        One spec (or mapping, validated by the type's spec) per lane; default three lanes of
        the spec's defaults.
    design : VehicleParams, optional
        Base design model of :func:`lanes_design`.
    dt : float
        Sample time [s].
    samples : int
        Samples per lane.
    seed : int
        Seed of the random signals.
    rtol : float
        Largest error allowed, relative to each output's peak over the run.

    Returns
    -------
    LawComparison

    Raises
    ------
    AssertionError
        Naming every output that differs by more than ``rtol``, with its first sample.
    """
    cls = registry.get(controller) if isinstance(controller, str) else controller
    specs = [make_spec(cls, s) for s in (specs if specs is not None else [{}] * 3)]
    n_lanes = len(specs)
    lanes = lanes_design(n_lanes, design)
    params = np.ascontiguousarray(cls.params(specs, lanes, dt), dtype=float)
    state = np.ascontiguousarray(cls.init(params), dtype=float).reshape(n_lanes, cls.state_size)
    operators = [make_online_operator("direct", order, dt, (n_lanes, 4), samples)
                 for order in cls.fractional_orders(params)]  # fmt: skip
    banks = tuple(op.compiled_bank() for op in operators)
    signals = random_signals(lanes, dt, samples, np.random.default_rng(seed))
    n_diag = len(cls.diagnostics)
    u_out = np.full((samples, n_lanes, 4), np.nan)
    diag_out = np.full((samples, n_lanes, n_diag), np.nan)
    _driver(cls)(params, state, signals, banks, u_out, diag_out, np.zeros(N_WORK))

    model = reference(specs, lanes, dt)
    expected = np.empty((samples, n_lanes, 4 + n_diag))
    for k in range(samples):
        u, diag = model.step(_inputs(signals[k], k, lanes, dt))
        expected[k, :, :4] = np.asarray(u, dtype=float).reshape(n_lanes, 4)
        expected[k, :, 4:] = np.asarray(diag, dtype=float).reshape(n_lanes, n_diag)
    compiled = np.concatenate([u_out, diag_out], axis=2)
    names = ("u1", "u_phi", "u_theta", "u_psi", *cls.diagnostics)
    errors, failures = {}, []
    for i, name in enumerate(names):
        a, b = compiled[:, :, i], expected[:, :, i]
        same_nan = np.isnan(a) == np.isnan(b)
        scale = np.nanmax(np.abs(b), initial=0.0) or 1.0
        diff = np.where(np.isnan(a) | np.isnan(b), 0.0, np.abs(a - b)) / scale
        errors[name] = float(diff.max(initial=0.0)) if same_nan.all() else float("inf")
        if errors[name] > rtol:
            bad = np.argwhere((diff > rtol) | ~same_nan)[0]
            failures.append(
                f"{name}: relative error {errors[name]:.2e} > {rtol:.0e}, first at sample "
                f"{bad[0]} lane {bad[1]} (compiled {a[tuple(bad)]!r}, reference "
                f"{b[tuple(bad)]!r})"
            )
    if failures:
        raise AssertionError(f"{cls.type}: the compiled law differs from the reference:\n  "
                             + "\n  ".join(failures))  # fmt: skip
    return LawComparison(names, compiled, expected, errors)
