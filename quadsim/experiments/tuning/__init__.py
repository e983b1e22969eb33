r"""Gain tuning: a controller's parameters optimised over a robustness set, in batches, resumably.

A tuning run (``quadsim tune``) takes a base scenario, one of its controllers and a spec
(:class:`TuneSpec`, the ``tune:`` block of a tuning file or the command-line options):

- **parameters** with bounds on a linear or log scale, addressed like sweep targets
  (:mod:`quadsim.schema.targets`): ``kp`` sets every channel of FBL's Kp to one value (tied),
  ``kp.z`` only the altitude channel, ``kp.roll+kp.pitch`` ties two channels;
- an **objective** and **constraints** over metrics aggregated across the robustness set
  (:mod:`quadsim.experiments.objectives`), e.g. ``mean(z_itae) + 0.05 * mean(u1_chattering)`` and
  ``count(diverged) == 0``;
- a **robustness set**: a sweep over plant masses, inertia scales, wind seeds, ... written
  exactly as a sweep's parameters (lists, grids, or distributions drawn ``samples`` times with
  a ``seed``; :mod:`quadsim.experiments.sweep`). The set is drawn once, and every candidate is flown
  on the same members; random streams are keyed by a run's seed and the stream's name alone
  (:mod:`quadsim.foundation.streams`), so a member's turbulence and sensor noise are the same for
  every candidate: common random numbers, and differences between candidates are differences of the
  controllers, not of the draws.

The optimiser is :func:`scipy.optimize.differential_evolution` with ``vectorized=True`` and
``updating="deferred"``: it hands over a whole generation at once, and the generation times
the robustness set is simulated as one batch (one :func:`quadsim.simulate` call, split only
if it would exceed the memory budget). Constraints are scipy's (Lampinen's feasibility rules:
a feasible candidate beats an infeasible one, two infeasible ones are ranked by violation);
a candidate whose objective is NaN (a diverged member) is infeasible. The budget is counted
in simulations (candidates x members); it fixes the number of generations, and the search
stops earlier if DE's convergence test (``tol``) is met. ``optimizer: cma`` runs CMA-ES (the
``cma`` extra) over the same evaluator instead (:func:`~.optimizers.run_cma`).

Resuming after a kill
    Every simulated batch is written atomically to ``evaluations/batch-NNNNN.parquet`` before
    the optimiser sees its values. A resumed run starts the optimiser afresh from the same seed
    with a cache of the stored evaluations, keyed by the exact bytes of the parameter vectors
    the optimiser asks for: it replays its own history (the same random draws meet the same
    values, so it asks for the same vectors) without simulating, until it reaches the first
    vector with no stored result, and from there on it simulates as an uninterrupted run would.
    No optimiser state is pickled, so the replay is exact by construction, whatever scipy
    (or ``cma``) keeps internally. The folder's manifest holds a fingerprint of the spec and of
    every member scenario; a resume into a folder of another spec is refused.

Outputs, in ``OUT/<name>-<hash>/``::

    manifest.json        spec, fingerprint, members, budget, status, best, provenance
    evaluations/         one file per simulated batch: every (candidate, member) summary row
    history.parquet      one row per candidate: parameters, aggregates, objective, constraint
                         values and violations, feasibility, best-so-far
    best.yaml            the best feasible candidate as a controller preset
    members/member-NNN.yaml   each member scenario flown by ``../best.yaml``
    convergence.png      best feasible objective vs simulations (with matplotlib)

The objective reported for ``best.yaml`` is computed from one :func:`~quadsim.simulate` call
per member, as ``quadsim run members/member-NNN.yaml`` computes it, so re-running those files
reproduces it exactly. The batched search value of the same candidate is kept beside it
(``objective_search``): lanes of a batch evolve bit for bit as single runs, but the metrics'
integrals are BLAS sums whose rounding depends on the batch width (about 1e-16 relative).

Modules: :mod:`.spec` (what is asked), :mod:`.plan` (parameters, members, fingerprint),
:mod:`.evaluate` (batches and their replay cache), :mod:`.optimizers` (DE, CMA-ES),
:mod:`.outputs` (best candidate, ``best.yaml``, members, figure), :mod:`.run` (the folder).
"""

from .evaluate import TuneProgress
from .outputs import evaluate_preset, score_summary
from .plan import REPORTED, TunedParameter, TunePlan, build_tune
from .run import LOCK_FILE, TuneResult, run_tune, tune
from .spec import (
    Bound,
    RobustnessSpec,
    TuneError,
    TuneSpec,
    build_spec,
    load_tune,
    merge_spec,
    parse_bound,
)

__all__ = [
    "LOCK_FILE",
    "REPORTED",
    "Bound",
    "RobustnessSpec",
    "TuneError",
    "TunePlan",
    "TuneProgress",
    "TuneResult",
    "TuneSpec",
    "TunedParameter",
    "build_spec",
    "build_tune",
    "evaluate_preset",
    "load_tune",
    "merge_spec",
    "parse_bound",
    "run_tune",
    "score_summary",
    "tune",
]
