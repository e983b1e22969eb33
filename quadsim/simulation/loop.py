r"""The compiled closed-loop time loop.

At each control sample :math:`t_k = k\,\Delta t` of each lane (one simulated vehicle): the
sensors turn the true state into the measurement (optional), the cascade
(:mod:`quadsim.controllers.base`) forms the channel errors, the lane's control law
(its :class:`~quadsim.controllers.Controller`'s ``law``) returns thrust and torques, the
position loop and command filter prepare the next attitude command, the rotors turn the
command into what the plant receives (optional), and RK4 integrates the plant
(:func:`quadsim.plant.model.plant_derivative`) to :math:`t_{k+1}` with the inputs, wind and
disturbances held. Every equation lives in its own module as an ``@jit`` function; this module
only sequences them and moves data.

One compiled loop per controller type
    :func:`compiled_loop` builds, for each registered controller type, a copy of the loop
    template :func:`_advance` whose global ``controller_step`` is that type's law, and
    compiles it with numba (cached on disk under a name that carries a hash of the sources
    involved, so editing a law recompiles it). Plugins get the same treatment as built-ins.

Chunks
    Lanes are independent except through the far-field FFT blocks of the partitioned
    fractional operators' long segments, which run between *chunks* of samples (as long as
    the shortest such segment, 512 samples by default; the shorter segments are summed in the
    loop, :data:`quadsim.fractional.compiled.LOOP_SEGMENT`). So the loop advances each lane
    of a range ``j0 <= j < j1`` through a whole chunk ``k0 <= k < k1`` before the next lane
    (the lane's operator history stays in cache), and returns; which ranges and chunks run on
    which thread is :mod:`quadsim.simulation.driver`'s business.

Metrics and records
    After each chunk, a lane's samples of it (:mod:`quadsim.simulation.records`: a small
    sample-major buffer) go to the online metrics
    (:func:`quadsim.simulation.online_metrics.accumulate`) and, for a lane with a series, every
    ``every``-th of them into that series. Nothing else of a sample is kept, so without series
    the memory does not grow with the number of steps.
"""

from __future__ import annotations

import functools
import hashlib
import math
import re
import types
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..controllers.base import (
    COS_PHI,
    COS_THETA,
    DT,
    MASS,
    N_SIGNALS,
    N_WORK,
    STANDARD_DIAGNOSTICS,
    TIME,
    Controller,
    attitude_command,
    cascade_signals,
    filter_update,
)
from ..controllers.compile_errors import compile_error, run_error
from ..foundation.jit import GuardedDispatcher, bind_dispatchers, numba_module, source_digest
from ..fractional.compiled import step4  # noqa: F401  (a global of the laws' compiled code)
from ..plant.integrators import RK4, combine, stage_state
from ..plant.model import attitude_trig, ground_contact, plant_derivative_trig
from ..plant.rotors import mix_one, rotor_command, rotor_speed_at
from ..plant.sensors import sensor_measure
from .online_metrics import accumulate
from .records import (
    COS_TILT,
    DIAG,
    GUARD,
    INPUT,
    PHI_D,
    REF_POS,
    REF_YAW,
    STATE,
    THETA_D,
    Series,
    chunk_width,
)

__all__ = [
    "STANDARD_DIAGNOSTICS",
    "Exo",
    "Grid",
    "Group",
    "Hardware",
    "Plant",
    "Refs",
    "Series",
    "Status",
    "compiled_loop",
    "make_scratch",
]


class Grid(NamedTuple):
    """The time grid: dt [s], RK step h = dt / substeps [s], substeps and steps per run."""

    dt: float
    h: float
    substeps: int
    n_steps: int


class Refs(NamedTuple):
    """References, time-major (N+1, U, ...), and the trajectory row of each lane."""

    traj_of_lane: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    yaw: np.ndarray
    yaw_rate: np.ndarray
    yaw_acc: np.ndarray


class Plant(NamedTuple):
    """The simulated plant of every lane (``quadsim.plant.model.VehicleParams`` fields) and the
    height of its ground plane [m] (NaN: no ground, :func:`quadsim.plant.model.ground_contact`)."""

    mass: np.ndarray
    inertia: np.ndarray
    drag: np.ndarray
    rot_drag: np.ndarray
    rotor_inertia: np.ndarray
    gravity: np.ndarray
    ground: np.ndarray


class Exo(NamedTuple):
    """Wind and disturbances: constant wind (L, 3) or a series (N+1, R, 3); disturbance values
    (D, N+1) with their target (0 force, 1 torque), axis and lanes (D, L)."""

    wind: np.ndarray
    wind_series: np.ndarray
    use_series: bool
    run_of_lane: np.ndarray
    dist_values: np.ndarray
    dist_target: np.ndarray
    dist_axis: np.ndarray
    dist_mask: np.ndarray


class Hardware(NamedTuple):
    """Optional blocks per lane: thrust limit, rotors (mixer, saturation, lag), sensors."""

    thrust_max: np.ndarray
    rotor_on: np.ndarray
    rotor_b: np.ndarray
    rotor_d: np.ndarray
    rotor_arm: np.ndarray
    rotor_max_sq: np.ndarray
    rotor_rate: np.ndarray
    rotor_command: np.ndarray
    rotor_speed: np.ndarray
    sensor_on: np.ndarray
    sensor_bias: np.ndarray
    sensor_std: np.ndarray
    sensor_delay: np.ndarray
    sensor_run: np.ndarray
    sensor_ring: np.ndarray
    sensor_normals: np.ndarray


class Group(NamedTuple):
    """The lanes of one controller type: their ids, law parameters and state, the cascade's
    parameters and state, the design model (mass, g, inertia, drag, rotational drag) and where
    the law's diagnostics go among the recorded ones."""

    lanes: np.ndarray
    params: np.ndarray
    state: np.ndarray
    cascade_params: np.ndarray
    cascade_state: np.ndarray
    design: np.ndarray
    diag_slot: np.ndarray


class Metrics(NamedTuple):
    """The online metrics: their plan (:class:`quadsim.simulation.online_metrics.MetricPlan`)
    and accumulators, (L, N_ACC) and (L, S, N_SEG)."""

    plan: Any
    acc: np.ndarray
    seg: np.ndarray


class Status(NamedTuple):
    """Lane state between chunks: the plant state, alive flags, divergence sample, envelope."""

    state: np.ndarray
    alive: np.ndarray
    diverged_at: np.ndarray
    envelope: np.ndarray


class Scratch(NamedTuple):
    """Working memory of one call of the loop (one thread's lane range): allocated by the
    driver, so the compiled loop allocates nothing and counts no references."""

    flat: np.ndarray
    ks: np.ndarray
    chunk_rec: np.ndarray


#: The plant's integrator, classical RK4. Its tableau is a global of the loop, so numba
#: compiles it as constants: the stage loops unroll and the zero coefficients drop out. The
#: arithmetic is that of the tableau passed in as arrays, in less time per vehicle-step
#: (``benchmarks/bench_loop_cpu.py`` measures it).
RK_A, RK_B, RK_C = RK4.A, RK4.b, RK4.c
N_STAGES = RK4.b.shape[0]

#: Floats of :attr:`Scratch.flat`.
SCRATCH_SIZE = 12 * 4 + 4 * 7 + N_SIGNALS + N_WORK + 3 * 3 + 6 + 64


#: Floats kept free before and after each scratch array: 128 bytes, two cache lines (a line and
#: the neighbour the hardware prefetches with it).
SCRATCH_PAD = 16


def _padded(*shape: int) -> np.ndarray:
    """Zeros of ``shape``, alone on their cache lines: the threads' scratch arrays are small
    and allocated together, and two that shared a line would make the threads that write
    them every step wait on each other (false sharing)."""
    size = math.prod(shape)
    base = np.zeros(size + 2 * SCRATCH_PAD)
    return base[SCRATCH_PAD : SCRATCH_PAD + size].reshape(shape)


def make_scratch(chunk: int, n_diag: int) -> Scratch:
    """Scratch for a loop call over ``chunk`` samples with ``n_diag`` law diagnostics."""
    return Scratch(
        _padded(SCRATCH_SIZE + n_diag),
        _padded(N_STAGES, 12),
        _padded(chunk, chunk_width(n_diag)),
    )


def _advance(k0, k1, grid, refs, plant, exo, hw, group, ops, series, metrics, status, j0, j1,  # noqa: C901
             scratch):  # fmt: skip
    """Advance lanes j0 <= j < j1 of one controller group over samples k0 <= k < k1.

    A template: :func:`compiled_loop` binds ``controller_step`` to a controller's law.
    Compiled without numba's reference counting (``_nrt=False``): it allocates nothing (its
    working memory is ``scratch``), so no array needs counting, and a count on an array that
    every thread reads is an atomic operation on a shared cache line, once per view per step
    (the loop ran no faster on two threads than on one with them).
    """
    # Every field is unpacked once: reading an array out of a tuple inside the step loop
    # costs a reference count on an array all threads share (atomic, contended).
    n_steps, dt, h, substeps = grid.n_steps, grid.dt, grid.h, grid.substeps
    traj_of_lane, ref_pos, ref_vel, ref_acc = refs.traj_of_lane, refs.pos, refs.vel, refs.acc
    ref_yaw, ref_yaw_rate, ref_yaw_acc = refs.yaw, refs.yaw_rate, refs.yaw_acc
    wind, wind_series, use_series, run_of_lane = (
        exo.wind,
        exo.wind_series,
        exo.use_series,
        exo.run_of_lane,
    )
    dist_values, dist_target, dist_axis, dist_mask = (
        exo.dist_values,
        exo.dist_target,
        exo.dist_axis,
        exo.dist_mask,
    )
    thrust_max, rotor_on, rotor_b, rotor_d = hw.thrust_max, hw.rotor_on, hw.rotor_b, hw.rotor_d
    rotor_arm, rotor_max_sq, rotor_rate = hw.rotor_arm, hw.rotor_max_sq, hw.rotor_rate
    rotor_cmd, rotor_spd = hw.rotor_command, hw.rotor_speed
    sensor_on, sensor_bias, sensor_std = hw.sensor_on, hw.sensor_bias, hw.sensor_std
    sensor_delay, sensor_run, sensor_ring, sensor_normals = (
        hw.sensor_delay,
        hw.sensor_run,
        hw.sensor_ring,
        hw.sensor_normals,
    )
    lanes, g_params, g_state, g_cp, g_cs = (
        group.lanes,
        group.params,
        group.state,
        group.cascade_params,
        group.cascade_state,
    )
    g_design, diag_slot = group.design, group.diag_slot
    s_states, s_inputs, s_diag = series.states, series.inputs, series.diag
    s_rotor_speed, s_rotor_saturated, s_measured = (
        series.rotor_speed,
        series.rotor_saturated,
        series.measured,
    )
    s_low, s_high, s_offset, s_every = series.low, series.high, series.offset, series.every
    extremes = series.extremes
    m_plan, m_acc, m_seg = metrics.plan, metrics.acc, metrics.seg
    ground_of = plant.ground
    lane_state, lane_alive, diverged_at, envelope = (
        status.state,
        status.alive,
        status.diverged_at,
        status.envelope,
    )
    n_stages = N_STAGES
    n_dist = dist_values.shape[0]
    n_diag = diag_slot.shape[0]
    # Views of the scratch: one lane's working arrays.
    flat = scratch.flat
    y, y_old, seen, ys = flat[0:12], flat[12:24], flat[24:36], flat[36:48]
    u, u_stage, speed, speed_sq = flat[48:52], flat[52:56], flat[56:60], flat[60:64]
    rotor_work, command, held = flat[64:68], flat[68:72], flat[72:76]
    sig = flat[76 : 76 + N_SIGNALS]
    work = flat[76 + N_SIGNALS : 76 + N_SIGNALS + N_WORK]
    at = 76 + N_SIGNALS + N_WORK
    w_l, f_l, t_l = flat[at : at + 3], flat[at + 3 : at + 6], flat[at + 6 : at + 9]
    trig = flat[at + 9 : at + 15]
    diag = flat[SCRATCH_SIZE : SCRATCH_SIZE + n_diag]
    ks = scratch.ks
    # One lane's samples of this chunk, sample-major (quadsim.simulation.records columns).
    n_std = 3
    chunk_rec = scratch.chunk_rec
    rotor_col = DIAG + n_diag
    saturated_col = rotor_col + 4
    measured_col = saturated_col + 1
    for j in range(j0, j1):
        gl = lanes[j]
        for i in range(12):
            y[i] = lane_state[gl, i]
        m_p, g_p = plant.mass[gl], plant.gravity[gl]
        inertia_p, drag_p, kr_p = plant.inertia[gl], plant.drag[gl], plant.rot_drag[gl]
        jr = plant.rotor_inertia[gl]
        ground = ground_of[gl]
        for i in range(11):
            sig[MASS + i] = g_design[j, i]
        sig[DT] = dt
        cp, cs = g_cp[j], g_cs[j]
        params, cstate = g_params[j], g_state[j]
        tr = traj_of_lane[gl]
        rotor = rotor_on[gl]
        sensor = sensor_on[gl]
        limit = thrust_max[gl]
        b_r, d_r, l_r = rotor_b[gl], rotor_d[gl], rotor_arm[gl]
        max_sq, rate = rotor_max_sq[gl], rotor_rate[gl]
        lagged = rotor and rate > 0.0
        bias, noise_std = sensor_bias[gl], sensor_std[gl]
        delay, ring = sensor_delay[gl], sensor_ring[gl if sensor else 0]
        srun = sensor_run[gl]
        for i in range(4):
            command[i] = rotor_cmd[gl, i]
            held[i] = rotor_spd[gl, i]
        for k in range(k0, k1):
            row = k - k0
            # --- measurement ---
            if sensor:
                sensor_measure(y, k, bias, noise_std, sensor_normals[row, srun], delay, ring,
                               seen)  # fmt: skip
            else:
                for i in range(12):
                    seen[i] = y[i]
            # --- cascade and law ---
            attitude_trig(seen, trig)
            guard = cascade_signals(seen, trig, ref_pos, ref_vel, ref_acc, ref_yaw, ref_yaw_rate,
                                    ref_yaw_acc, k, tr, cp, cs, sig)  # fmt: skip
            sig[TIME] = k * dt
            controller_step(params, cstate, sig, ops, j, k, u, diag, work)  # noqa: F821
            attitude_command(seen, trig, u[0], ref_pos, ref_vel, ref_acc, k, tr, cp, cs, sig)
            chunk_rec[row, PHI_D] = cs[0]
            chunk_rec[row, THETA_D] = cs[1]
            chunk_rec[row, GUARD] = 1.0 if guard else 0.0
            # cos(phi) cos(theta) of the true attitude: the cascade's, unless a sensor
            # stands between the two.
            if sensor:
                chunk_rec[row, COS_TILT] = math.cos(y[6]) * math.cos(y[7])
            else:
                chunk_rec[row, COS_TILT] = sig[COS_PHI] * sig[COS_THETA]
            for c in range(n_diag):
                chunk_rec[row, DIAG + c] = diag[c]
            filter_update(cp, cs)

            # --- what the plant receives ---
            alive = lane_alive[gl]
            if not alive:
                for c in range(4):
                    u[c] = 0.0
            if limit == limit:  # opt-in thrust limit: u1 in [0, limit] (NaN: none)
                u[0] = min(max(u[0], 0.0), limit)
            residual = 0.0
            if rotor:
                saturated = rotor_command(u, b_r, d_r, l_r, max_sq, command, rotor_work)
                if k == 0:  # trimmed start: the rotors rest at their first command
                    for i in range(4):
                        held[i] = command[i]
                rotor_speed_at(command, held, rate, 0.0, speed)
                for i in range(4):
                    speed_sq[i] = speed[i] * speed[i]
                mix_one(speed_sq, b_r, d_r, l_r, u)
                residual = speed[0] - speed[1] + speed[2] - speed[3]
                if not alive:
                    for c in range(4):
                        u[c] = 0.0
                for i in range(4):
                    chunk_rec[row, rotor_col + i] = speed[i]
                chunk_rec[row, saturated_col] = 1.0 if saturated else 0.0
            if sensor:
                for i in range(12):
                    chunk_rec[row, measured_col + i] = seen[i]
            for i in range(12):
                chunk_rec[row, STATE + i] = y[i]
            for c in range(4):
                chunk_rec[row, INPUT + c] = u[c]
            for i in range(3):
                chunk_rec[row, REF_POS + i] = ref_pos[k, tr, i]
            chunk_rec[row, REF_YAW] = ref_yaw[k, tr]
            if k == n_steps:
                break

            # --- exogenous inputs of sample k ---
            for i in range(3):
                w_l[i] = wind_series[k, run_of_lane[gl], i] if use_series else wind[gl, i]
                f_l[i] = 0.0
                t_l[i] = 0.0
            for d in range(n_dist):
                value = dist_values[d, k]
                if value != 0.0 and dist_mask[d, gl]:
                    if dist_target[d] == 0:
                        f_l[dist_axis[d]] += value
                    else:
                        t_l[dist_axis[d]] += value

            # --- plant: RK substeps with the inputs held (lagged rotors: exact at each stage) ---
            for i in range(12):
                y_old[i] = y[i]
            t0 = k * dt
            for sub in range(substeps):
                for s in range(n_stages):
                    stage_state(y, ks, s, h, RK_A, ys)
                    if lagged:
                        offset = ((t0 + sub * h) + RK_C[s] * h) - t0
                        rotor_speed_at(command, held, rate, offset, speed)
                        for i in range(4):
                            speed_sq[i] = speed[i] * speed[i]
                        mix_one(speed_sq, b_r, d_r, l_r, u_stage)
                        if not alive:
                            for c in range(4):
                                u_stage[c] = 0.0
                        residual = speed[0] - speed[1] + speed[2] - speed[3]
                    else:
                        for c in range(4):
                            u_stage[c] = u[c]
                    # The first stage's state is y, whose angles the cascade has just read
                    # unless a sensor stands between them.
                    if sensor or sub > 0 or s > 0:
                        attitude_trig(ys, trig)
                    plant_derivative_trig(ys, trig[0], trig[1], trig[2], trig[3], trig[4],
                                          trig[5], u_stage, m_p, inertia_p, drag_p, kr_p, g_p,
                                          jr * residual, w_l, f_l, t_l, ks[s])  # fmt: skip
                combine(y, ks, h, RK_B, ys)
                for i in range(12):
                    y[i] = ys[i]
                if ground == ground:
                    ground_contact(y, ground)
            if rotor:
                rotor_speed_at(command, held, rate, dt, speed)
                for i in range(4):
                    held[i] = speed[i]
            # NaN fails the comparison, so non-finite states count as outside the envelope.
            inside = True
            for i in range(12):
                if not (abs(y[i]) <= envelope[gl, i]):
                    inside = False
            if alive and not inside:
                diverged_at[gl] = k + 1
                lane_alive[gl] = False
                for i in range(12):
                    y[i] = y_old[i]
        for i in range(12):
            lane_state[gl, i] = y[i]
        for i in range(4):
            rotor_cmd[gl, i] = command[i]
            rotor_spd[gl, i] = held[i]
        n_done = k1 - k0
        # --- the online metrics (a diverged lane's are NaN whatever they hold) ---
        if lane_alive[gl]:
            accumulate(chunk_rec, n_done, k0, gl, tr, m_plan, m_acc, m_seg,
                       saturated_col if rotor else -1)  # fmt: skip
        # --- the kept samples of a lane with a series ---
        off = s_offset[gl]
        if off < 0:
            continue
        every = s_every[gl]
        first = ((k0 + every - 1) // every) * every
        for i in range(12):
            for k in range(first, k1, every):
                s_states[i, off + k // every] = chunk_rec[k - k0, STATE + i]
        for c in range(4):
            for k in range(first, k1, every):
                s_inputs[c, off + k // every] = chunk_rec[k - k0, INPUT + c]
        for c in range(n_std):
            for k in range(first, k1, every):
                s_diag[c, off + k // every] = chunk_rec[k - k0, PHI_D + c]
        for c in range(n_diag):
            slot = diag_slot[c]
            for k in range(first, k1, every):
                s_diag[slot, off + k // every] = chunk_rec[k - k0, DIAG + c]
        if rotor:  # rotor series are full-width arrays whenever any lane has rotors
            for i in range(4):
                for k in range(first, k1, every):
                    s_rotor_speed[i, off + k // every] = chunk_rec[k - k0, rotor_col + i]
            for k in range(first, k1, every):
                s_rotor_saturated[0, off + k // every] = chunk_rec[k - k0, saturated_col]
        if sensor:
            for i in range(12):
                for k in range(first, k1, every):
                    s_measured[i, off + k // every] = chunk_rec[k - k0, measured_col + i]
        if extremes:
            # The extremes of the inputs over the samples each kept one stands for; NaN
            # propagates, as in numpy's minimum and maximum.
            for c in range(4):
                index = off + k0 // every
                phase = k0 % every
                for kk in range(n_done):
                    v = chunk_rec[kk, INPUT + c]
                    if phase == 0:
                        s_low[c, index] = v
                        s_high[c, index] = v
                    else:
                        if v < s_low[c, index] or v != v:
                            s_low[c, index] = v
                        if v > s_high[c, index] or v != v:
                            s_high[c, index] = v
                    phase += 1
                    if phase == every:
                        phase = 0
                        index += 1


# -- one compiled loop per controller type ------------------------------------------------------

_loops: dict[str, Any] = {}


#: Digest of this module as imported (the template's code is what was imported, whatever the
#: file holds later).
_OWN_DIGEST = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()


def _source_key(controller: type[Controller]) -> str:
    """Hash of the code a controller's compiled loop is made of.

    numba checks a cached function only against its own file; the loop's code also comes
    from every module it inlines (the law, its helpers, the cascade, the plant, the
    fractional step: every module with ``@jit`` functions of quadsim and of the law's own
    package). So the cache entry is named by the digests of those modules *as they were
    imported*
    (:func:`quadsim.foundation.jit.source_digest`) and of this module: editing any of them compiles
    afresh, and a process that imported older code never stores it under a newer name.
    """
    law = controller.law
    py_law = law.py_func if hasattr(law, "py_func") else law
    extra = _OWN_DIGEST + py_law.__module__ + py_law.__qualname__
    packages = ("quadsim", py_law.__module__.split(".")[0], controller.__module__.split(".")[0])
    return source_digest(packages, extra)[:12]


def compiled_loop(controller: type[Controller]) -> Any:
    """The compiled loop of one controller type (built and compiled once per process).

    Parameters
    ----------
    controller : type of quadsim.controllers.Controller
        The declaration; its ``law`` is bound as the loop's ``controller_step``.
    """
    key = f"{controller.__module__}.{controller.__qualname__}"
    if key in _loops:
        return _loops[key]
    numba = numba_module()
    from ..foundation.jit import cache_dir

    name = "_advance__" + re.sub(r"\W", "_", controller.type) + "__" + _source_key(controller)
    namespace = dict(_advance.__globals__)
    bind_dispatchers(namespace)  # so that numba inlines the inline="always" helpers
    # The law is inlined into the loop (numba IR inlining): a call per lane and sample would
    # pass the operator banks by value and count references to every array in them, atomic
    # operations on cache lines that all threads share (measured 10x slower, and slower on
    # two threads than on one).
    law = controller.law
    py_law = law.py_func if hasattr(law, "py_func") else law
    namespace["controller_step"] = numba.njit(inline="always")(py_law)
    code = _advance.__code__.replace(co_name=name, co_qualname=name)
    function = types.FunctionType(code, namespace, name, _advance.__defaults__)
    function.__qualname__ = name
    function.__module__ = __name__
    function.__doc__ = _advance.__doc__
    dispatcher = GuardedDispatcher(
        numba.njit(cache=cache_dir() is not None, nogil=True, _nrt=False)(function),
        f"the {controller.type} loop",
        functools.partial(compile_error, controller),  # the law's file, line and the reason
        translate_run=functools.partial(run_error, controller),  # NUMBA_BOUNDSCHECK=1
    )
    _loops[key] = dispatcher
    return dispatcher
