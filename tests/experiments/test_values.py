"""The sweep value grammar: against numpy's own grids and the definitions of the draws."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from quadsim.experiments.values import Distribution, GrammarError, parse_values


def test_linspace_and_logspace_equal_numpy():
    assert parse_values("linspace(0.05, 0.95, 19)") == pytest.approx(
        np.linspace(0.05, 0.95, 19), rel=0, abs=0
    )
    assert parse_values("logspace(-2,1,4)") == list(np.logspace(-2, 1, 4))
    assert parse_values("linspace(3,3,1)") == [3.0]


def test_range_is_half_open_and_keeps_integers():
    assert parse_values("range(1,5)") == [1, 2, 3, 4]
    assert all(isinstance(v, int) for v in parse_values("range(0,10,3)"))
    assert parse_values("range(5,1,-2)") == [5, 3]
    # a + i*step, not accumulated sums: 0.1 * 3 is one rounding away from 0.3
    assert parse_values("range(0,0.35,0.1)") == [0.0, 0.1, 0.2, 0.1 * 3]


def test_lists_numbers_words_and_yaml_values():
    assert parse_values("2, 3.5, -1e-3") == [2, 3.5, -1e-3]
    assert parse_values("sign,tanh") == ["sign", "tanh"]
    assert parse_values(4.0) == [4.0]
    assert parse_values([1, "2.5", "sat"]) == [1, 2.5, "sat"]


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("linspace(0,1)", "takes 3 arguments"),
        ("linspace(0,1,0)", "n must be"),
        ("linspace(0,1,2.5)", "n must be"),
        ("linspace(0,1,3", "closing"),
        ("linspace(0,a,3)", "takes numbers"),
        ("linspace(0,,3)", "takes numbers"),
        ("range(5,1)", "empty"),
        ("range(0,1,0)", "step must not be 0"),
        ("1,2,", "trailing"),
        ("1 2", "expected ','"),
        ("", "no values"),
        ("[1,2]", "unexpected character"),
        ("__import__(os)", "unknown function"),
        ("linspace", "must be followed"),
        ("uniform(2,1)", "a < b"),
        ("loguniform(0,1)", "0 < a < b"),
        ("normal(0,-1)", "sigma > 0"),
        ([], "empty list"),
    ],
)
def test_malformed_input_is_a_clear_error(text, fragment):
    with pytest.raises(GrammarError, match=fragment):
        parse_values(text)


def test_distributions_are_inverse_transforms():
    u = np.array([0.0, 0.25, 0.5, 0.9])
    assert parse_values("uniform(1,6)").transform(u) == pytest.approx(1 + 5 * u, rel=1e-15)
    log = parse_values("loguniform(0.1,10)").transform(u)
    assert np.log10(log) == pytest.approx(-1 + 2 * u, abs=1e-15)
    normal = parse_values("normal(2,0.5)")
    assert isinstance(normal, Distribution)
    assert normal.transform(u[1:]) == pytest.approx(stats.norm(2, 0.5).ppf(u[1:]), rel=1e-14)
    assert np.isfinite(normal.transform(np.array([0.0])))  # never an infinite draw
