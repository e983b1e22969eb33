r"""What every controller shares: the cascade, the signals a law sees, and the declaration.

The cascade
-----------
Every controller is a *channel law* inside one cascade, run per lane (one simulated vehicle)
and per control sample by the compiled loop (:mod:`quadsim.simulation.loop`):

1. the desired roll/pitch of this sample are the *state* of a critically damped command filter
   (zero-order hold: the raw command of sample k affects the filter from sample k+1 on), so all
   four channel errors are known before the law runs (:func:`cascade_signals`);
2. the channel law turns the errors of z, phi, theta, psi into thrust and torques;
3. the position loop turns x/y errors and this sample's thrust into the raw roll/pitch command
   (the paper's small-angle inversion), clamped to the tilt limit, which feeds the filter
   (:func:`attitude_command`, :func:`filter_update`).

Step 1 is a deliberate ordering: it lets a law evaluate its fractional operators for all four
channels at once, and it is the exact (ZOH) discretisation of the filter, not an approximation.

Writing a controller
--------------------
A controller type is one subclass of :class:`Controller` in one module, registered with
:func:`quadsim.controllers.register` (built-ins) or the entry-point group
``quadsim.controllers`` (plugins). ``docs/controllers.md`` walks through an example; the rules:

1. Declare ``type`` (the YAML ``type:`` tag) and ``spec``, a pydantic model derived from
   :class:`ControllerSpecBase` with ``type: Literal["<type>"]`` and every gain with its unit and
   range in its description.
2. Implement :meth:`Controller.params`: the specs of a batch of lanes and their design model ->
   one row of floats per lane (gains, switching codes, anything derived once per run). Name
   the offsets of the row as module constants; the law reads them as compile-time constants.
   Declare the row's :class:`ParamLayout` as ``layout`` and registration checks its width.
3. Declare ``state_size`` and, if the state does not start at zero, implement
   :meth:`Controller.init` (params -> initial state rows). The loop owns the state; the law
   receives its lane's row and writes the new state into it. There is no other hidden state.
4. Declare ``n_fractional`` and implement :meth:`Controller.fractional_orders` if the law uses
   fractional operators (each acts on the four channels; orders in [-1, 1]). The scenario's
   ``fractional.method`` realises them; the law calls
   :func:`quadsim.fractional.compiled.step4` on ``ops[i]``.
5. Write the law, ``law(params, state, signals, ops, lane, k, u, diag, work)``, as a scalar
   function decorated with :func:`quadsim.foundation.jit.jit`: read the sample's signals at the
   offsets below (``signals[E + c]`` ...), write the thrust and torques into ``u[0:4]`` [N, N m] and
   the declared ``diagnostics`` into ``diag``. ``work`` is scratch of :data:`N_WORK` floats
   (contents undefined on entry; take views such as ``work[0:4]`` instead of allocating, the
   law runs once per lane and sample). ``lane`` and ``k`` (sample index) are what
   :func:`~quadsim.fractional.compiled.step4` needs. Only nopython-compilable code: scalars,
   arrays, ``math``, and other ``@jit`` functions (:func:`rotational_drift`, :func:`switch`).
6. Declare ``diagnostics`` (names of per-sample signals recorded in the time series, e.g.
   ``s_z``) and ``sweep_names`` (short sweep names -> spec fields, e.g. ``{"beta": "beta"}``).
7. Test it with :mod:`quadsim.testing`: ``check_controller`` (what quadsim checks of every
   registered type), ``compare_law`` against an independent numpy implementation of the law
   (1e-12 on random samples; the built-ins also meet it against ``tests/oracle``),
   ``hover_check``, and a closed form of the law's own.

Registration checks a declaration against these rules (:mod:`.checks`; a plugin that fails is
refused with one warning line), and before a type's loop first runs, the law's Python form
runs on arrays of exactly the declared sizes (:mod:`.dry_run`): an index outside an argument
is an error naming it, not a write into another lane's memory.

Signals of one sample (``signals`` argument of a law)
-----------------------------------------------------
====================  =====================================================================
offset                content
====================  =====================================================================
``E + c``             tracking error e = reference - measured, channel c = z, phi, theta,
                      psi [m, rad] (yaw wrapped to (-pi, pi])
``E_DOT + c``         its rate [m/s, rad/s] (reference derivative - measured rate)
``ACC_D + c``         the reference's second derivative [m/s^2, rad/s^2]
``COS_TILT``          cos(phi) cos(theta), floored by the singularity guard [-]
``ETA_DOT + i``       Euler angle rates of the measured state, i = phi, theta, psi [rad/s]
``Y + i``             the measured 12-state (``quadsim.plant.model`` order and units)
``MASS``, ``GRAVITY``  design mass [kg] and gravity [m/s^2]
``INERTIA + i``       design inertia (Ix, Iy, Iz) [kg m^2]
``DRAG + i``          design translational drag (Kt x, y, z) [N s/m]
``ROT_DRAG + i``      design rotational drag (Kr) [N m s/rad]
``DT``, ``TIME``      sample time [s] and the time of this sample [s]
``SIN_PHI`` ...       sin and cos of the measured roll and pitch (``SIN_PHI``, ``COS_PHI``,
                      ``SIN_THETA``, ``COS_THETA``), computed once per sample
====================  =====================================================================
"""

from __future__ import annotations

import builtins
import math
import operator
from itertools import chain
from typing import Any, ClassVar

import numpy as np
from pydantic import Field

from ..foundation.fields import MAX_GAIN, StrictModel, channel_tuples
from ..foundation.jit import LazyFunction, jit
from ..plant.model import VehicleParams

__all__ = [
    "ACC_D",
    "CHANNEL_NAMES",
    "COS_PHI",
    "COS_THETA",
    "COS_TILT",
    "DRAG",
    "DT",
    "E",
    "ETA_DOT",
    "E_DOT",
    "GRAVITY",
    "INERTIA",
    "MASS",
    "N_CASCADE_PARAMS",
    "N_CASCADE_STATE",
    "N_SIGNALS",
    "N_WORK",
    "NAME_MAX_LENGTH",
    "NAME_PATTERN",
    "ROT_DRAG",
    "SIN_PHI",
    "SIN_THETA",
    "STANDARD_DIAGNOSTICS",
    "SWITCH_CODES",
    "TIME",
    "Y",
    "Controller",
    "ControllerSpecBase",
    "OuterLoopSpec",
    "ParamLayout",
    "attitude_command",
    "cascade_params",
    "cascade_signals",
    "clip",
    "filter_update",
    "rotational_drift",
    "sign",
    "switch",
    "wrap_angle",
]

#: Channel order of every four-channel quantity: altitude, roll, pitch, yaw.
CHANNEL_NAMES = ("z", "phi", "theta", "psi")

# -- the signals of one sample ----------------------------------------------------------------
E, E_DOT, ACC_D, COS_TILT, ETA_DOT, Y = 0, 4, 8, 12, 13, 16
MASS, GRAVITY, INERTIA, DRAG, ROT_DRAG = 28, 29, 30, 33, 36
DT, TIME = 39, 40
SIN_PHI, COS_PHI, SIN_THETA, COS_THETA = 41, 42, 43, 44
N_SIGNALS = 45
#: Floats of scratch a law gets (``work``).
N_WORK = 32

#: Controller names label tables and folders: letters, digits, _ and -, at most this long.
NAME_PATTERN = r"^[A-Za-z][A-Za-z0-9_\-]*$"
NAME_MAX_LENGTH = 64

#: Codes of the switching functions in a law's parameter row.
SWITCH_CODES = {"sign": 0, "sat": 1, "tanh": 2}

#: Diagnostics the cascade records for every lane: desired roll and pitch (the command
#: filter's output) and whether the singularity guard floored cos(phi) cos(theta). A law's
#: own diagnostics must use other names.
STANDARD_DIAGNOSTICS = ("phi_d", "theta_d", "guard")


# -- schema -----------------------------------------------------------------------------------


#: Largest command-filter bandwidth [rad/s] (16 kHz): beyond any attitude loop, and small
#: enough that the filter's parameters (its square) and derivatives stay far from overflow.
MAX_FILTER_BANDWIDTH = 1e5


class OuterLoopSpec(StrictModel):
    """Position loop shared by every attitude-based controller (x/y errors -> roll/pitch)."""

    kp: float = Field(
        1.0,
        gt=0,
        le=MAX_GAIN,
        description="x/y position gain Kp [1/s^2], in (0, 1e6] (natural frequency^2)",
    )
    kd: float = Field(2.0, gt=0, le=MAX_GAIN, description="x/y velocity gain Kd [1/s], in (0, 1e6]")
    tilt_limit_deg: float = Field(
        30.0, gt=0, lt=85, description="clamp of the commanded |roll|, |pitch| [deg], in (0, 85)"
    )
    filter_bandwidth: float = Field(
        40.0,
        gt=0,
        le=MAX_FILTER_BANDWIDTH,
        description=(
            "natural frequency of the critically damped command filter that produces the desired "
            "roll/pitch and their first two derivatives [rad/s], in (0, 1e5]"
        ),
    )


class ControllerSpecBase(StrictModel):
    """Fields every controller has; a controller's spec derives from this (rule 1)."""

    name: str = Field(
        description="label of this controller in tables and files; letters, digits, _ and -",
        pattern=NAME_PATTERN,
        max_length=NAME_MAX_LENGTH,
    )
    outer: OuterLoopSpec = Field(default_factory=OuterLoopSpec, description="position loop")
    singularity_limit_deg: float = Field(
        85.0,
        gt=0,
        lt=90,
        description=(
            "thrust singularity guard: cos(phi)cos(theta) is floored at cos of this angle [deg], "
            "in (0, 90)"
        ),
    )


def label_field(default: str) -> Any:
    """The ``name`` field of a controller spec with its default label."""
    return Field(
        default,
        description="label in tables and files",
        pattern=NAME_PATTERN,
        max_length=NAME_MAX_LENGTH,
    )


# -- the declaration --------------------------------------------------------------------------


class ParamLayout:
    """Named slices of a law's parameter row: ``ParamLayout(kp=4, kd=4, mass_hat=1)``.

    ``layout.kp`` is the offset of ``kp`` (use it as a module constant in the law) and
    :meth:`pack` fills rows from named arrays.
    """

    def __init__(self, **sizes: int):
        self.sizes = dict(sizes)
        self.offsets: dict[str, int] = {}
        offset = 0
        for name, size in sizes.items():
            self.offsets[name] = offset
            offset += size
        self.size = offset

    def __getattr__(self, name: str) -> int:
        try:
            return self.__dict__["offsets"][name]
        except KeyError:
            raise AttributeError(name) from None

    def pack(self, n_lanes: int, **values: Any) -> np.ndarray:
        """Rows (n_lanes, size) from one value per field: a scalar, (L,) or (L, size)."""
        if set(values) != set(self.sizes):
            missing = sorted(set(self.sizes) - set(values))
            extra = sorted(set(values) - set(self.sizes))
            raise ValueError(f"parameter row: missing {missing}, unknown {extra}")
        out = np.empty((n_lanes, self.size))
        for name, size in self.sizes.items():
            block = np.asarray(values[name], dtype=float)
            if block.ndim == 1:
                block = block[:, None]  # one value per lane
            out[:, self.offsets[name] : self.offsets[name] + size] = np.broadcast_to(
                block, (n_lanes, size)
            )
        return out


class Controller:
    """Declaration of one controller type: everything the rest of quadsim derives from it.

    Subclasses set the class attributes and implement :meth:`params` (and, where needed,
    :meth:`init` and :meth:`fractional_orders`); see the numbered rules of this module.

    Attributes
    ----------
    type : str
        The YAML ``type:`` tag.
    spec : type of ControllerSpecBase
        The pydantic spec of one controller of this type.
    law : LazyFunction
        ``law(params, state, signals, ops, lane, k, u, diag, work)``, compiled (``@jit``).
    state_size : int
        Floats of controller state per lane.
    n_fractional : int
        Fractional operators (four channels each) the law uses.
    diagnostics : tuple of str
        Per-sample diagnostics the law writes into ``diag``, in order.
    sweep_names : dict
        Short sweep names -> spec field (by alias), e.g. ``{"lambda": "lambda"}``.
    preset : str or None
        Name of a shipped preset of this type (``configs/controllers``), if any.
    layout : ParamLayout or None
        The layout of the parameter row, if the type has one: the registry then checks that
        :meth:`params` returns rows of its size.
    color : str or None
        Its colour in every figure, a hex RGB string such as ``"#0072B2"``; None lets the
        figures pick one from a fixed palette (:func:`quadsim.results.plotting.controller_colors`).
    """

    type: ClassVar[str]
    spec: ClassVar[builtins.type[ControllerSpecBase]]  # (``type`` here is the attribute above)
    law: ClassVar[LazyFunction]
    state_size: ClassVar[int] = 0
    n_fractional: ClassVar[int] = 0
    diagnostics: ClassVar[tuple[str, ...]] = ()
    sweep_names: ClassVar[dict[str, str]] = {}
    preset: ClassVar[str | None] = None
    layout: ClassVar[ParamLayout | None] = None
    color: ClassVar[str | None] = None

    @classmethod
    def params(cls, specs: list, design: VehicleParams, dt: float) -> np.ndarray:
        """Parameter rows, shape (L, P), of lanes with these specs and design models."""
        raise NotImplementedError

    @classmethod
    def init(cls, params: np.ndarray) -> np.ndarray:
        """Initial controller state, shape (L, state_size); zeros by default."""
        return np.zeros((params.shape[0], cls.state_size))

    @classmethod
    def fractional_orders(cls, params: np.ndarray) -> tuple[np.ndarray, ...]:
        """Orders of the law's fractional operators, one (L, 4) array each."""
        return ()

    @staticmethod
    def per_channel(specs: list, field: str) -> np.ndarray:
        """Gains of one per-channel field as an (L, 4) array."""
        gains = list(map(operator.attrgetter(field), specs))
        # one C-level pass over thousands of specs: floats straight into the array
        values = chain.from_iterable(channel_tuples(gains))
        return np.fromiter(values, float, count=4 * len(specs)).reshape(len(specs), 4)

    @staticmethod
    def switch_codes(specs: list) -> np.ndarray:
        """The ``switching`` field of sliding-mode specs as codes (:data:`SWITCH_CODES`)."""
        return np.array([SWITCH_CODES[s.switching] for s in specs], dtype=float)


# -- the cascade (compiled, per lane) ----------------------------------------------------------

#: Per-lane cascade parameters: kp_xy, kd_xy, tilt limit, cos guard, filter w^2, 2w,
#: transition Phi (4), input Gamma (2).
N_CASCADE_PARAMS = 12
#: Per-lane cascade state: filter value (2), filter rate (2), held raw command (2).
N_CASCADE_STATE = 6


#: The fields of a spec :func:`cascade_params` reads, in one call per spec.
_CASCADE_FIELDS = operator.attrgetter(
    "outer.kp", "outer.kd", "outer.filter_bandwidth", "outer.tilt_limit_deg",
    "singularity_limit_deg",
)  # fmt: skip


def cascade_params(specs: list, dt: float) -> np.ndarray:
    r"""Cascade parameter rows (L, :data:`N_CASCADE_PARAMS`) from controller specs.

    The command filter :math:`\ddot x_f = \omega^2 (r - x_f) - 2\omega\,\dot x_f` is
    discretised exactly for a held input: with :math:`a = \omega h`,
    :math:`\Phi = e^{-a}\begin{pmatrix}1+a & h\\ -\omega a & 1-a\end{pmatrix}`,
    :math:`\Gamma = (1 - e^{-a}(1+a),\; \omega a e^{-a})^T`.
    """
    read = map(_CASCADE_FIELDS, specs)
    rows = np.fromiter(chain.from_iterable(read), float, count=5 * len(specs)).reshape(-1, 5)
    w = rows[:, 2]
    a = w * dt
    decay = np.exp(-a)
    out = np.empty((len(specs), N_CASCADE_PARAMS))
    out[:, 0] = rows[:, 0]
    out[:, 1] = rows[:, 1]
    out[:, 2] = np.deg2rad(rows[:, 3])
    out[:, 3] = np.cos(np.deg2rad(rows[:, 4]))
    out[:, 4] = w * w
    out[:, 5] = 2.0 * w
    out[:, 6] = decay * (1 + a)
    out[:, 7] = decay * dt
    out[:, 8] = -decay * w * a
    out[:, 9] = decay * (1 - a)
    out[:, 10] = 1.0 - decay * (1 + a)
    out[:, 11] = w * a * decay
    return out


@jit(inline="always")
def clip(x, lo, hi):
    """np.clip for scalars (NaN propagates)."""
    if x != x:
        return x
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


@jit(inline="always")
def sign(x):
    """np.sign for scalars (0 and NaN map to themselves)."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x


@jit(inline="always")
def wrap_angle(angle):
    """Wrap to (-pi, pi]: a yaw error of 2 pi is no error."""
    # np.pi - np.mod(np.pi - angle, 2 pi); numba's float % is Python's (= np.mod)
    return np.pi - (np.pi - angle) % (2.0 * np.pi)


@jit(inline="always")
def switch(code, surface, boundary):
    """Switching function of a sliding mode law: sgn(S) (code 0), sat(S/eps) (1), tanh(S/eps)."""
    if code == 0:
        return sign(surface)
    if code == 1:
        return clip(surface / boundary, -1.0, 1.0)
    return math.tanh(surface / boundary)


@jit(inline="always")
def rotational_drift(signals, ix, iy, iz, axis):
    r"""Body angular acceleration without torques of a model with inertia (ix, iy, iz),
    :math:`\hat f(\omega)` on ``axis`` 0, 1, 2: ``((I_y - I_z) q r - K_r p) / I_x`` and its
    cyclic counterparts, with the design rotational drag (no rotor term: the design model has
    no rotor speed measurement)."""
    p, q, r = signals[Y + 9], signals[Y + 10], signals[Y + 11]
    if axis == 0:
        return ((iy - iz) * q * r - signals[ROT_DRAG] * p) / ix
    if axis == 1:
        return ((iz - ix) * p * r - signals[ROT_DRAG + 1] * q) / iy
    return ((ix - iy) * p * q - signals[ROT_DRAG + 2] * r) / iz


@jit(inline="always")
def cascade_signals(
    y, trig, ref_pos, ref_vel, ref_acc, ref_yaw, ref_yaw_rate, ref_yaw_acc, k, tr, cp, cs, sig
):
    """Fill the per-sample part of ``sig`` (errors, rates, desired accelerations, tilt, the
    measured state) from the measurement ``y`` and the sines and cosines of its Euler angles
    ``trig`` (:func:`quadsim.plant.model.attitude_trig`), the reference (sample k of trajectory
    tr of the time-major reference arrays) and the command filter.

    Returns whether the singularity guard is active (cos tilt floored).
    """
    theta, psi = y[7], y[8]
    p, q, r = y[9], y[10], y[11]
    s_phi, c_phi = trig[0], trig[1]
    s_theta, c_theta = trig[2], trig[3]
    sig[SIN_PHI] = s_phi
    sig[COS_PHI] = c_phi
    sig[SIN_THETA] = s_theta
    sig[COS_THETA] = c_theta
    qs_rc = q * s_phi + r * c_phi
    er0 = p + qs_rc * math.tan(theta)
    er1 = q * c_phi - r * s_phi
    er2 = qs_rc / c_theta
    sig[E] = ref_pos[k, tr, 2] - y[2]
    sig[E_DOT] = ref_vel[k, tr, 2] - y[5]
    sig[ACC_D] = ref_acc[k, tr, 2]
    for c in range(2):
        # the filter's acceleration while the raw command of the last sample is held
        sig[ACC_D + 1 + c] = cp[4] * (cs[4 + c] - cs[c]) - cp[5] * cs[2 + c]
        sig[E + 1 + c] = cs[c] - y[6 + c]
    sig[E_DOT + 1] = cs[2] - er0
    sig[E_DOT + 2] = cs[3] - er1
    sig[E + 3] = wrap_angle(ref_yaw[k, tr] - psi)
    sig[E_DOT + 3] = ref_yaw_rate[k, tr] - er2
    sig[ACC_D + 3] = ref_yaw_acc[k, tr]
    sig[ETA_DOT] = er0
    sig[ETA_DOT + 1] = er1
    sig[ETA_DOT + 2] = er2
    for i in range(12):
        sig[Y + i] = y[i]
    cos_tilt = c_phi * c_theta
    guard = cos_tilt < cp[3]
    sig[COS_TILT] = cp[3] if guard else cos_tilt
    return guard


@jit(inline="always")
def attitude_command(y, trig, thrust_cmd, ref_pos, ref_vel, ref_acc, k, tr, cp, cs, sig):
    """Position loop: the raw roll/pitch command (into ``cs[4:6]``) for this sample's thrust,
    with ``trig`` the sines and cosines of the measured Euler angles (as for
    :func:`cascade_signals`)."""
    m_hat = sig[MASS]
    ax = (
        ref_acc[k, tr, 0] + sig[DRAG] / m_hat * y[3]
        + cp[0] * (ref_pos[k, tr, 0] - y[0]) + cp[1] * (ref_vel[k, tr, 0] - y[3])
    )  # fmt: skip
    ay = (
        ref_acc[k, tr, 1] + sig[DRAG + 1] / m_hat * y[4]
        + cp[0] * (ref_pos[k, tr, 1] - y[1]) + cp[1] * (ref_vel[k, tr, 1] - y[4])
    )  # fmt: skip
    # A vanishing or negative thrust cannot tilt the vehicle usefully; floor it so the
    # inversion stays finite (the tilt clamp then bounds the command).
    floor = 1e-3 * m_hat * sig[GRAVITY]
    thrust = thrust_cmd if (thrust_cmd >= floor or thrust_cmd != thrust_cmd) else floor
    c_psi, s_psi = trig[5], trig[4]
    scale = m_hat / thrust
    theta_cmd = scale * (ax * c_psi + ay * s_psi)
    phi_cmd = scale * (ax * s_psi - ay * c_psi)
    lim = cp[2]
    cs[4] = clip(phi_cmd, -lim, lim)
    cs[5] = clip(theta_cmd, -lim, lim)


@jit(inline="always")
def filter_update(cp, cs):
    """Advance the command filter one step with the raw command ``cs[4:6]`` held."""
    for c in range(2):
        v_old, r_old = cs[c], cs[2 + c]
        cs[c] = cp[6] * v_old + cp[7] * r_old + cp[10] * cs[4 + c]
        cs[2 + c] = cp[8] * v_old + cp[9] * r_old + cp[11] * cs[4 + c]
