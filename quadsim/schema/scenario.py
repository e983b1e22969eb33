"""Schema of a scenario file: one experiment, every controller flown on the same plant."""

from __future__ import annotations

import types
import weakref
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, cast, get_args

from pydantic import (
    BeforeValidator,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)

from ..controllers import registry as controller_registry
from ..controllers import spec_union
from ..foundation.digests import digest
from ..foundation.errors import ScenarioError
from ..foundation.fields import (
    MAX_COORDINATE,
    MAX_NAME_LENGTH,
    Coordinate,
    FieldValueError,
    Position3,
    Rates3,
    StrictModel,
    TreeSnapshot,
    Velocity3,
    _broadcast3,
)
from ..foundation.files import load_yaml_file
from . import presets
from .controllers import ControllerSpec
from .hardware import RotorSpec, SensorSpec
from .trajectory import HoverSpec, SquareSpec, TrajectorySpec
from .vehicle import PlantSpec, VehicleSpec

if TYPE_CHECKING:
    from typing_extensions import TypeForm

MAX_STEPS = 10_000_000
#: Shortest sample time [s] (1 MHz). Delays, transitions and holds are checked against dt,
#: and t / dt must stay a finite number of samples for every time of a run.
MIN_DT = 1e-6
AXES = ("x", "y", "z")

#: Fastest air-relative speed of the turbulence model [m/s]: below the speed of sound (343 m/s
#: at sea level), where the linear drag and the Dryden model apply. With the length scales
#: >= 1 m it bounds the filter rate V/L to 300 1/s, so a step of dt <= 0.1 s is exp(-30), not
#: an overflow of the matrix exponential.
MAX_AIRSPEED = 300.0
_Airspeed = Annotated[float, Field(ge=-MAX_AIRSPEED, le=MAX_AIRSPEED)]
_Degrees = Annotated[float, Field(ge=-180.0, le=180.0)]
Airspeed3 = tuple[_Airspeed, _Airspeed, _Airspeed]
TurbulenceSigma3 = Annotated[
    tuple[
        Annotated[float, Field(ge=0, le=100)],
        Annotated[float, Field(ge=0, le=100)],
        Annotated[float, Field(ge=0, le=100)],
    ],
    BeforeValidator(_broadcast3),
]
LengthScale3 = Annotated[
    tuple[
        Annotated[float, Field(ge=1, le=1e4)],
        Annotated[float, Field(ge=1, le=1e4)],
        Annotated[float, Field(ge=1, le=1e4)],
    ],
    BeforeValidator(_broadcast3),
]


class TurbulenceSpec(StrictModel):
    """Dryden turbulence, MIL-F-8785C low altitude (see :mod:`quadsim.plant.wind`).

    Intensity from ``intensity`` (W20 = 15/30/45 kt) or ``w20``; ``sigma`` and ``length_scale``
    override the altitude formulas. The noise is the stream "turbulence" of the scenario seed, and
    of nothing else (common random numbers, see quadsim.foundation.streams).
    """

    model: Literal["dryden"] = Field("dryden", description="turbulence model")
    intensity: Literal["light", "moderate", "severe"] = Field(
        "moderate", description="MIL-F-8785C level: W20 = 15 (light), 30, 45 (severe) kt"
    )
    w20: float | None = Field(
        None, gt=0, le=100, description="wind speed at 20 ft [m/s]; overrides intensity"
    )
    sigma: TurbulenceSigma3 | None = Field(
        None,
        description="explicit RMS (sigma_u, sigma_v, sigma_w) [m/s], in [0, 100] (severe "
        "MIL-F-8785C turbulence is below 10 m/s); overrides W20",
    )
    length_scale: LengthScale3 | None = Field(
        None,
        description="explicit (L_u, L_v, L_w) [m], in [1, 1e4] (MIL-F-8785C spans 3 m at 10 ft "
        "to 533 m; eddies below 1 m are not rigid-body turbulence); overrides the altitude "
        "formulas",
    )
    altitude: float | None = Field(
        None,
        gt=0,
        le=1e5,
        description="height for the length scales [m], in (0, 1e5] (default: mean reference "
        "altitude; clamped to 10-1000 ft)",
    )
    airspeed: float | None = Field(
        None,
        gt=0,
        le=MAX_AIRSPEED,
        description="frozen-turbulence speed V [m/s], in (0, 300] (below the speed of sound, "
        "where the drag model holds) (default: horizontal constant-wind speed)",
    )
    airspeed_floor: float | None = Field(
        None,
        gt=0,
        le=MAX_AIRSPEED,
        description="lower bound on V [m/s] near hover, in (0, 300] (default: sigma_u, the "
        "eddy-turnover bound; see quadsim.plant.wind)",
    )


class GustSpec(StrictModel):
    """A discrete 1 - cos gust of the wind velocity."""

    t_start: float = Field(ge=0, le=1e5, description="start time [s], in [0, 1e5]")
    duration: float = Field(
        ge=MIN_DT,
        le=1e5,
        description="length T of the 1 - cos shape [s], in [1e-6, 1e5] (the shortest sample "
        "time, the longest run)",
    )
    amplitude: Airspeed3 = Field(
        description="peak wind velocity (x, y, z) [m/s], each in [-300, 300] (MAX_AIRSPEED)"
    )
    hold: bool = Field(
        False,
        description="false: rise and return over T; true: rise over T and hold (MIL-F-8785C)",
    )


class WindSpec(StrictModel):
    """Wind in the inertial frame; it acts through drag on the air-relative velocity.

    The sum of a constant wind, optional Dryden turbulence and optional discrete gusts.
    """

    constant: Airspeed3 = Field(
        (0.0, 0.0, 0.0),
        description="constant wind velocity [m/s], each in [-300, 300] (below the speed of "
        "sound, where the drag and turbulence models apply)",
    )
    turbulence: TurbulenceSpec | None = Field(None, description="Dryden turbulence (none: off)")
    gusts: list[GustSpec] = Field(default_factory=list, description="discrete 1 - cos gusts")

    @staticmethod
    def omit_unused(data: dict[str, Any]) -> None:
        """Drop the unused extensions from dumped wind data, so that the fingerprints of
        calm-air scenarios written before turbulence and gusts existed do not change."""
        if data.get("turbulence") is None:
            data.pop("turbulence", None)
        if not data.get("gusts"):
            data.pop("gusts", None)


class _DisturbanceBase(StrictModel):
    target: Literal["force", "torque"] = Field(
        description="force: inertial-frame force [N]; torque: body-frame torque [N m]"
    )
    axis: Literal["x", "y", "z"] = Field(description="axis the disturbance acts along")
    t_start: float = Field(0.0, ge=0, description="start time [s], >= 0")
    t_end: float | None = Field(None, gt=0, description="end time [s] (none: until the end)")

    @model_validator(mode="after")
    def _ordered(self) -> _DisturbanceBase:
        if self.t_end is not None and self.t_end <= self.t_start:
            raise FieldValueError(("t_end",), "t_end must be later than t_start")
        return self


class StepDisturbance(_DisturbanceBase):
    """A constant force or torque switched on at ``t_start`` (and off at ``t_end``)."""

    kind: Literal["step"] = Field(description="disturbance kind")
    magnitude: float = Field(description="size of the step [N or N m]")


class SinusoidDisturbance(_DisturbanceBase):
    """``offset + amplitude sin(2 pi f (t - t_start) + phase)`` while active."""

    kind: Literal["sinusoid"] = Field(description="disturbance kind")
    amplitude: float = Field(ge=0, description="amplitude [N or N m], >= 0")
    frequency: float = Field(gt=0, le=1000, description="frequency f [Hz], in (0, 1000]")
    phase: float = Field(0.0, description="phase at t_start [rad]")
    offset: float = Field(0.0, description="constant offset [N or N m]")


DisturbanceSpec = Annotated[StepDisturbance | SinusoidDisturbance, Field(discriminator="kind")]


class InitialStateSpec(StrictModel):
    """Initial state; by default the vehicle rests at the reference's starting point."""

    position: Position3 | None = Field(
        None, description="x, y, z [m], each in [-1e4, 1e4] (default: reference at t=0)"
    )
    velocity: Velocity3 = Field(
        (0.0, 0.0, 0.0), description="vx, vy, vz [m/s], each in [-300, 300]"
    )
    attitude_deg: tuple[_Degrees, _Degrees, _Degrees] | None = Field(
        None,
        description="roll, pitch, yaw [deg], each in [-180, 180] (default: 0, 0, reference yaw)",
    )
    rates: Rates3 = Field(
        (0.0, 0.0, 0.0), description="body rates p, q, r [rad/s], each in [-100, 100]"
    )


#: A signal group of ``timeseries.parquet``.
SignalGroup = Literal["state", "reference", "error", "input", "wind", "diagnostics"]
SIGNAL_GROUPS: tuple[SignalGroup, ...] = get_args(SignalGroup)


class OutputSpec(StrictModel):
    """What is written to ``timeseries.parquet``."""

    timeseries: bool = Field(True, description="write the time series at all")
    decimation: int = Field(
        10,
        ge=1,
        le=1_000_000,
        description=(
            "keep every n-th control step [-], >= 1; the inputs also get their min and max "
            "over the n steps each kept one stands for"
        ),
    )
    signals: list[SignalGroup] = Field(
        # a factory: pydantic deep-copies a mutable default for every scenario
        default_factory=lambda: list(SIGNAL_GROUPS),
        description=f"signal groups to write, any of {list(SIGNAL_GROUPS)}",
    )


class MetricsSpec(StrictModel):
    """Settings of the summary metrics."""

    ss_window: float = Field(
        0.1, gt=0, le=1, description="final fraction of the run used for steady-state error, (0, 1]"
    )
    settling_band: float = Field(
        0.02, gt=0, lt=1, description="settling band as a fraction of the step size, (0, 1)"
    )


class FractionalSpec(StrictModel):
    """Which online method evaluates the fractional operators, and its options.

    The options are checked against the method when the scenario is loaded (names, ranges and,
    for the band-limited methods, a band below the Nyquist rate pi/dt of the scenario).
    """

    method: str = Field(
        "partitioned",
        description=(
            "online method: partitioned (exact GL, fast; default), direct (exact GL, O(n) per "
            "step), soe (GL, tail within tol), window (GL, approximate), oustaloup and "
            "refined_oustaloup (band-limited rational filters, not GL; need w_b, w_h, n)"
        ),
    )
    options: dict[str, float | int] = Field(
        default_factory=dict,
        description=(
            "method options, e.g. {length: 2000} for window [samples], {w_b: 0.01, w_h: 100, "
            "n: 4} for oustaloup (band [rad/s], approximation order N)"
        ),
    )

    @field_validator("method")
    @classmethod
    def _known(cls, value: str) -> str:
        from ..fractional import ONLINE_METHODS

        if value not in ONLINE_METHODS:
            raise ValueError(f"unknown method {value!r}; choose one of {list(ONLINE_METHODS)}")
        return value

    def check(self, dt: float) -> None:
        """Raise ``ValueError`` if the options do not suit the method at sample time dt [s]."""
        from ..fractional.factory import check_options

        check_options(self.method, self.options, dt)


class GroundSpec(StrictModel):
    """A ground plane the vehicle cannot go below (opt-in).

    The contact is perfectly inelastic and frictionless, enforced after every RK4 step
    (:func:`quadsim.plant.model.ground_contact`); a start below the plane is put on it.
    """

    enabled: bool = Field(False, description="put the ground plane in the plant (off: none)")
    height: Coordinate = Field(
        0.0,
        description=f"height z of the ground plane [m], in [-{MAX_COORDINATE:g}, "
        f"{MAX_COORDINATE:g}]",
    )


class EnvelopeSpec(StrictModel):
    """Sanity envelope: a run leaving it is flagged ``diverged`` and frozen."""

    position: float = Field(1e4, gt=0, description="max |x|, |y|, |z| [m]")
    velocity: float = Field(1e3, gt=0, description="max |vx|, |vy|, |vz| [m/s]")
    tilt_deg: float = Field(
        89.0, gt=0, le=180, description="max |roll|, |pitch| [deg] before the run is diverged"
    )
    rate: float = Field(1e3, gt=0, description="max |p|, |q|, |r| [rad/s]")


class Scenario(StrictModel):
    """One experiment: a vehicle, a plant, a trajectory, disturbances and the controllers."""

    name: str = Field(
        description=(
            "scenario name, used in the output folder; letters, digits, _ . -, "
            f"at most {MAX_NAME_LENGTH} characters"
        ),
        pattern=r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$",
        max_length=MAX_NAME_LENGTH,
    )
    description: str = Field("", description="free text")
    duration: float = Field(gt=0, le=1e5, description="simulated time [s], in (0, 1e5]")
    dt: float = Field(
        0.001,
        ge=MIN_DT,
        le=0.1,
        description="control sample time and RK4 step [s], in [1e-6, 0.1] (1 MHz is beyond "
        "any flight controller, and keeps every time of the run a whole number of samples)",
    )
    substeps: int = Field(1, ge=1, le=100, description="RK4 substeps per control sample [-]")
    seed: int = Field(0, ge=0, description="seed of every random stream of the scenario")
    vehicle: VehicleSpec = Field(
        description="design model: a preset name (configs/vehicles) or an inline vehicle"
    )
    plant: PlantSpec = Field(
        default_factory=PlantSpec, description="deviations of the simulated plant from vehicle"
    )
    trajectory: TrajectorySpec = Field(description="reference trajectory")
    wind: WindSpec = Field(default_factory=WindSpec, description="wind")
    disturbances: list[DisturbanceSpec] = Field(
        default_factory=list, description="additive force/torque disturbances"
    )
    initial: InitialStateSpec = Field(default_factory=InitialStateSpec, description="initial state")
    controllers: list[ControllerSpec] = Field(
        min_length=1,
        description="controllers to compare: inline specs or {preset: NAME, ...overrides}",
    )
    fractional: FractionalSpec = Field(
        default_factory=FractionalSpec, description="fractional operator method"
    )
    backend: Literal["auto", "numba"] = Field(
        "auto",
        description=(
            "time-loop implementation: the compiled (numba) loop; auto and numba are the same "
            "(the numpy reference loop is the test suite's oracle, tests/oracle)"
        ),
    )
    metrics: MetricsSpec = Field(default_factory=MetricsSpec, description="metric settings")
    output: OutputSpec = Field(default_factory=OutputSpec, description="time-series output")
    envelope: EnvelopeSpec = Field(default_factory=EnvelopeSpec, description="divergence bounds")
    thrust_limit: float | None = Field(
        None,
        gt=0,
        description=(
            "opt-in actuator limit: the plant receives u1 clipped to [0, thrust_limit] [N], > 0 "
            "(none: any thrust, negative included, as in the paper's model; the rotor model "
            "clips per rotor instead)"
        ),
    )
    rotors: RotorSpec = Field(
        default_factory=RotorSpec,
        description="rotor model: mixer, speed saturation, motor lag (off by default)",
    )
    sensors: SensorSpec | None = Field(
        None, description="measurement noise, bias and delay (none: controllers see the truth)"
    )
    ground: GroundSpec = Field(
        default_factory=GroundSpec,
        description="ground plane the plant cannot go below (off by default: free flight)",
    )

    @field_validator("vehicle", mode="before")
    @classmethod
    def _resolve_vehicle_preset(cls, value: Any) -> Any:
        return _resolve_preset("vehicles", value)

    @field_validator("controllers", mode="before")
    @classmethod
    def _resolve_controller_presets(cls, value: Any, info: ValidationInfo) -> Any:
        if not isinstance(value, list):
            return value
        folder = (info.context or {}).get("folder")
        return [_resolve_preset("controllers", item, folder) for item in value]

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        if self.dt >= self.duration:
            raise FieldValueError(
                ("dt",), f"dt ({self.dt} s) must be smaller than duration ({self.duration} s)"
            )
        ratio = self.duration / self.dt
        if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio):
            raise FieldValueError(
                ("duration",),
                f"duration ({self.duration} s) must be a whole number of steps dt ({self.dt} s); "
                f"e.g. duration {round(ratio) * self.dt:g} s",
            )
        if round(ratio) > MAX_STEPS:
            raise FieldValueError(
                ("duration",), f"duration/dt = {round(ratio)} steps exceeds the limit {MAX_STEPS}"
            )
        self._transition_fits_a_sample()
        names = [c.name for c in self.controllers]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            second = [i for i, n in enumerate(names) if n == duplicates[0]][1]
            raise FieldValueError(
                ("controllers", second, "name"),
                f"controller names must be unique; repeated: {duplicates}",
            )
        for i, d in enumerate(self.disturbances):
            if d.t_start >= self.duration:
                raise FieldValueError(
                    ("disturbances", i, "t_start"),
                    f"a disturbance starts at {d.t_start} s, after the run ends "
                    f"({self.duration} s)",
                )
        return self

    def _transition_fits_a_sample(self) -> None:
        """A minimum-jerk transition shorter than one sample dt would fall between samples:
        the controllers would see a jump with a sampled acceleration of up to 5.8 x step / T^2
        (or nothing), not the smooth transition asked for."""
        trajectory = self.trajectory
        where: tuple[str, ...] = ()
        transition = 0.0
        if isinstance(trajectory, HoverSpec) and trajectory.step is not None:
            where, transition = (
                ("trajectory", "step", "transition_time"),
                trajectory.step.transition_time,
            )
        elif isinstance(trajectory, SquareSpec) and trajectory.smoothing == "quintic":
            where, transition = ("trajectory", "transition_time"), trajectory.transition_time
        if 0.0 < transition < self.dt:
            raise FieldValueError(
                where,
                f"transition_time ({transition} s) is shorter than one sample dt ({self.dt} s), "
                "so it would fall between samples; give 0 for an ideal step or at least dt",
            )

    @model_validator(mode="after")
    def _fractional_options(self) -> Scenario:
        try:
            self.fractional.check(self.dt)
        except ValueError as exc:
            raise FieldValueError(("fractional", "options"), str(exc)) from None
        return self

    @model_validator(mode="after")
    def _hardware(self) -> Scenario:
        if self.rotors.enabled:
            needed = ("thrust_coeff", "torque_coeff", "arm_length")
            missing = [f for f in needed if getattr(self.plant_vehicle, f) is None]
            if missing:
                raise FieldValueError(
                    ("rotors", "enabled"),
                    f"the rotor model needs the vehicle's {', '.join(needed)}; vehicle "
                    f"{self.vehicle.name!r} lacks {', '.join(missing)} (give them in the vehicle "
                    "or use a preset with rotor data, e.g. os4)",
                )
        if self.sensors is not None:
            ratio = self.sensors.delay / self.dt
            if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio):
                raise FieldValueError(
                    ("sensors", "delay"),
                    f"delay ({self.sensors.delay} s) must be a whole number of samples dt "
                    f"({self.dt} s); e.g. delay {round(ratio) * self.dt:g} s",
                )
            if round(ratio) > self.n_steps:
                raise FieldValueError(
                    ("sensors", "delay"),
                    f"delay ({self.sensors.delay} s) is longer than the run ({self.duration} s)",
                )
        return self

    @property
    def n_steps(self) -> int:
        """Number of control steps, duration / dt."""
        return round(self.duration / self.dt)

    @property
    def plant_vehicle(self) -> VehicleSpec:
        """The simulated plant: the design vehicle with ``plant`` applied."""
        return self.plant.apply(self.vehicle)

    def resolved(self) -> dict[str, Any]:
        """The fully resolved scenario (presets expanded, defaults filled) as plain data.

        The hardware models and the ground are left out while they are off, and the wind's
        unused extensions (:meth:`WindSpec.omit_unused`), so that the fingerprints of
        scenarios written before they existed do not change. (Done here rather than in a
        pydantic wrap serializer, which would call back into Python on every dump,
        ``model_dump_json`` included.)
        """
        data = self.model_dump(mode="json", by_alias=True)
        if not self.rotors.enabled:
            data.pop("rotors", None)
        if self.sensors is None:
            data.pop("sensors", None)
        if self.thrust_limit is None:
            data.pop("thrust_limit", None)
        if not self.ground.enabled:
            data.pop("ground", None)
        WindSpec.omit_unused(data["wind"])
        return data

    def fingerprint(self) -> str:
        """Short SHA-256 of the resolved scenario; names the output folder.

        Remembered with a :class:`~quadsim.foundation.fields.TreeSnapshot` of the scenario: it
        is computed again only after a change (a field set anywhere, a list or dict of the
        tree edited), and checking that costs about a microsecond where serialising the
        scenario costs fifteen. The output folder, the sweep plan and the summary table each
        ask for it, so a scenario run from the command line is hashed once. A tree the
        snapshot cannot follow (a plugin's model that is not a ``StrictModel``) is compared by
        its pydantic JSON instead.
        """
        remembered = _FINGERPRINTS.get(id(self))
        if remembered is not None and remembered[0]() is self:
            _, snapshot, token, value = remembered
            if snapshot is not None:
                if snapshot.current(self):
                    return value
            elif token == self.model_dump_json(by_alias=True):
                return value  # a tree the snapshot cannot follow, unchanged
        value = self._fingerprint()
        snapshot = TreeSnapshot.take(self)
        token = "" if snapshot is not None else self.model_dump_json(by_alias=True)
        key = id(self)
        owner: weakref.ref[Scenario] = weakref.ref(self, lambda _: _forget(key, owner))
        _FINGERPRINTS[key] = (owner, snapshot, token, value)
        return value

    def _fingerprint(self) -> str:
        data = self.resolved()
        # The backend changes how, not what, is computed (results agree to round-off).
        data.pop("backend", None)
        return digest(data)


#: Remembered fingerprints by scenario id: (weak reference, snapshot, JSON token, value). Kept
#: outside the model: pydantic would initialise private attributes for every scenario made.
_FINGERPRINTS: dict[int, tuple[weakref.ref[Scenario], TreeSnapshot | None, str, str]] = {}


def _forget(key: int, owner: weakref.ref[Scenario]) -> None:
    """Drop a dead scenario's fingerprint (unless its id went to a newer one already)."""
    remembered = _FINGERPRINTS.get(key)
    if remembered is not None and remembered[0] is owner:
        del _FINGERPRINTS[key]


def _resolve_preset(kind: str, value: Any, folder: str | Path | None = None) -> Any:
    """Expand ``NAME`` or ``{preset: NAME, **overrides}`` into the preset's mapping.

    A controller preset may also be a YAML file, named by a path ending in ``.yaml`` or
    ``.yml`` (e.g. the ``best.yaml`` of ``quadsim tune``), relative to ``folder`` (the folder
    of the scenario file being read) or else to the working directory.
    """
    if isinstance(value, str):
        value = {"preset": value}
    if not isinstance(value, dict) or "preset" not in value:
        return value
    overrides = {k: v for k, v in value.items() if k != "preset"} if len(value) > 1 else {}
    name = value["preset"]
    if not isinstance(name, str):
        raise ValueError(f"preset must be a name, one of {list(presets.available(kind))}")
    if kind == "controllers" and name.endswith((".yaml", ".yml")):
        return _deep_merge(_preset_file(Path(folder or ".") / name), overrides)
    try:
        base = presets.load_preset(kind, name)
    except KeyError as exc:
        raise ValueError(exc.args[0]) from None
    # Validation builds new models and containers from the data, so the preset's own mapping
    # (a copy already) is read as it is when nothing is merged into it.
    return _deep_merge(base, overrides) if overrides else base


def _preset_file(path: Path) -> dict[str, Any]:
    """A controller preset read from a YAML file: one controller mapping."""
    # A ScenarioError naming the preset file; problems_from_validation passes its problems on.
    try:
        data = load_yaml_file(path, ScenarioError)
    except ScenarioError as exc:
        raise ScenarioError(f"controller preset file {exc.source}", exc.problems) from None
    if not isinstance(data, dict) or "type" not in data:
        raise ValueError(
            f"controller preset file {str(path)!r} must hold one controller mapping with a type"
        )
    return data


def _deep_merge(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _deep_merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def _rebuild_controller_union() -> None:
    # A controller type registered after this module was imported (in-process registration,
    # e.g. a notebook or a test) joins the union the scenario validates against.
    # list[the union]: a type built at run time, which type checkers cannot follow.
    union = types.GenericAlias(list, (spec_union(),))
    Scenario.model_fields["controllers"].annotation = cast("TypeForm[Any]", union)
    Scenario.model_rebuild(force=True)


controller_registry.on_register(_rebuild_controller_union)
