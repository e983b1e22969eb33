#!/usr/bin/env bash
# The controller plugin path, end to end, in the current virtual environment: install quadsim
# and the super-twisting example plugin (editable), run the plugin's tests, run its scenario,
# validate the scenario.yaml the run saved, gate one result with `quadsim compare`, and sweep
# one of its gains. Exits non-zero on the first failure. About 30 s once compiled (the first
# run compiles the stsmc loop, 10-20 s, cached under ~/.cache/quadsim).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT

python -m pip install --quiet -e "$root" -e "$here/quadsim-stsmc[test]"
python -m pytest -q -p no:cacheprovider "$here/quadsim-stsmc/tests"

quadsim run "$here/stsmc_hover.yaml" --out "$out/run" --quiet
folder="$(find "$out/run" -mindepth 1 -maxdepth 1 -type d -name 'stsmc_hover-*')"
test -f "$folder/scenario.yaml"
quadsim validate "$folder/scenario.yaml" > "$out/validated.yaml"
grep -q "^  type: stsmc$" "$out/validated.yaml"
# The manifest names the plugin that computed the stsmc rows.
python - "$folder/manifest.json" <<'PY'
import json, sys
plugins = json.load(open(sys.argv[1]))["provenance"]["controller_plugins"]
assert plugins.get("stsmc", "").startswith("quadsim-stsmc "), plugins
PY
# Super-twisting's integral term absorbs the 2 kg -> 4 kg mismatch that FOSMC only reduces.
quadsim compare "$folder" --rule "stsmc.z_ss_error_abs <= 0.01 * fosmc.z_ss_error_abs"

quadsim sweep "$here/stsmc_hover.yaml" --param k2=0.5,1,2 --out "$out/sweep" --quiet
echo "plugin path OK"
