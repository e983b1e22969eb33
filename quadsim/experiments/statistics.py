r"""Statistics of sweep results: distributions per group and paired controller comparisons.

A sweep's ``summary.parquet`` has one row per point and controller. When points repeat the
same non-random parameters (Monte Carlo draws, or ``replicates`` seeds of one grid point),
:func:`describe` summarises each metric over the repeats, and :func:`paired` compares two
controllers on the *same* repeats (same point: same draws, same wind and noise, by common
random numbers), which removes the between-sample variance that an unpaired comparison keeps.

Definitions (what ``statistics.parquet`` and ``paired.parquet`` hold)
----------------------------------------------------------------------
For one group (the values of the non-random parameters and one controller) with the finite
values :math:`x_1 \dots x_n` of a metric from the runs that did not diverge:

* ``mean`` :math:`\bar x`, ``std`` the sample standard deviation :math:`s` (ddof = 1),
  ``sem`` :math:`s/\sqrt n`;
* ``p5``, ``p50``, ``p95``: percentiles by linear interpolation between order statistics
  (numpy's default, Hyndman & Fan type 7);
* ``ci_low``, ``ci_high``: the two-sided 95 % **Student t interval** of the mean,
  :math:`\bar x \pm t_{0.975,\,n-1}\, s/\sqrt n` (:func:`scipy.stats.t.interval`). It is
  exact for normal data and asymptotically right for any finite variance; for a few
  replicates of a skewed metric read it with care. Needs n >= 2, else NaN.

Nothing is dropped silently: ``n_runs`` counts every row of the group, ``n_diverged`` the
runs that left the envelope (their metrics are not used), ``n_missing`` the non-diverged runs
whose metric is not finite (e.g. a settling time of a run that never settled), and
``n = n_runs - n_diverged - n_missing`` the values the statistics use.

For a pair ``A-B`` and one group, the differences :math:`d_i = A_i - B_i` of the points where
neither controller diverged and both values are finite give ``mean_diff`` (with ``std_diff``,
``sem_diff``, ``median_diff``), the 95 % t interval of the mean difference
(``ci_low``, ``ci_high``, from :meth:`scipy.stats.ttest_rel`'s ``confidence_interval``), the
two-sided p-value of the paired t test (``p_ttest``, :func:`scipy.stats.ttest_rel`) and of the
Wilcoxon signed-rank test (``p_wilcoxon``, :func:`scipy.stats.wilcoxon`, which does not assume
normal differences: exact for n <= 50, else normal approximation, and the normal approximation
whenever zero differences or ties occur), and ``fraction_a_lower``, the share of pairs with
:math:`A_i < B_i`.
``n_diverged_a``, ``n_diverged_b`` and ``n_missing`` say what was left out.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats as sps

from ..simulation.metrics import metric_unit

__all__ = [
    "CONFIDENCE",
    "PERCENTILES",
    "StatisticsError",
    "describe",
    "headline",
    "metric_columns",
    "paired",
    "parse_pair",
    "sweep_statistics",
]

#: Level of every confidence interval.
CONFIDENCE = 0.95
#: Percentiles of every distribution [%].
PERCENTILES = (5, 50, 95)
#: Float columns of a summary that are not metrics.
NON_METRICS = frozenset({"point", "chunk", "design_mass", "plant_mass", "t_diverged", "seed"})


class StatisticsError(ValueError):
    """A comparison that the results cannot support (unknown controller, bad pair)."""


def metric_columns(summary: pd.DataFrame) -> list[str]:
    """The float metric columns of a summary, in table order (identifiers and params left out)."""
    return [
        c
        for c in summary.columns
        if c not in NON_METRICS
        and not c.startswith("param_")
        and pd.api.types.is_float_dtype(summary[c])
    ]


def _diverged(frame: pd.DataFrame) -> np.ndarray:
    if "diverged" in frame:
        return frame["diverged"].fillna(False).to_numpy(dtype=bool)
    return np.zeros(len(frame), dtype=bool)


def _t_interval(mean: np.ndarray, sem: np.ndarray, n: np.ndarray, confidence: float):
    """Two-sided t interval of the mean (NaN where n < 2)."""
    dof = np.where(n >= 2, n - 1, np.nan)
    with np.errstate(invalid="ignore"):
        low, high = sps.t.interval(confidence, dof, loc=mean, scale=sem)
    # A zero spread gives the degenerate interval [mean, mean], not NaN.
    low = np.where((n >= 2) & (sem == 0), mean, low)
    high = np.where((n >= 2) & (sem == 0), mean, high)
    return low, high


def describe(
    summary: pd.DataFrame,
    by: Sequence[str] = (),
    metrics: Sequence[str] | None = None,
    confidence: float = CONFIDENCE,
) -> pd.DataFrame:
    """Distribution of each metric per group and controller (see the module docstring).

    Parameters
    ----------
    summary : pandas.DataFrame
        One row per point and controller, with ``controller``, optionally ``diverged`` and the
        columns in ``by``.
    by : sequence of str
        The non-random parameter columns that define a group (empty: one group).
    metrics : sequence of str, optional
        Metric columns (default :func:`metric_columns`).
    confidence : float
        Level of the t interval of the mean, in (0, 1).

    Returns
    -------
    pandas.DataFrame
        Long table: ``by`` columns, ``controller``, ``metric``, ``unit``, ``n_runs``,
        ``n_diverged``, ``n_missing``, ``n``, ``mean``, ``std``, ``sem``, ``p5``, ``p50``,
        ``p95``, ``ci_low``, ``ci_high``, ``ci_method``; groups in order of appearance.
    """
    metrics = list(metric_columns(summary) if metrics is None else metrics)
    summary = summary.reset_index(drop=True)  # row labels are repeated below: make them unique
    keys = [*by, "controller"]
    diverged = _diverged(summary)
    long = summary[keys].copy()
    long["_diverged"] = diverged
    values = summary[metrics].to_numpy(dtype=float).copy()
    # A diverged run's metrics are not evidence about the controller's accuracy; they are
    # counted in n_diverged instead (the simulation already writes them as NaN).
    values[diverged] = np.nan
    long = long.loc[long.index.repeat(len(metrics))].reset_index(drop=True)
    long["metric"] = np.tile(metrics, len(summary))
    long["value"] = values.reshape(-1)
    long["_missing"] = ~np.isfinite(long["value"].to_numpy()) & ~long["_diverged"].to_numpy()
    groups = long.groupby([*keys, "metric"], sort=False, dropna=False)
    value = groups["value"]
    out = pd.DataFrame(
        {
            "n_runs": groups.size(),
            "n_diverged": groups["_diverged"].sum(),
            "n_missing": groups["_missing"].sum(),
            "n": value.count(),
            "mean": value.mean(),
            "std": value.std(ddof=1),
        }
    )
    for q in PERCENTILES:
        out[f"p{q}"] = value.quantile(q / 100.0)
    out = out.reset_index()
    n = out["n"].to_numpy(dtype=float)
    out["sem"] = out["std"] / np.sqrt(n)
    out["ci_low"], out["ci_high"] = _t_interval(
        out["mean"].to_numpy(), out["sem"].to_numpy(), n, confidence
    )
    out["ci_method"] = f"t {confidence:.0%}"
    out["unit"] = [metric_unit(m) for m in out["metric"]]
    for column in ("n_runs", "n_diverged", "n_missing", "n"):
        out[column] = out[column].astype("int64")
    order = [*keys, "metric", "unit", "n_runs", "n_diverged", "n_missing", "n", "mean", "std"]
    order += ["sem", *(f"p{q}" for q in PERCENTILES), "ci_low", "ci_high", "ci_method"]
    return out[order]


def parse_pair(text: str, controllers: Sequence[str]) -> tuple[str, str]:
    """``"fosmc-fbl"`` or ``"fosmc - fbl"`` -> ``("fosmc", "fbl")``, checked against names.

    Controller names may contain ``-``; the split is the one whose both sides are names.
    """
    text = text.strip()
    candidates = []
    for i, char in enumerate(text):
        if char == "-":
            a, b = text[:i].strip(), text[i + 1 :].strip()
            if a in controllers and b in controllers:
                candidates.append((a, b))
    if len(candidates) != 1:
        known = ", ".join(controllers)
        problem = "ambiguous" if candidates else "not of the form A-B with A, B controllers"
        raise StatisticsError(f"paired comparison {text!r} is {problem} (controllers: {known})")
    a, b = candidates[0]
    if a == b:
        raise StatisticsError(f"paired comparison {text!r} compares a controller with itself")
    return a, b


def _wilcoxon(d: np.ndarray) -> np.ndarray:
    """Two-sided Wilcoxon signed-rank p-value of each row of ``d`` (NaN = not a pair).

    scipy's default (exact for n <= 50, else the normal approximation) where a row has no
    zero differences and no ties; the normal approximation (with zero and tie corrections)
    where it has, because scipy would otherwise fall back to a permutation test that takes
    seconds per row.
    """
    out = np.full(d.shape[0], np.nan)
    n = np.sum(np.isfinite(d), axis=1)
    nonzero = np.nansum(np.abs(d), axis=1) > 0
    rows = np.flatnonzero((n >= 2) & nonzero)
    if rows.size == 0:
        return out
    magnitudes = np.sort(np.abs(d[rows]), axis=1)  # NaN sort last
    tied = np.any(magnitudes[:, 1:] == magnitudes[:, :-1], axis=1) | np.any(magnitudes == 0, axis=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # small samples: scipy warns that p is approximate
        for subset, method in ((rows[~tied], "auto"), (rows[tied], "asymptotic")):
            if subset.size == 0:
                continue
            # One call over every group of a balanced sweep; NaN (excluded pairs) are omitted
            # row by row.
            try:
                test = sps.wilcoxon(d[subset], axis=1, nan_policy="omit", method=method)
            except ValueError:  # scipy < 1.13 calls the normal approximation "approx"
                test = sps.wilcoxon(d[subset], axis=1, nan_policy="omit", method="approx")
            out[subset] = test.pvalue
    return out


def paired(
    summary: pd.DataFrame,
    a: str,
    b: str,
    by: Sequence[str] = (),
    metrics: Sequence[str] | None = None,
    key: Sequence[str] = ("point",),
    confidence: float = CONFIDENCE,
) -> pd.DataFrame:
    """Paired differences A - B of each metric per group (see the module docstring).

    The interval and the t test are those of :func:`scipy.stats.ttest_rel` (the t interval of
    the mean difference and the two-sided p of t = mean / sem with n - 1 degrees of freedom),
    evaluated for all groups at once with :data:`scipy.stats.t`; the tests check them against
    ``ttest_rel``.

    Parameters
    ----------
    summary : pandas.DataFrame
        One row per point and controller.
    a, b : str
        Controller names.
    by : sequence of str
        Non-random parameter columns that define a group.
    metrics : sequence of str, optional
        Metric columns (default :func:`metric_columns`).
    key : sequence of str
        Columns that identify one sample, shared by the two controllers' rows (a sweep point:
        the same draws, wind and noise for every controller of it).
    confidence : float
        Level of the interval of the mean difference.

    Returns
    -------
    pandas.DataFrame
        One row per group and metric: ``by``, ``pair``, ``a``, ``b``, ``metric``, ``unit``,
        ``n_pairs``, ``n_diverged_a``, ``n_diverged_b``, ``n_missing``, ``n``, ``mean_a``,
        ``mean_b``, ``mean_diff``, ``std_diff``, ``sem_diff``, ``median_diff``, ``ci_low``,
        ``ci_high``, ``ci_method``, ``p_ttest``, ``p_wilcoxon``, ``fraction_a_lower``.
    """
    metrics = list(metric_columns(summary) if metrics is None else metrics)
    names = list(dict.fromkeys(summary["controller"].astype(str)))
    for name in (a, b):
        if name not in names:
            raise StatisticsError(f"no controller {name!r} in the results ({', '.join(names)})")
    key, by = list(key), list(by)
    sides = {}
    for side, name in (("a", a), ("b", b)):
        rows = summary[summary["controller"].astype(str) == name]
        if rows.duplicated(key).any():
            raise StatisticsError(f"controller {name!r} has several rows per {key}: not paired")
        frame = rows[[*key, *by]].copy()
        frame["_diverged"] = _diverged(rows)
        frame[metrics] = rows[metrics].to_numpy(dtype=float)
        sides[side] = frame.set_index(key)
    joined = sides["a"].merge(
        sides["b"].drop(columns=by),
        how="inner",
        left_index=True,
        right_index=True,
        suffixes=("_a", "_b"),
    )
    # Points present for one controller only cannot be paired: say so rather than drop them.
    unpaired = len(sides["a"]) + len(sides["b"]) - 2 * len(joined)
    if unpaired:
        raise StatisticsError(f"{unpaired} row(s) of {a!r} or {b!r} have no partner point")
    joined = joined.reset_index(drop=True)
    if by:
        group = joined.groupby(by, sort=False, dropna=False).ngroup().to_numpy()
        firsts = joined.groupby(by, sort=False, dropna=False).head(1)[by].reset_index(drop=True)
    else:
        group = np.zeros(len(joined), dtype=int)
        firsts = pd.DataFrame(index=[0])
    n_groups = int(group.max()) + 1 if len(group) else 0
    # Rows of each group laid out as a (groups, pairs) array, NaN-padded if unbalanced.
    order = np.argsort(group, kind="stable")
    sizes = np.bincount(group, minlength=n_groups)
    slot = np.arange(len(group)) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    width = int(sizes.max()) if n_groups else 0

    def layout(values: np.ndarray) -> np.ndarray:
        out = np.full((n_groups, width), np.nan)
        out[group[order], slot] = values[order]
        return out

    div_a = joined["_diverged_a"].to_numpy(dtype=bool)
    div_b = joined["_diverged_b"].to_numpy(dtype=bool)
    usable = ~div_a & ~div_b
    n_div_a = np.bincount(group, weights=div_a, minlength=n_groups).astype(int)
    n_div_b = np.bincount(group, weights=div_b, minlength=n_groups).astype(int)
    n_usable = np.bincount(group, weights=usable, minlength=n_groups).astype(int)
    frames = []
    for metric in metrics:
        xa = joined[f"{metric}_a"].to_numpy(dtype=float)
        xb = joined[f"{metric}_b"].to_numpy(dtype=float)
        finite = usable & np.isfinite(xa) & np.isfinite(xb)
        d = layout(np.where(finite, xa - xb, np.nan))
        n = np.sum(np.isfinite(d), axis=1)
        with warnings.catch_warnings(), np.errstate(invalid="ignore", divide="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)  # empty groups: NaN, said by n = 0
            mean = np.nanmean(d, axis=1)
            std = np.where(n >= 2, np.nanstd(d, axis=1, ddof=1), np.nan)
            median = np.nanmedian(d, axis=1)
            lower = np.where(n > 0, np.sum(d < 0, axis=1) / np.maximum(n, 1), np.nan)
            mean_a = np.nanmean(layout(np.where(finite, xa, np.nan)), axis=1)
            mean_b = np.nanmean(layout(np.where(finite, xb, np.nan)), axis=1)
            sem = std / np.sqrt(n)
            low, high = _t_interval(mean, sem, n.astype(float), confidence)
            dof = np.where(n >= 2, n - 1, np.nan)
            p_t = np.where(sem > 0, 2.0 * sps.t.sf(np.abs(mean / sem), dof), np.nan)
        frame = firsts.copy()
        frame["pair"], frame["a"], frame["b"] = f"{a}-{b}", a, b
        frame["metric"], frame["unit"] = metric, metric_unit(metric)
        frame["n_pairs"], frame["n_diverged_a"], frame["n_diverged_b"] = sizes, n_div_a, n_div_b
        frame["n_missing"], frame["n"] = n_usable - n, n
        frame["mean_a"], frame["mean_b"] = mean_a, mean_b
        frame["mean_diff"], frame["std_diff"], frame["sem_diff"] = mean, std, sem
        frame["median_diff"], frame["ci_low"], frame["ci_high"] = median, low, high
        frame["ci_method"] = f"paired t {confidence:.0%}"
        frame["p_ttest"], frame["p_wilcoxon"] = p_t, _wilcoxon(d)
        frame["fraction_a_lower"] = lower
        frames.append(frame)
    columns = [*by, "pair", "a", "b", "metric", "unit", "n_pairs", "n_diverged_a"]
    columns += ["n_diverged_b", "n_missing", "n", "mean_a", "mean_b", "mean_diff", "std_diff"]
    columns += ["sem_diff", "median_diff", "ci_low", "ci_high", "ci_method", "p_ttest"]
    columns += ["p_wilcoxon", "fraction_a_lower"]
    if not frames:
        return pd.DataFrame(columns=columns)
    # Group-major order: every metric of the first group, then the next group.
    out = pd.concat(frames, ignore_index=True)
    out["_group"] = np.tile(np.arange(n_groups), len(metrics))
    out = out.sort_values("_group", kind="stable").drop(columns="_group")
    return out[columns].reset_index(drop=True)


@dataclass
class SweepStatistics:
    """The two statistics tables of a sweep and how they were grouped."""

    by: list[str]
    pairs: list[tuple[str, str]]
    table: pd.DataFrame  # statistics.parquet
    paired: pd.DataFrame  # paired.parquet

    def info(self) -> dict:
        """What the manifest records about the tables."""
        return {
            "by": self.by,
            "pairs": [f"{a}-{b}" for a, b in self.pairs],
            "confidence": CONFIDENCE,
            "interval": "Student t interval of the mean (paired: of the mean difference)",
            "percentiles": list(PERCENTILES),
            "paired_tests": ["scipy.stats.ttest_rel", "scipy.stats.wilcoxon"],
        }


def default_pairs(controllers: Sequence[str]) -> list[tuple[str, str]]:
    """Every controller against the first one (the reference, e.g. FBL listed first)."""
    return [(c, controllers[0]) for c in controllers[1:]]


def sweep_statistics(
    summary: pd.DataFrame,
    by: Sequence[str],
    pairs: Sequence[str] | None = None,
    metrics: Sequence[str] | None = None,
) -> SweepStatistics:
    """:func:`describe` and :func:`paired` of a sweep summary.

    Parameters
    ----------
    summary : pandas.DataFrame
        ``summary.parquet`` of a sweep.
    by : sequence of str
        Non-random parameter columns.
    pairs : sequence of str, optional
        ``"A-B"`` comparisons; default :func:`default_pairs` of the controllers in order.
    """
    controllers = list(dict.fromkeys(summary["controller"].astype(str)))
    chosen = (
        default_pairs(controllers) if pairs is None else [parse_pair(p, controllers) for p in pairs]
    )
    table = describe(summary, by, metrics)
    frames = [paired(summary, a, b, by, metrics) for a, b in chosen]
    paired_table = pd.concat(frames, ignore_index=True) if frames else paired_empty(by)
    return SweepStatistics(list(by), chosen, table, paired_table)


def paired_empty(by: Sequence[str]) -> pd.DataFrame:
    """An empty paired table with the right columns (a sweep of one controller)."""
    columns = [*by, "pair", "a", "b", "metric", "unit", "n_pairs", "n_diverged_a"]
    columns += ["n_diverged_b", "n_missing", "n", "mean_a", "mean_b", "mean_diff", "std_diff"]
    columns += ["sem_diff", "median_diff", "ci_low", "ci_high", "ci_method", "p_ttest"]
    columns += ["p_wilcoxon", "fraction_a_lower"]
    return pd.DataFrame(columns=columns)


def headline(
    result: SweepStatistics, metrics: Sequence[str], max_groups: int = 10
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The rows of ``metrics`` to print after a sweep (at most ``max_groups`` groups each)."""

    def thin(frame: pd.DataFrame) -> pd.DataFrame:
        frame = frame[frame["metric"].isin(metrics)]
        if not result.by or frame.empty:
            return frame
        groups = frame[result.by].drop_duplicates()
        if len(groups) > max_groups:
            pick = np.unique(np.linspace(0, len(groups) - 1, max_groups).round().astype(int))
            groups = groups.iloc[pick]
        return frame.merge(groups, on=result.by)

    return thin(result.table), thin(result.paired)
