"""Sweep statistics against hand-computed values and scipy on synthetic summaries."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from quadsim.experiments.statistics import (
    StatisticsError,
    describe,
    paired,
    parse_pair,
    sweep_statistics,
)

#: Student t quantile t_{0.975, 4}, from a printed table (not from scipy).
T_975_4 = 2.7764


def _frame(values_by_controller, **columns):
    """Summary rows: point i of every controller, plus constant extra columns."""
    rows = []
    n = len(next(iter(values_by_controller.values())))
    for i in range(n):
        for controller, values in values_by_controller.items():
            rows.append({"point": i, "controller": controller, "z_rmse": values[i], **columns})
    frame = pd.DataFrame(rows)
    frame["diverged"] = False
    return frame


def test_describe_matches_hand_computed_values():
    table = describe(_frame({"fbl": [1.0, 2.0, 3.0, 4.0, 5.0]}), metrics=["z_rmse"])
    row = table.iloc[0]
    assert (row["n_runs"], row["n"], row["n_diverged"], row["n_missing"]) == (5, 5, 0, 0)
    assert row["mean"] == 3.0
    assert row["std"] == pytest.approx(np.sqrt(2.5))  # sum of squares 10 over n - 1 = 4
    assert row["sem"] == pytest.approx(np.sqrt(0.5))
    # Linear interpolation between order statistics: position q (n - 1) = 0.2, 2, 3.8.
    assert (row["p5"], row["p50"], row["p95"]) == pytest.approx((1.2, 3.0, 4.8))
    half = T_975_4 * np.sqrt(0.5)
    assert row["ci_low"] == pytest.approx(3.0 - half, rel=1e-4)
    assert row["ci_high"] == pytest.approx(3.0 + half, rel=1e-4)
    assert row["unit"] == "m" and row["ci_method"] == "t 95%"


def test_diverged_and_missing_values_are_counted_not_used():
    frame = _frame({"fbl": [1.0, 2.0, 3.0, 100.0, np.nan, 4.0, 5.0]})
    # A diverged run's value is left out even if it is finite (here 100): it is counted.
    frame.loc[3, "diverged"] = True
    row = describe(frame, metrics=["z_rmse"]).iloc[0]
    assert (row["n_runs"], row["n_diverged"], row["n_missing"], row["n"]) == (7, 1, 1, 5)
    assert row["mean"] == 3.0


def test_groups_are_the_non_random_parameters():
    rng = np.random.default_rng(1)
    frame = pd.concat(
        [
            _frame({"fbl": rng.normal(size=6), "fosmc": rng.normal(size=6)}, param_k=k)
            for k in (0.5, 1.0)
        ],
        ignore_index=True,
    )
    frame["point"] = frame.groupby("controller").cumcount()
    table = describe(frame, by=["param_k"], metrics=["z_rmse"])
    assert len(table) == 4 and set(table["n"]) == {6}
    for (k, controller), group in frame.groupby(["param_k", "controller"]):
        row = table[(table["param_k"] == k) & (table["controller"] == controller)].iloc[0]
        x = group["z_rmse"].to_numpy()
        assert row["mean"] == pytest.approx(x.mean())
        assert row["std"] == pytest.approx(x.std(ddof=1))
        assert row["p95"] == pytest.approx(np.percentile(x, 95))


def test_a_single_value_has_no_interval():
    row = describe(_frame({"fbl": [2.0]}), metrics=["z_rmse"]).iloc[0]
    assert row["n"] == 1 and row["mean"] == 2.0
    assert np.isnan(row["std"]) and np.isnan(row["ci_low"]) and np.isnan(row["ci_high"])


def test_paired_difference_matches_scipy_and_the_hand_formula():
    rng = np.random.default_rng(7)
    shared = rng.normal(10.0, 3.0, size=40)  # the common random part (same wind)
    fbl = shared + rng.normal(0.0, 0.1, size=40)
    fosmc = shared - 0.05 + rng.normal(0.0, 0.1, size=40)
    row = paired(_frame({"fbl": fbl, "fosmc": fosmc}), "fosmc", "fbl", metrics=["z_rmse"]).iloc[0]
    d = fosmc - fbl
    assert row["n"] == 40 and row["pair"] == "fosmc-fbl"
    assert row["mean_diff"] == pytest.approx(d.mean())
    assert row["std_diff"] == pytest.approx(d.std(ddof=1))
    half = sps.t.ppf(0.975, 39) * d.std(ddof=1) / np.sqrt(40)
    assert (row["ci_low"], row["ci_high"]) == pytest.approx((d.mean() - half, d.mean() + half))
    assert row["p_ttest"] == pytest.approx(sps.ttest_rel(fosmc, fbl).pvalue)
    assert row["p_wilcoxon"] == pytest.approx(sps.wilcoxon(fosmc, fbl).pvalue)
    assert row["fraction_a_lower"] == pytest.approx(np.mean(d < 0))
    # Pairing is what makes the effect visible: the intervals of the two means are about
    # sigma_shared / sigma_d = 3 / 0.14 ~ 20x wider than the paired one (and overlap).
    table = describe(_frame({"fbl": fbl, "fosmc": fosmc}), metrics=["z_rmse"])
    widths = (table["ci_high"] - table["ci_low"]).to_numpy()
    assert np.all(widths > 10 * (row["ci_high"] - row["ci_low"]))


def test_paired_leaves_out_and_counts_diverged_and_missing_pairs():
    frame = _frame({"fbl": [1.0, 2.0, 3.0, 4.0, 5.0], "fosmc": [1.5, 2.0, 9.0, np.nan, 5.5]})
    frame.loc[(frame["point"] == 2) & (frame["controller"] == "fosmc"), "diverged"] = True
    row = paired(frame, "fosmc", "fbl", metrics=["z_rmse"]).iloc[0]
    assert row["n_pairs"] == 5 and row["n_diverged_a"] == 1 and row["n_diverged_b"] == 0
    assert row["n_missing"] == 1 and row["n"] == 3
    assert row["mean_diff"] == pytest.approx((0.5 + 0.0 + 0.5) / 3)


def test_identical_controllers_give_a_zero_interval():
    row = paired(
        _frame({"a": [1.0, 2.0, 3.0], "b": [1.0, 2.0, 3.0]}), "a", "b", metrics=["z_rmse"]
    ).iloc[0]
    assert (row["mean_diff"], row["ci_low"], row["ci_high"]) == (0.0, 0.0, 0.0)
    assert np.isnan(row["p_ttest"])


def test_pairs_are_parsed_against_the_controller_names():
    names = ["fbl", "fosmc", "robust-fosmc"]
    assert parse_pair("fosmc-fbl", names) == ("fosmc", "fbl")
    assert parse_pair(" robust-fosmc - fbl ", names) == ("robust-fosmc", "fbl")
    for bad in ("fosmc", "fosmc-pid", "fbl-fbl"):
        with pytest.raises(StatisticsError):
            parse_pair(bad, names)


def test_unpaired_rows_are_refused():
    frame = _frame({"fbl": [1.0, 2.0], "fosmc": [1.0, 2.0]})
    with pytest.raises(StatisticsError, match="no partner"):
        paired(frame.iloc[:-1], "fosmc", "fbl", metrics=["z_rmse"])


def test_sweep_statistics_default_pairs_are_against_the_first_controller():
    frame = _frame({"fbl": [1.0, 2.0, 3.0], "fosmc": [1.0, 1.5, 2.5], "smc": [2.0, 2.0, 3.0]})
    result = sweep_statistics(frame, by=[], metrics=["z_rmse"])
    assert result.pairs == [("fosmc", "fbl"), ("smc", "fbl")]
    assert result.paired["pair"].tolist() == ["fosmc-fbl", "smc-fbl"]
    assert set(result.table["controller"]) == {"fbl", "fosmc", "smc"}


def test_paired_groups_match_ttest_rel_and_wilcoxon_group_by_group():
    rng = np.random.default_rng(3)
    rows = []
    for k in (0.5, 1.0, 2.0):
        n = {0.5: 6, 1.0: 9, 2.0: 4}[k]  # unbalanced groups
        shared = rng.normal(size=n)
        for i in range(n):
            for c, shift in (("fbl", 0.0), ("fosmc", -0.3 * k)):
                value = shared[i] + shift + rng.normal(0, 0.2)
                rows.append({"point": len(rows) // 2, "param_k": k, "controller": c,
                             "z_rmse": value, "diverged": False})  # fmt: skip
    frame = pd.DataFrame(rows)
    frame.loc[5, "diverged"] = True  # one fosmc run of the first group
    table = paired(frame, "fosmc", "fbl", by=["param_k"], metrics=["z_rmse"])
    assert table["param_k"].tolist() == [0.5, 1.0, 2.0]
    for _, row in table.iterrows():
        group = frame[frame.param_k == row["param_k"]]
        a = group[group.controller == "fosmc"].set_index("point")
        b = group[group.controller == "fbl"].set_index("point")
        keep = ~a["diverged"] & ~b["diverged"]
        xa, xb = a.loc[keep, "z_rmse"].to_numpy(), b.loc[keep, "z_rmse"].to_numpy()
        test = sps.ttest_rel(xa, xb)
        interval = test.confidence_interval(0.95)
        assert row["n"] == keep.sum() and row["n_pairs"] == len(a)
        assert (row["ci_low"], row["ci_high"]) == pytest.approx((interval.low, interval.high))
        assert row["p_ttest"] == pytest.approx(test.pvalue)
        assert row["p_wilcoxon"] == pytest.approx(sps.wilcoxon(xa, xb).pvalue)
        assert row["median_diff"] == pytest.approx(np.median(xa - xb))
    assert table["n_diverged_a"].tolist() == [1, 0, 0]


def test_describe_accepts_any_row_labels():
    frame = _frame({"fbl": [1.0, 2.0, 3.0]})
    doubled = pd.concat([frame, frame.assign(point=frame.point + 3)])  # repeated labels
    assert describe(doubled, metrics=["z_rmse"]).iloc[0]["n"] == 6
