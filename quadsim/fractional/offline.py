"""Offline Grünwald–Letnikov operator on whole sampled signals (FFT convolution)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsim.fractional.weights import gl_weights

__all__ = ["grunwald_letnikov"]


def grunwald_letnikov(samples: ArrayLike, order: ArrayLike, dt: float) -> NDArray[np.float64]:
    """Grünwald–Letnikov fractional derivative or integral of uniformly sampled signals.

    Evaluates, at every sample :math:`t_n = n\\,\\Delta t` of the last axis,

    .. math::

        D^a x(t_n) \\approx \\Delta t^{-a} \\sum_{j=0}^{n} w_j^{(a)} x_{n-j},

    with lower terminal :math:`t = 0` and the samples before it taken as zero
    (Riemann–Liouville semantics).

    Parameters
    ----------
    samples : array_like of shape ``(..., n)``
        Signal values :math:`x_0, \\dots, x_{n-1}` along the last axis, in any unit [u].
    order : float or array_like
        Order :math:`a`, broadcastable to ``samples.shape[:-1]``; every lane may have its own.
    dt : float
        Sampling step :math:`\\Delta t > 0` [s].

    Returns
    -------
    ndarray of shape ``(..., n)``
        :math:`D^a x` at every sample [u s^-a].

    Notes
    -----
    The convolution is a zero-padded real FFT of length :math:`\\ge 2n - 1`, so it is the exact
    linear (not circular) convolution; it agrees with the direct sum to round-off, i.e. to
    :math:`O(\\varepsilon \\log n)\\, \\Delta t^{-a} \\sum_j |w_j| \\max|x|`. Cost
    :math:`O(n \\log n)` per lane; the weight spectra are computed once per distinct order.
    The method is first-order accurate in :math:`\\Delta t` for smooth :math:`x`, including
    :math:`x(0) \\ne 0`.

    See Also
    --------
    quadsim.fractional.make_online_operator : the same sums, one sample at a time.
    """
    x = np.asarray(samples, dtype=np.float64)
    if x.ndim == 0:
        raise ValueError("samples must have at least one axis (time is the last axis)")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be positive and finite, got {dt!r}")
    lanes_shape, n = x.shape[:-1], x.shape[-1]
    try:
        lane_orders = np.broadcast_to(np.asarray(order, dtype=np.float64), lanes_shape)
    except ValueError:
        raise ValueError(
            f"order of shape {np.shape(order)} does not broadcast to samples.shape[:-1] = "
            f"{lanes_shape}"
        ) from None
    if n == 0:
        return np.empty_like(x)

    import scipy.fft  # here: a simulation never needs it (0.1 s of every run's start-up)

    n_fft = scipy.fft.next_fast_len(2 * n - 1, real=True)
    distinct_orders, lane_group = np.unique(lane_orders, return_inverse=True)
    weight_spectra = scipy.fft.rfft(gl_weights(distinct_orders, n), n=n_fft, axis=-1)
    # One spectrum per distinct order, indexed per lane: a sweep with a single order stores
    # one weight vector, not one per lane.
    lane_spectra = weight_spectra[lane_group.reshape(lanes_shape)]
    result = scipy.fft.irfft(scipy.fft.rfft(x, n=n_fft, axis=-1) * lane_spectra, n=n_fft, axis=-1)
    result = result[..., :n]
    result *= (dt**-lane_orders)[..., np.newaxis]
    return result
