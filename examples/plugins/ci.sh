#!/usr/bin/env bash
# The controller plugin path, end to end, as a plugin's own CI runs it: build quadsim's wheel,
# install it and the super-twisting example plugin into a fresh virtual environment (so that
# nothing of this checkout is importable: the plugin's tests need only quadsim's public
# quadsim.testing), run the plugin's tests from a folder outside the checkout, run its
# scenario, validate the scenario.yaml the run saved, gate one result with `quadsim compare`,
# and sweep one of its gains. Exits non-zero on the first failure.
#
# Reuses pip's cache (the fresh environment installs quadsim's dependencies from it). The
# numba cache is keyed by the installed files, so the environment compiles its loops afresh
# (the stsmc and fosmc loops and the law comparison's driver, about 1-2 minutes on 2 cores).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT

python -m pip wheel --quiet --no-deps --wheel-dir "$out/dist" "$root"
python -m venv "$out/venv"
venv="$out/venv/bin"
"$venv/python" -m pip install --quiet "$out"/dist/quadsim-*.whl "$here/quadsim-stsmc[test]"
export QUADSIM_CACHE_DIR="$out/numba-cache"

# The plugin's tests, from outside the checkout, against the installed wheel.
cp -r "$here/quadsim-stsmc/tests" "$out/plugin-tests"
cd "$out"
"$venv/python" - <<'PY'
import quadsim, quadsim.testing
assert "site-packages" in quadsim.__file__, f"quadsim imported from {quadsim.__file__}"
PY
"$venv/python" -m pytest -q -p no:cacheprovider plugin-tests

export PATH="$venv:$PATH"
quadsim run "$here/stsmc_hover.yaml" --out "$out/run" --quiet
folder="$(find "$out/run" -mindepth 1 -maxdepth 1 -type d -name 'stsmc_hover-*')"
test -f "$folder/scenario.yaml"
quadsim validate "$folder/scenario.yaml" > "$out/validated.yaml"
grep -q "^  type: stsmc$" "$out/validated.yaml"
# The manifest names the plugin that computed the stsmc rows, with a digest of its source.
python - "$folder/manifest.json" <<'PY'
import json, sys
plugins = json.load(open(sys.argv[1]))["provenance"]["controller_plugins"]
stsmc = plugins.get("stsmc", {})
assert stsmc.get("distribution") == "quadsim-stsmc" and len(stsmc.get("source_sha256", "")) == 64, plugins
PY
# Super-twisting's integral term absorbs the 2 kg -> 4 kg mismatch that FOSMC only reduces.
quadsim compare "$folder" --rule "stsmc.z_ss_error_abs <= 0.01 * fosmc.z_ss_error_abs"

quadsim sweep "$here/stsmc_hover.yaml" --param k2=0.5,1,2 --out "$out/sweep" --quiet
echo "plugin path OK"
