"""What a tuning run is asked to do (:class:`TuneSpec`): parameters with bounds, objective,
constraints, robustness set, optimiser and budget; read from a tuning file, with the command
line's options merged in (:func:`merge_spec`, :func:`build_spec`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, ValidationError, field_validator

from ...foundation.errors import FieldProblem, ScenarioError
from ...foundation.fields import StrictModel
from ...foundation.files import load_yaml_file
from ...foundation.streams import MAX_SEED
from ...schema import Scenario, load_scenario, scenario_from_dict
from ...schema.loading import problems_from_validation
from ...schema.overrides import Override, apply_overrides

__all__ = [
    "Bound",
    "RobustnessSpec",
    "TuneError",
    "TuneSpec",
    "build_spec",
    "load_tune",
    "merge_spec",
    "parse_bound",
]


#: Largest simulation budget of a tuning run: a typo guard. A billion simulations of even a
#: short run (1000 steps) are 1e12 vehicle-steps, days of this machine at ~2e6 steps/s.
MAX_BUDGET = 1_000_000_000


class TuneError(ScenarioError):
    """A tuning spec or folder that cannot be used (the CLI exits 2 on it)."""

    heading = "cannot tune"


class Bound(StrictModel):
    """Bounds of one tuned parameter: ``[low, high]`` on a linear or log scale."""

    low: float = Field(description="lower bound, in the parameter's unit")
    high: float = Field(description="upper bound, in the parameter's unit")
    scale: Literal["linear", "log"] = Field("linear", description="linear or log (decades)")


class RobustnessSpec(StrictModel):
    """The robustness set: a sweep's parameters, drawn once
    (:class:`~quadsim.experiments.sweep.SweepSpec`)."""

    params: dict[str, str | float | int | bool | list[str | float | int | bool]] = Field(
        default_factory=dict,
        description="member parameters (mass, inertia_scale, seed, ...) in the sweep grammar",
    )
    mode: Literal["grid", "zip"] = Field("grid", description="grid (cartesian) or zip")
    samples: int | None = Field(None, ge=1, le=100_000, description="draws of distributions")
    seed: int = Field(0, ge=0, le=MAX_SEED, description="seed of the draws")
    lhs: bool = Field(False, description="Latin hypercube instead of plain Monte Carlo draws")


class TuneSpec(StrictModel):
    """A tuning run as written in a ``tune:`` block (or assembled from the command line)."""

    name: str = Field(
        "tune", pattern=r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$", description="tuning name (folder)"
    )
    base: str | None = Field(
        None, description="base scenario file, relative to the tuning file (default: this file)"
    )
    controller: str | None = Field(
        None,
        description="controller to tune: a name in the scenario, or a preset name (default: "
        "the scenario's only controller)",
    )
    params: dict[str, str | Bound] = Field(
        default_factory=dict,
        description="parameter -> bounds: log(a, b), linear(a, b), uniform(a, b), "
        "loguniform(a, b) or {low, high, scale}",
    )
    objective: str = Field("", description="expression to minimise, e.g. mean(z_itae)")
    constraints: list[str] = Field(default_factory=list, description="e.g. count(diverged) == 0")
    robustness: RobustnessSpec = Field(
        default_factory=RobustnessSpec, description="members every candidate is flown on"
    )
    optimizer: Literal["de", "cma"] = Field(
        "de", description="de (scipy's differential evolution) or cma (CMA-ES, the cma extra)"
    )
    sigma0: float = Field(
        0.3, gt=0, le=1, description="CMA-ES initial step, a fraction of the box's width"
    )
    population: int = Field(16, ge=5, le=100_000, description="candidates per generation")
    budget: int = Field(
        4000, ge=1, le=MAX_BUDGET, description="simulations (candidates x members) at most"
    )
    # cma is seeded with seed + 1 (it reads 0 as "draw a seed"), within numpy's seed range.
    seed: int = Field(0, ge=0, le=MAX_SEED - 1, description="seed of the optimiser")
    tol: float = Field(
        0.01, ge=0, description="DE's relative convergence tolerance (0: use the whole budget)"
    )
    mutation: tuple[float, float] = Field((0.5, 1.0), description="DE mutation (dither) range")
    recombination: float = Field(0.7, ge=0, le=1, description="DE crossover probability")

    @field_validator("mutation")
    @classmethod
    def _mutation(cls, value: tuple[float, float]) -> tuple[float, float]:
        if not 0 <= value[0] <= value[1] < 2:
            raise ValueError("mutation must be (low, high) with 0 <= low <= high < 2")
        return value


_BOUND = re.compile(
    r"^\s*(linear|log|uniform|loguniform)\s*\(\s*([^,()]+?)\s*,\s*([^,()]+?)\s*\)\s*$"
)


def parse_bound(text: str | Bound, name: str = "") -> Bound:
    """``log(a, b)`` / ``loguniform(a, b)`` (log scale) or ``linear(a, b)`` / ``uniform(a, b)``.

    Raises
    ------
    TuneError
        For other text, non-numbers, ``a >= b`` and non-positive bounds on a log scale.
    """
    if isinstance(text, Bound):
        bound = text
    else:
        match = _BOUND.match(str(text))
        where = f"params.{name}" if name else "bounds"
        allowed = "log(a, b), linear(a, b), uniform(a, b), loguniform(a, b), {low, high, scale}"
        if match is None:
            raise TuneError("tune", [FieldProblem(where, f"cannot read {text!r}", allowed)])
        try:
            low, high = float(match.group(2)), float(match.group(3))
        except ValueError:
            raise TuneError(
                "tune", [FieldProblem(where, f"bounds of {text!r} must be numbers", allowed)]
            ) from None
        scale = "log" if match.group(1) in ("log", "loguniform") else "linear"
        bound = Bound(low=low, high=high, scale=scale)
    problem = None
    if not (math.isfinite(bound.low) and math.isfinite(bound.high)) or not bound.low < bound.high:
        problem = f"needs finite low < high, got [{bound.low}, {bound.high}]"
    elif bound.scale == "log" and bound.low <= 0:
        problem = f"a log scale needs low > 0, got {bound.low}"
    if problem:
        raise TuneError("tune", [FieldProblem(f"params.{name}", problem)])
    return bound


def load_tune(path: str | Path) -> tuple[TuneSpec, Scenario]:
    """Read a tuning file or a scenario file (with or without a ``tune:`` block).

    As with sweep files: ``tune: {base: other.yaml, ...}`` names the base scenario (relative
    to the file) and the file holds nothing else; a file with ``tune:`` and scenario fields is
    its own base; a plain scenario file is a base with an empty spec (from the command line).
    """
    path = Path(path)
    data = load_yaml_file(path, TuneError)  # unreadable, duplicate keys, too deep: TuneError
    if not isinstance(data, dict):
        raise TuneError(str(path), [FieldProblem("", "the file must contain a mapping")])
    block = data.pop("tune", None) or {}
    data.pop("sweep", None)  # a sweep file may be tuned too; its sweep block is not used
    try:
        spec = TuneSpec.model_validate(block)
    except ValidationError as exc:
        problems = problems_from_validation(exc, TuneSpec)
        raise TuneError(
            str(path), [FieldProblem(f"tune.{p.location}", p.problem, p.allowed) for p in problems]
        ) from None
    if spec.base is not None:
        if data:
            raise TuneError(
                str(path),
                [FieldProblem(", ".join(data), "a tuning file with tune.base has no other keys")],
            )
        base = load_scenario((path.parent / spec.base).resolve())
    else:
        base = scenario_from_dict(data, source=str(path), folder=path.parent)
        if "name" not in block:
            spec = spec.model_copy(update={"name": f"{path.stem}"})
    return spec, base


def merge_spec(spec: TuneSpec, **fields: Any) -> TuneSpec:
    """``spec`` with the given fields replaced (a new spec; ``spec`` is left as it is).

    Parameters
    ----------
    spec : TuneSpec
        The spec as read.
    **fields
        :class:`TuneSpec` fields; ``None`` keeps the spec's. ``params`` are merged into the
        spec's (a name given again takes the new bounds). ``robustness`` may be a partial
        mapping: its ``None`` values keep the spec's, and its ``params`` are merged into the
        robustness set's the same way.

    Raises
    ------
    TuneError
        For a field the schema rejects.
    """
    update = {k: v for k, v in fields.items() if v is not None}
    if "params" in update:
        update["params"] = {**spec.params, **update["params"]}
    if isinstance(update.get("robustness"), dict):
        partial = {k: v for k, v in update["robustness"].items() if v is not None}
        if "params" in partial:
            partial["params"] = {**spec.robustness.params, **partial["params"]}
        update["robustness"] = {**spec.robustness.model_dump(), **partial}
    try:
        return TuneSpec.model_validate({**spec.model_dump(), **update})
    except ValidationError as exc:
        raise TuneError("tune", problems_from_validation(exc, TuneSpec)) from None


def build_spec(
    source: str | Path | Scenario, *, overrides: Sequence[str] = (), **fields: Any
) -> tuple[TuneSpec, Scenario, list[Override]]:
    """The tuning spec and base scenario of ``source``, with the caller's options merged.

    Parameters
    ----------
    source : path or Scenario
        A tuning file, a scenario file (with or without a ``tune:`` block) or a scenario.
    overrides : sequence of str
        ``PATH=VALUE`` items (``--set``, :mod:`quadsim.schema.overrides`) applied to the base
        scenario in order and validated like the file.
    **fields
        Merged by :func:`merge_spec`.

    Returns
    -------
    spec, base, applied
        The merged spec, the base scenario with the overrides applied, and what each override
        changed (for :func:`~quadsim.experiments.tuning.plan.build_tune`).
    """
    if isinstance(source, Scenario):
        spec, base, where = TuneSpec(name=source.name), source, source.name
    else:
        (spec, base), where = load_tune(source), str(source)
    base, applied = apply_overrides(base, overrides, source=where)
    return merge_spec(spec, **fields), base, applied
