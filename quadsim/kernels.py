r"""Compiled (numba) backend of the closed-loop time loop: ``backend: numba``.

The numpy loop of :meth:`quadsim.simulation.BatchSimulation.run` is the tested reference; this
module runs the same arithmetic, operation by operation in the same order, as one compiled
kernel per controller group, so the two agree to round-off (the only reordered sums are the
near-field dot products of the fractional operators; see ``tests/test_kernels.py``).

Because every lane is independent between two far-field updates of the fractional operators,
the kernel advances each lane through a whole *chunk* of samples (the near-field length ``b``
of :class:`~quadsim.fractional.PartitionedOperator`, 64 by default) before Python takes over:
the loop over lanes is the outer one and the loop over the chunk's samples the inner one,
which keeps each lane's operator history in cache. Between chunks the far-field FFT blocks of
the operators run in numpy/scipy exactly as in the reference
(:meth:`PartitionedOperator._add_far_field`), so the per-step Python work is gone and the
per-chunk work is a handful of calls.

Large batches run on several cores: the lanes are split into contiguous ranges, and each range
runs a chunk (kernel, then the far-field blocks of its own operator rows) in its own Python
thread; the kernel releases the GIL (``nogil``) and scipy's FFTs do too. The ranges share no
written memory, so the records are bitwise those of one thread. Plain threads rather than
numba's ``prange``: with numba's default (OpenMP) threading layer a process that forks after a
parallel region aborts, and sweeps fork process pools. :func:`set_threads` (or
``QUADSIM_NUM_THREADS``) sets the number of threads; the default is the usable cores.

Covered: controllers ``fbl``, ``smc``, ``fosmc`` (fractional method ``partitioned``, the
default) and ``pid``, constant wind, turbulence/gust series, step and sinusoid disturbances,
divergence handling and every record of the numpy loop. Anything else (the robust and adaptive
FOSMC, other fractional methods, rotor and sensor models) runs on the numpy backend;
:func:`unsupported_reason` says why.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor, wait
from typing import TYPE_CHECKING

import numpy as np

try:  # numba is optional (extra "fast"); without it only the numpy backend exists
    import numba
    from numba import njit
except ImportError:  # pragma: no cover - exercised where numba is missing
    numba = None

if TYPE_CHECKING:
    from .simulation import BatchSimulation

#: Controller types the kernels implement, with their code in the kernel.
KERNEL_CONTROLLERS = {"fbl": 0, "smc": 1, "fosmc": 2, "pid": 3}
_SWITCH_CODES = {"sign": 0, "sat": 1, "tanh": 2}
#: Order of the per-sample diagnostics the kernel writes (as simulation.DIAGNOSTIC_NAMES).
_DIAGNOSTICS = ("phi_d", "theta_d", "guard", "s_z", "s_phi", "s_theta", "s_psi")


def available() -> bool:
    """Whether numba is importable (the compiled backend can run at all)."""
    return numba is not None


def unsupported_reason(sim: BatchSimulation) -> str | None:
    """Why the batch cannot run on the compiled backend, or None if it can."""
    if numba is None:
        return "numba is not installed (pip install 'quadsim[fast]')"
    if getattr(sim, "rotors", None) is not None:
        return "the rotor model runs on the numpy backend only"
    if getattr(sim, "sensors", None) is not None:
        return "the sensor model runs on the numpy backend only"
    for controller, _ids in sim.controllers:
        if controller.kind not in KERNEL_CONTROLLERS or type(controller).__name__ not in (
            "FeedbackLinearization",
            "SlidingMode",
            "FractionalSlidingMode",
            "PID",
        ):
            return f"controller type {controller.kind!r} has no compiled kernel"
        if controller.kind == "fosmc":
            for op in (controller._derivative, controller._integral):
                if op.method != "partitioned":
                    return f"fractional method {op.method!r} has no compiled kernel"
    return None


# -- the kernel -------------------------------------------------------------------------------

if numba is not None:

    @njit(cache=True, inline="always")
    def _clip(x, lo, hi):
        # np.clip = minimum(maximum(x, lo), hi), NaN propagating
        if x != x:
            return x
        if x < lo:
            return lo
        if x > hi:
            return hi
        return x

    @njit(cache=True, inline="always")
    def _sign(x):
        if x > 0.0:
            return 1.0
        if x < 0.0:
            return -1.0
        return x  # 0 (keeps NaN)

    @njit(cache=True, inline="always")
    def _wrap(angle):
        # np.pi - np.mod(np.pi - angle, 2 pi); numba's float % is Python's (= np.mod)
        return np.pi - (np.pi - angle) % (2.0 * np.pi)

    @njit(cache=True, inline="always")
    def _derivative(y, u, m, ix, iy, iz, drag, kr, g, jr_omega, wind, force, torque, dx):
        """model.state_derivative for one lane, same operation order."""
        phi, theta, psi = y[6], y[7], y[8]
        p, q, r = y[9], y[10], y[11]
        s_phi, c_phi = math.sin(phi), math.cos(phi)
        s_theta, c_theta = math.sin(theta), math.cos(theta)
        s_psi, c_psi = math.sin(psi), math.cos(psi)
        dx[0] = y[3]
        dx[1] = y[4]
        dx[2] = y[5]
        thrust_over_m = u[0] / m
        dx[3] = thrust_over_m * (c_phi * s_theta * c_psi + s_phi * s_psi)
        dx[4] = thrust_over_m * (c_phi * s_theta * s_psi - s_phi * c_psi)
        dx[5] = thrust_over_m * (c_phi * c_theta) - g
        for i in range(3):
            v_rel = y[3 + i] - wind[i]
            dx[3 + i] += (force[i] - drag[i] * v_rel) / m
        qs_rc = q * s_phi + r * c_phi
        dx[6] = p + qs_rc * s_theta / c_theta
        dx[7] = q * c_phi - r * s_phi
        dx[8] = qs_rc / c_theta
        dx[9] = ((iy - iz) * q * r - kr[0] * p - jr_omega * q + u[1] + torque[0]) / ix
        dx[10] = ((iz - ix) * p * r - kr[1] * q + jr_omega * p + u[2] + torque[1]) / iy
        dx[11] = ((ix - iy) * p * q - kr[2] * r + u[3] + torque[2]) / iz

    @njit(cache=True, inline="always")
    def _gl_step4(history, far, weights, wrow, scale, row0, n, x, out):
        """One PartitionedOperator step (near field + far field) at sample n of the four flat
        lanes row0 .. row0 + 3 (one vehicle's four channels): inputs x[c], outputs out[c].

        Each channel's near-field dot product is four interleaved partial sums, oldest first:
        a single running sum is one long chain of dependent additions, and numpy's matvec
        reorders the sum too (round-off level). Four partial sums alone still wait on the
        adder's latency; the four channels are independent, so they run interleaved, sixteen
        chains for the CPU to overlap (one channel at a time, this loop was about half of the
        kernel's time). Each channel's operations and their order are those of one channel
        alone, so the values are bitwise the same.
        """
        b = weights.shape[1]
        first = n - b + 1
        if first < 0:
            first = 0
        offset = b - (n + 1 - first) - first
        h0, h1, h2, h3 = history[row0], history[row0 + 1], history[row0 + 2], history[row0 + 3]
        w0, w1 = weights[wrow[row0]], weights[wrow[row0 + 1]]
        w2, w3 = weights[wrow[row0 + 2]], weights[wrow[row0 + 3]]
        h0[n] = x[0]
        h1[n] = x[1]
        h2[n] = x[2]
        h3[n] = x[3]
        a00 = a01 = a02 = a03 = 0.0
        a10 = a11 = a12 = a13 = 0.0
        a20 = a21 = a22 = a23 = 0.0
        a30 = a31 = a32 = a33 = 0.0
        i = first
        while i + 3 <= n:
            o = offset + i
            a00 += w0[o] * h0[i]
            a01 += w0[o + 1] * h0[i + 1]
            a02 += w0[o + 2] * h0[i + 2]
            a03 += w0[o + 3] * h0[i + 3]
            a10 += w1[o] * h1[i]
            a11 += w1[o + 1] * h1[i + 1]
            a12 += w1[o + 2] * h1[i + 2]
            a13 += w1[o + 3] * h1[i + 3]
            a20 += w2[o] * h2[i]
            a21 += w2[o + 1] * h2[i + 1]
            a22 += w2[o + 2] * h2[i + 2]
            a23 += w2[o + 3] * h2[i + 3]
            a30 += w3[o] * h3[i]
            a31 += w3[o + 1] * h3[i + 1]
            a32 += w3[o + 2] * h3[i + 2]
            a33 += w3[o + 3] * h3[i + 3]
            i += 4
        while i <= n:
            o = offset + i
            a00 += w0[o] * h0[i]
            a10 += w1[o] * h1[i]
            a20 += w2[o] * h2[i]
            a30 += w3[o] * h3[i]
            i += 1
        out[0] = (((a00 + a01) + (a02 + a03)) + far[row0, n]) * scale[row0]
        out[1] = (((a10 + a11) + (a12 + a13)) + far[row0 + 1, n]) * scale[row0 + 1]
        out[2] = (((a20 + a21) + (a22 + a23)) + far[row0 + 2, n]) * scale[row0 + 2]
        out[3] = (((a30 + a31) + (a32 + a33)) + far[row0 + 3, n]) * scale[row0 + 3]

    def _run_group(
        kind, switch, k0, k1, n_steps, substeps, dt, h, rk_a, rk_w,
        lanes, traj_of_lane, ref_pos, ref_vel, ref_acc, ref_yaw, ref_yaw_rate, ref_yaw_acc,
        state, alive, diverged_at, envelope,
        p_mass, p_inertia, p_drag, p_rot_drag, p_rotor_inertia, p_gravity,
        wind, wind_series, run_of_lane, dist_values, dist_target, dist_axis, dist_mask,
        d_mass, d_inertia, d_drag, d_rot_drag, d_gravity,
        kp_xy, kd_xy, tilt_limit, cos_guard,
        f_w2, f_w2x, f_phi, f_gamma, f_value, f_rate, command,
        kp, kd, ki, integral, lam, eta, k_sw, boundary, i_limit,
        hd, fd, wd, wrd, sd, hi, fi, wi, wri, si,
        rec_states, rec_inputs, rec_diag, j0, j1,
    ):  # fmt: skip
        """Advance lanes j0 <= j < j1 of one controller group over samples k0 <= k < k1."""
        use_series = wind_series.shape[0] > 0
        n_dist = dist_values.shape[0]
        # Scratch of one lane, allocated once per call (not per lane or per step: the step
        # loop is the hot path, and an allocation there costs as much as a derivative).
        y = np.empty(12)
        y_old = np.empty(12)
        u = np.empty(4)
        err = np.empty(4)
        erate = np.empty(4)
        dacc = np.empty(4)
        surf = np.empty(4)
        corr = np.empty(4)
        frac_d = np.empty(4)
        brackets = np.empty(4)
        w_l = np.empty(3)
        f_l = np.empty(3)
        t_l = np.empty(3)
        ks = np.empty((4, 12))
        ys = np.empty(12)
        incr = np.empty(12)
        # One lane's records of this chunk, sample-major (states, inputs, diagnostics): written
        # at each sample in cache, then copied out one record component at a time (below).
        n_rec = rec_states.shape[0] + rec_inputs.shape[0] + rec_diag.shape[0]
        chunk_rec = np.empty((k1 - k0, n_rec))
        for j in range(j0, j1):
            gl = lanes[j]
            for i in range(12):
                y[i] = state[gl, i]
            m_p, g_p = p_mass[gl], p_gravity[gl]
            ix_p, iy_p, iz_p = p_inertia[gl, 0], p_inertia[gl, 1], p_inertia[gl, 2]
            jr_omega = p_rotor_inertia[gl] * 0.0  # no rotor model on this backend
            m_hat, g_hat = d_mass[j], d_gravity[j]
            ix, iy, iz = d_inertia[j, 0], d_inertia[j, 1], d_inertia[j, 2]
            tr = traj_of_lane[gl]
            for k in range(k0, k1):
                # --- controller (CascadedController.compute) ---
                phi, theta, psi = y[6], y[7], y[8]
                p, q, r = y[9], y[10], y[11]
                s_phi, c_phi = math.sin(phi), math.cos(phi)
                c_theta = math.cos(theta)
                qs_rc = q * s_phi + r * c_phi
                er0 = p + qs_rc * math.tan(theta)
                er1 = q * c_phi - r * s_phi
                er2 = qs_rc / c_theta
                err[0] = ref_pos[k, tr, 2] - y[2]
                erate[0] = ref_vel[k, tr, 2] - y[5]
                dacc[0] = ref_acc[k, tr, 2]
                for c in range(2):
                    dacc[1 + c] = (
                        f_w2[j] * (command[j, c] - f_value[j, c]) - f_w2x[j] * f_rate[j, c]
                    )
                    err[1 + c] = f_value[j, c] - y[6 + c]
                erate[1] = f_rate[j, 0] - er0
                erate[2] = f_rate[j, 1] - er1
                err[3] = _wrap(ref_yaw[k, tr] - psi)
                erate[3] = ref_yaw_rate[k, tr] - er2
                dacc[3] = ref_yaw_acc[k, tr]
                cos_tilt = math.cos(phi) * math.cos(theta)
                guard = cos_tilt < cos_guard[j]
                if guard:
                    cos_tilt = cos_guard[j]

                # rotational_drift of the design model
                drift0 = ((iy - iz) * q * r - d_rot_drag[j, 0] * p) / ix
                drift1 = ((iz - ix) * p * r - d_rot_drag[j, 1] * q) / iy
                drift2 = ((ix - iy) * p * q - d_rot_drag[j, 2] * r) / iz
                if kind == 0:  # FeedbackLinearization.channel_inputs
                    for c in range(4):
                        corr[c] = (
                            dacc[c] + kd[j, c] * erate[c] + kp[j, c] * err[c]
                            + ki[j, c] * integral[j, c]
                        )  # fmt: skip
                        integral[j, c] += err[c] * dt
                    u[0] = (m_hat * (corr[0] + g_hat) + d_drag[j, 2] * y[5]) / cos_tilt
                    s_theta = math.sin(theta)
                    a = q * c_phi - r * s_phi
                    b = q * s_phi + r * c_phi
                    c2 = c_theta**2
                    wd0 = a * er0 * s_theta / c_theta + b * er1 / c2
                    wd1 = -b * er0
                    wd2 = a * er0 / c_theta + b * s_theta * er1 / c2
                    v0 = corr[1] - wd0
                    v1 = corr[2] - wd1
                    v2 = corr[3] - wd2
                    od0 = v0 - s_theta * v2
                    od1 = c_phi * v1 + s_phi * c_theta * v2
                    od2 = -s_phi * v1 + c_phi * c_theta * v2
                    u[1] = ix * (od0 - drift0)
                    u[2] = iy * (od1 - drift1)
                    u[3] = iz * (od2 - drift2)
                elif kind == 3:  # PID.channel_inputs
                    for c in range(4):
                        scaled = ki[j, c] * integral[j, c]
                        corr[c] = (kp[j, c] * err[c] + kd[j, c] * erate[c]) + _clip(
                            scaled, -i_limit[j, c], i_limit[j, c]
                        )
                        # conditional integration (clamping anti-windup)
                        at_limit = abs(scaled) >= i_limit[j, c]
                        if not at_limit or _sign(err[c]) != _sign(integral[j, c]):
                            integral[j, c] += err[c] * dt
                    u[0] = m_hat * (g_hat + corr[0]) / cos_tilt
                    u[1] = ix * corr[1]
                    u[2] = iy * corr[2]
                    u[3] = iz * corr[3]
                else:  # _SlidingMode.channel_inputs
                    if kind == 2:
                        # The four channels' operator steps together (see _gl_step4); each
                        # channel's values do not depend on the others.
                        _gl_step4(hd, fd, wd, wrd, sd, 4 * j, k, erate, frac_d)
                        for c in range(4):
                            surf[c] = frac_d[c] + lam[j, c] * err[c]
                    for c in range(4):
                        if kind != 2:
                            surf[c] = erate[c] + lam[j, c] * err[c]
                        if switch == 0:
                            sw = _sign(surf[c])
                        elif switch == 1:
                            sw = _clip(surf[c] / boundary[j], -1.0, 1.0)
                        else:
                            sw = math.tanh(surf[c] / boundary[j])
                        bracket = lam[j, c] * erate[c] + eta[j, c] * surf[c] + k_sw[j, c] * sw
                        if kind == 2:
                            brackets[c] = bracket
                        else:
                            corr[c] = bracket
                    if kind == 2:
                        _gl_step4(hi, fi, wi, wri, si, 4 * j, k, brackets, corr)
                    u[0] = (m_hat * (dacc[0] + g_hat + corr[0]) + d_drag[j, 2] * y[5]) / cos_tilt
                    u[1] = ix * (dacc[1] - drift0 + corr[1])
                    u[2] = iy * (dacc[2] - drift1 + corr[2])
                    u[3] = iz * (dacc[3] - drift2 + corr[3])

                # position loop -> roll/pitch command
                ax = (
                    ref_acc[k, tr, 0] + d_drag[j, 0] / m_hat * y[3]
                    + kp_xy[j] * (ref_pos[k, tr, 0] - y[0]) + kd_xy[j] * (ref_vel[k, tr, 0] - y[3])
                )  # fmt: skip
                ay = (
                    ref_acc[k, tr, 1] + d_drag[j, 1] / m_hat * y[4]
                    + kp_xy[j] * (ref_pos[k, tr, 1] - y[1]) + kd_xy[j] * (ref_vel[k, tr, 1] - y[4])
                )  # fmt: skip
                floor = 1e-3 * m_hat * g_hat
                thrust = u[0] if (u[0] >= floor or u[0] != u[0]) else floor
                c_psi, s_psi = math.cos(psi), math.sin(psi)
                scale = m_hat / thrust
                theta_cmd = scale * (ax * c_psi + ay * s_psi)
                phi_cmd = scale * (ax * s_psi - ay * c_psi)
                lim = tilt_limit[j]
                command[j, 0] = _clip(phi_cmd, -lim, lim)
                command[j, 1] = _clip(theta_cmd, -lim, lim)

                chunk_rec[k - k0, 16] = f_value[j, 0]
                chunk_rec[k - k0, 17] = f_value[j, 1]
                chunk_rec[k - k0, 18] = 1.0 if guard else 0.0
                for c in range(4):
                    chunk_rec[k - k0, 19 + c] = surf[c] if kind == 1 or kind == 2 else np.nan
                # CommandFilter.update
                for c in range(2):
                    v_old, r_old = f_value[j, c], f_rate[j, c]
                    f_value[j, c] = (
                        f_phi[0, j] * v_old + f_phi[1, j] * r_old + f_gamma[0, j] * (command[j, c])
                    )
                    f_rate[j, c] = (
                        f_phi[2, j] * v_old + f_phi[3, j] * r_old + f_gamma[1, j] * (command[j, c])
                    )

                if not alive[gl]:
                    for c in range(4):
                        u[c] = 0.0
                for i in range(12):
                    chunk_rec[k - k0, i] = y[i]
                for c in range(4):
                    chunk_rec[k - k0, 12 + c] = u[c]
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

                # --- plant: RK4 substeps (integrators.RK4.step) ---
                for i in range(12):
                    y_old[i] = y[i]
                for _sub in range(substeps):
                    for s in range(4):
                        if s == 0:
                            for i in range(12):
                                ys[i] = y[i]
                        else:
                            for i in range(12):
                                ys[i] = y[i] + (h * rk_a[s]) * ks[s - 1, i]
                        _derivative(
                            ys, u, m_p, ix_p, iy_p, iz_p, p_drag[gl], p_rot_drag[gl], g_p,
                            jr_omega, w_l, f_l, t_l, ks[s],
                        )  # fmt: skip
                    for i in range(12):
                        incr[i] = rk_w[0] * ks[0, i]
                        incr[i] += rk_w[1] * ks[1, i]
                        incr[i] += rk_w[2] * ks[2, i]
                        incr[i] += rk_w[3] * ks[3, i]
                        y[i] = y[i] + h * incr[i]
                inside = True
                for i in range(12):
                    if not (abs(y[i]) <= envelope[gl, i]):
                        inside = False
                if alive[gl] and not inside:
                    diverged_at[gl] = k + 1
                    alive[gl] = False
                    for i in range(12):
                        y[i] = y_old[i]
            for i in range(12):
                state[gl, i] = y[i]
            # Component-major records (component, lane, sample): each component of a lane is
            # one contiguous run of samples, written here as a whole chunk at a time.
            for i in range(12):
                for kk in range(k1 - k0):
                    rec_states[i, gl, k0 + kk] = chunk_rec[kk, i]
            for c in range(4):
                for kk in range(k1 - k0):
                    rec_inputs[c, gl, k0 + kk] = chunk_rec[kk, 12 + c]
            for c in range(rec_diag.shape[0]):
                for kk in range(k1 - k0):
                    rec_diag[c, gl, k0 + kk] = chunk_rec[kk, 16 + c]

    # nogil: disjoint lane ranges run in concurrent Python threads (see run_compiled).
    run_group = njit(cache=True, nogil=True)(_run_group)


# -- the driver -------------------------------------------------------------------------------


class _Group:
    """The arrays of one controller group, in the kernel's layout."""

    def __init__(self, controller, ids: np.ndarray, empty2: np.ndarray, empty1: np.ndarray):
        c = controller
        n = c.n_lanes
        self.controller = c
        self.kind = KERNEL_CONTROLLERS[c.kind]
        self.lanes = np.ascontiguousarray(ids, dtype=np.int64)
        design = c.design
        self.design = (
            np.ascontiguousarray(design.mass, dtype=float),
            np.ascontiguousarray(design.inertia, dtype=float),
            np.ascontiguousarray(design.drag, dtype=float),
            np.ascontiguousarray(design.rot_drag, dtype=float),
            np.ascontiguousarray(design.gravity, dtype=float),
        )
        self.outer = (
            np.ascontiguousarray(c.kp_xy, dtype=float),
            np.ascontiguousarray(c.kd_xy, dtype=float),
            np.ascontiguousarray(c.tilt_limit, dtype=float),
            np.ascontiguousarray(c.cos_guard, dtype=float),
        )
        filt = c.filter
        self.filter = [
            np.ascontiguousarray(filt._w2[:, 0]),
            np.ascontiguousarray(filt._w2x[:, 0]),
            np.ascontiguousarray(np.stack([x[:, 0] for x in filt._phi])),
            np.ascontiguousarray(np.stack([x[:, 0] for x in filt._gamma])),
            np.array(filt.value, dtype=float),
            np.array(filt.rate, dtype=float),
            np.array(c._command, dtype=float),
        ]
        zeros4 = np.zeros((n, 4))
        if self.kind == 0:
            self.switch = 0
            self.gains = (c.kp, c.kd, c.ki, c._integral, zeros4, zeros4, zeros4, np.ones(n),
                          zeros4)  # fmt: skip
        elif self.kind == 3:
            self.switch = 0
            self.gains = (c.kp, c.kd, c.ki, c._integral, zeros4, zeros4, zeros4, np.ones(n),
                          c.limit)  # fmt: skip
        else:
            self.switch = _SWITCH_CODES[c._switch_kind]
            self.gains = (zeros4, zeros4, zeros4, zeros4.copy(), c.lam, c.eta, c.k,
                          np.ascontiguousarray(c.boundary[:, 0]), zeros4)  # fmt: skip
        self.gains = tuple(np.ascontiguousarray(g, dtype=float) for g in self.gains)
        self.operators = []
        if self.kind == 2:
            ops = []
            for op in (c._derivative, c._integral):
                weights = op._near_weights
                if weights.ndim == 1:
                    weights2 = weights[None, :]
                    wrow = np.zeros(op._n_lanes, dtype=np.int64)
                else:
                    weights2 = weights
                    wrow = np.arange(op._n_lanes, dtype=np.int64)
                ops += [op._history, op._far_field, np.ascontiguousarray(weights2), wrow,
                        np.ascontiguousarray(op._lane_scale)]  # fmt: skip
                self.operators.append(op)
            self.op_arrays = tuple(ops)
        else:
            wrow = np.zeros(1, dtype=np.int64)
            self.op_arrays = (empty2, empty2, np.zeros((1, 1)), wrow, empty1) * 2

    @property
    def chunk(self) -> int | None:
        """Samples between far-field updates (None: no fractional operator)."""
        return self.operators[0].near_field if self.operators else None

    def far_field(self, k1: int, j0: int, j1: int) -> None:
        """The far-field blocks completed by sample k1 - 1, for lanes j0 <= j < j1 only (as
        PartitionedOperator._step_impl does after the sample that completes a block)."""
        for op in self.operators:
            if k1 < op.n_steps:
                for segment, size in enumerate(op._segment_sizes):
                    if k1 % size:
                        break
                    op._add_far_field(segment, size, k1, (4 * j0, 4 * j1))

    def advance(self, k1: int) -> None:
        """The operators' step count after samples < k1 (once all lane ranges are done)."""
        for op in self.operators:
            op.n = k1


# -- threads ----------------------------------------------------------------------------------

#: Fewest lanes worth a thread of their own: below this the hand-off costs more than it saves.
#: A chunk of 64 samples takes about 1 us per lane and sample, a join some tens of us; two
#: threads measured 1.2x faster than one at 40 lanes and 1.56x at 100 (FOSMC), no gain at 12.
MIN_LANES_PER_THREAD = 16
_threads: int | None = None  # set_threads(); None: QUADSIM_NUM_THREADS or the usable cores
_pool: ThreadPoolExecutor | None = None
_pool_owner = (0, 0)  # (pid, workers) of _pool


def set_threads(n: int | None) -> None:
    """Set how many threads the compiled backend may use (None: the default).

    Parameters
    ----------
    n : int or None
        At least 1; 1 runs everything in the calling thread. The default is the environment
        variable ``QUADSIM_NUM_THREADS`` if set, else 1 inside a Dask worker, else the number
        of usable cores. Process-pool sweep workers get their share of the cores
        (``quadsim.sweeps``).
    """
    global _threads
    if n is not None and n < 1:
        raise ValueError(f"need at least one thread, got {n}")
    _threads = n


def threads() -> int:
    """The number of threads the compiled backend may use (see :func:`set_threads`)."""
    if _threads is not None:
        return _threads
    env = os.environ.get("QUADSIM_NUM_THREADS")
    if env:
        return max(1, int(env))
    if _on_dask_worker():
        # Dask runs a task on each of its worker threads (workers x threads = cores); kernel
        # threads of a task's own would oversubscribe the cores (a 1000-point sweep on two
        # workers: 46.4 s with them, 27.0 s without).
        return 1
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _on_dask_worker() -> bool:
    """Whether this runs inside a Dask worker (never imports dask itself)."""
    distributed = sys.modules.get("distributed")
    if distributed is None:
        return False
    try:
        distributed.get_worker()
    except ValueError:  # "No worker found"
        return False
    return True


def _executor(workers: int) -> ThreadPoolExecutor:
    """A thread pool of this process. Plain Python threads, not numba's threading layer:
    numba's OpenMP layer aborts a process that forks after using it, and sweeps fork process
    pools. A forked child inherits the pool object without its threads, so the pool is
    remembered with the pid that made it and remade in a child."""
    global _pool, _pool_owner
    if _pool is None or _pool_owner != (os.getpid(), workers):
        _pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="quadsim-kernel")
        _pool_owner = (os.getpid(), workers)
    return _pool


def _lane_ranges(n: int, parts: int) -> list[tuple[int, int]]:
    """``parts`` contiguous, nearly equal ranges covering 0 <= j < n."""
    edges = [n * p // parts for p in range(parts + 1)]
    return list(zip(edges[:-1], edges[1:], strict=True))


def run_compiled(
    sim: BatchSimulation, progress: Callable[[int, int], None] | None = None
) -> dict[str, np.ndarray]:
    """The records of :meth:`BatchSimulation.run`, computed by the compiled kernels."""
    reason = unsupported_reason(sim)
    if reason is not None:
        raise RuntimeError(f"backend numba cannot run this batch: {reason}")
    from .controllers import CascadedController
    from .integrators import RK4
    from .simulation import disturbance_value

    n_lanes, n_samples, n_steps = len(sim.lanes), sim.n_steps + 1, sim.n_steps
    # Component-major memory (component, lane, sample). The kernel advances one lane through a
    # chunk of samples at a time; in the time-major layout of the numpy loop each sample of a
    # lane landed on another page (a stride of L rows), and those scattered writes took about a
    # quarter of the loop's time at 4096 lanes. Here a lane's chunk of each component is one
    # contiguous run, and every signal the metrics read, (sample, lane) for one component, is
    # a Fortran-ordered view they use without a copy. The records are returned as
    # (sample, lane, ...) views of these arrays, indexed like the numpy loop's.
    states_by_component = np.empty((12, n_lanes, n_samples))
    inputs_by_component = np.empty((4, n_lanes, n_samples))
    diag_by_component = np.empty((len(_DIAGNOSTICS), n_lanes, n_samples))  # all written
    diverged_at = np.full(n_lanes, -1, dtype=np.int64)
    alive = np.ones(n_lanes, dtype=np.bool_)
    state = np.ascontiguousarray(sim.initial_state, dtype=float).copy()
    for controller, ids in sim.controllers:
        ops = [getattr(controller, name, None) for name in ("_derivative", "_integral")]
        if controller.kind == "fosmc" and all(op.n == 0 for op in ops):
            # Operators that have taken no sample since creation or reset hold zeros already;
            # their reset would only fill (and page in) 2 N L doubles each.
            CascadedController.reset(controller, state[ids])
        else:
            controller.reset(state[ids])

    rk4 = RK4()
    rk_a = np.array([0.0] + [float(rk4.A[i, i - 1]) for i in range(1, 4)])
    rk_w = np.array([float(w) for w in rk4.b])
    if any(rk4.A[i, j] != 0.0 for i in range(4) for j in range(i - 1)) or rk_w.size != 4:
        raise RuntimeError("the kernel implements the classical RK4 tableau only")
    h = sim.dt / sim.substeps

    plant = sim.plant
    p_arrays = tuple(
        np.ascontiguousarray(a, dtype=float)
        for a in (plant.mass, plant.inertia, plant.drag, plant.rot_drag, plant.rotor_inertia,
                  plant.gravity)
    )  # fmt: skip
    wind = np.ascontiguousarray(sim.wind, dtype=float)
    series = sim.wind_series
    wind_series = (
        np.zeros((0, 1, 3)) if series is None else np.ascontiguousarray(series, dtype=float)
    )
    run_of_lane = np.ascontiguousarray(sim.run_of_lane, dtype=np.int64)
    n_dist = len(sim.disturbances)
    dist_values = np.zeros((n_dist, n_samples))
    dist_target = np.zeros(n_dist, dtype=np.int64)
    dist_axis = np.zeros(n_dist, dtype=np.int64)
    dist_mask = np.zeros((n_dist, n_lanes), dtype=np.bool_)
    axis_index = {"x": 0, "y": 1, "z": 2}
    for i, (d, mask) in enumerate(sim.disturbances):
        dist_values[i] = [disturbance_value(d, k * sim.dt) for k in range(n_samples)]
        dist_target[i] = 0 if d.target == "force" else 1
        dist_axis[i] = axis_index[d.axis]
        dist_mask[i] = mask
    refs = tuple(
        np.ascontiguousarray(a, dtype=float)
        for a in (sim.ref_pos, sim.ref_vel, sim.ref_acc, sim.ref_yaw, sim.ref_yaw_rate,
                  sim.ref_yaw_acc)
    )  # fmt: skip
    traj_of_lane = np.ascontiguousarray(sim.traj_of_lane, dtype=np.int64)
    envelope = np.ascontiguousarray(sim.envelope, dtype=float)

    empty2, empty1 = np.zeros((1, 1)), np.zeros(1)
    groups = [_Group(c, ids, empty2, empty1) for c, ids in sim.controllers]
    chunks = {g.chunk for g in groups if g.chunk is not None}
    chunk = min(chunks) if chunks else 1024
    if any(c % chunk for c in chunks):
        raise RuntimeError("fractional operators of one batch must share near_field")
    report_every = max(1, n_steps // 200)

    # Lanes are independent between two far-field updates, and a lane's far-field blocks read
    # and write only its own rows: disjoint lane ranges run a whole chunk (kernel, then their
    # FFT blocks) in parallel threads with no shared writes; one join per chunk.
    n_threads = max(1, min(threads(), n_lanes // MIN_LANES_PER_THREAD))
    ranges = [_lane_ranges(g.lanes.shape[0], n_threads) for g in groups]

    def advance(part: int, k0: int, k1: int) -> None:
        for g, lane_ranges in zip(groups, ranges, strict=True):
            j0, j1 = lane_ranges[part]
            if j0 == j1:
                continue
            run_group(
                g.kind, g.switch, k0, k1, n_steps, sim.substeps, sim.dt, h, rk_a, rk_w,
                g.lanes, traj_of_lane, *refs, state, alive, diverged_at, envelope,
                *p_arrays, wind, wind_series, run_of_lane, dist_values, dist_target, dist_axis,
                dist_mask, *g.design, *g.outer, *g.filter, *g.gains, *g.op_arrays,
                states_by_component, inputs_by_component, diag_by_component, j0, j1,
            )  # fmt: skip
            g.far_field(k1, j0, j1)

    pool = _executor(n_threads) if n_threads > 1 else None
    k0 = 0
    while k0 < n_samples:
        k1 = min(n_samples, k0 + chunk)
        if pool is None:
            advance(0, k0, k1)
        else:
            futures = [pool.submit(advance, p, k0, k1) for p in range(n_threads)]
            wait(futures)  # all of them, even if one failed, before raising its error
            for future in futures:
                future.result()
        for g in groups:
            g.advance(k1)
        if progress is not None and (k0 // report_every != (k1 - 1) // report_every or k0 == 0):
            progress(min(k1 - 1, n_steps), n_steps)
        k0 = k1
    if progress is not None:
        progress(n_steps, n_steps)

    states = states_by_component.transpose(2, 1, 0)
    inputs = inputs_by_component.transpose(2, 1, 0)
    diag = diag_by_component.transpose(0, 2, 1)
    diagnostics = {name: diag[i] for i, name in enumerate(_DIAGNOSTICS)}
    for i in np.flatnonzero(diverged_at >= 0):
        states[diverged_at[i] :, i] = np.nan
        inputs[diverged_at[i] :, i] = np.nan
        for values in diagnostics.values():
            values[diverged_at[i] :, i] = np.nan
    return {"states": states, "inputs": inputs, "diverged_at": diverged_at, **diagnostics}
