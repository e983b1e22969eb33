#!/usr/bin/env bash
# Regression gate: run the comparison suite (scenarios/ci/*.yaml) into a temporary folder and
# compare it with the committed baseline and its relation rules.
#   exit 0: every metric within tolerance and every rule holds
#   exit 1: a metric moved beyond tolerance or a rule fails
#   exit 2: bad input (malformed baseline or rule, unknown controller or metric)
# Usage: .ci/gate.sh [--update-baseline]   (from anywhere; QUADSIM overrides the executable)
# After a deliberate change of behaviour, rerun with --update-baseline and commit the diff.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
quadsim="${QUADSIM:-$root/.venv/bin/quadsim}"
[ -x "$quadsim" ] || quadsim="quadsim"
suite="$root/scenarios/ci"
results="${QUADSIM_GATE_RESULTS:-$(mktemp -d "${TMPDIR:-/tmp}/quadsim-gate.XXXXXX")}"

for scenario in "$suite"/*.yaml; do
    "$quadsim" run "$scenario" --out "$results" --quiet >/dev/null
done
echo "suite results: $results" >&2
exec "$quadsim" compare "$results" --baseline "$suite/baseline.json" "$@"
