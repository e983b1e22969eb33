"""Fixed-time FOSMC: its settling-time bound, and a reaching phase that the bound caps from
initial errors over three decades, where plain FOSMC's reaching time grows with the error."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate

from quadsim import simulate
from quadsim.controllers.fixed_time import fixed_time_bound
from quadsim.schema import scenario_from_dict


@pytest.mark.parametrize(
    ("k1", "k2", "a", "b"), [(5, 5, 0.5, 1.5), (1, 10, 0.3, 2.0), (3, 0.5, 0.8, 1.2)]
)
def test_bound_is_the_reaching_time_from_infinity(k1, k2, a, b):
    """T_max = int_0^inf ds / (k1 s^a + k2 s^b) (quadrature, 1e-9), below Polyakov's
    1/(k1 (1-a)) + 1/(k2 (b-1))."""
    exact = scipy.integrate.quad(lambda s: 1 / (k1 * s**a + k2 * s**b), 0, np.inf, limit=200)[0]
    bound = float(fixed_time_bound(k1, k2, a, b))
    assert bound == pytest.approx(exact, rel=1e-9)
    assert bound < 1 / (k1 * (1 - a)) + 1 / (k2 * (b - 1))
    # a, b = 1/2, 3/2: pi / sqrt(k1 k2)
    assert float(fixed_time_bound(4.0, 9.0, 0.5, 1.5)) == pytest.approx(math.pi / 6, rel=1e-14)


ERRORS = (0.01, 0.1, 1.0, 10.0)  # initial altitude errors [m]: three decades
BAND = 0.005  # |S| reached when below this; 1/10 of the smallest S(0) = lambda e0 = 0.05
FT = {"type": "ft_fosmc", "name": "ft", "beta": 0.5, "lambda": 5.0, "k1": math.pi, "k2": math.pi}
FOSMC = {"type": "fosmc", "name": "fo", "beta": 0.5, "lambda": 5.0, "eta": 2.0, "k": 1.0}


def reaching_times(e0: float) -> dict[str, float]:
    """Time at which |S_z| first falls below BAND, from rest e0 below a hover point of the
    nominal vehicle (design = plant)."""
    data = {
        "name": "reaching",
        "duration": 3.0,
        "dt": 0.001,
        "vehicle": "paper_2kg",
        "trajectory": {"type": "hover", "position": [0, 0, 1]},
        "initial": {"position": [0, 0, 1 - e0]},
        "controllers": [FT, FOSMC],
        "output": {"decimation": 1, "signals": ["diagnostics"]},
    }
    series = simulate(scenario_from_dict(data)).timeseries
    out = {}
    for name in ("ft", "fo"):
        lane = series[series.controller == name]
        inside = np.flatnonzero(np.abs(lane["s_z"].to_numpy()) <= BAND)
        out[name] = lane["t"].to_numpy()[inside[0]]
        # once reached, the surface is kept (the band is not left again)
        assert np.abs(lane["s_z"].to_numpy()[inside[0] :]).max() <= BAND
        if name == "ft":
            out["bound"] = lane["t_ft_z"].iloc[0]
    return out


def test_fixed_time_reaching_is_capped_where_fosmc_grows_with_the_error():
    """k1 = k2 = pi, a, b = 1/2, 3/2: T_max = 1 s whatever S(0). Measured reaching times
    0.095, 0.35, 0.69, 0.90 s for e0 = 0.01 ... 10 m (S(0) = 0.05 ... 50); plain FOSMC
    (eta = 2, k = 1; continuous reaching time ln(1 + eta S0 / k) / eta) takes 0.043, 0.34,
    1.19, 2.30 s. In discrete time the fixed-time law is not exactly its flow: S moves by an
    extra lambda dt / 2 per unit of velocity change (the error is sampled, not integrated), so
    the cap holds with the margin measured here (0.90 of 1 s at e0 = 10 m), not by a proof."""
    times = {e0: reaching_times(e0) for e0 in ERRORS}
    bound = times[ERRORS[0]]["bound"]
    assert bound == pytest.approx(1.0, rel=1e-14)
    ft = np.array([times[e]["ft"] for e in ERRORS])
    fo = np.array([times[e]["fo"] for e in ERRORS])
    assert np.all(ft <= bound)
    assert ft[-1] / ft[-2] < 1.5  # saturates: 1 m -> 10 m adds 30 %
    assert np.all(np.diff(fo) > 0)  # FOSMC: grows with the error ...
    assert fo[-1] > 2 * bound  # ... past the fixed-time cap
    # the continuous FOSMC reaching time, to 5 % (the discrete loop adds the same effect)
    expected = np.log(1 + 2.0 * 5.0 * np.array(ERRORS) / 1.0) / 2.0
    np.testing.assert_allclose(fo[1:], expected[1:], rtol=0.05)


def test_exponents_are_validated():
    def make(**extra):
        return scenario_from_dict(
            {
                "name": "x",
                "duration": 0.1,
                "vehicle": "paper_2kg",
                "trajectory": {"type": "hover", "position": [0, 0, 1]},
                "controllers": [{**FT, **extra}],
            }
        )

    make()
    for bad in ({"a": 1.0}, {"b": 1.0}, {"a": 0.0}, {"k1": 0.0}):
        with pytest.raises(Exception, match="|".join(bad)):
            make(**bad)
