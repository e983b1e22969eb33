# Example CI for quadsim: install, lint, test, run the regression gate, upload figures.
name: quadsim
on:
  push:
  pull_request:
jobs:
  test-and-gate:
    runs-on: ubuntu-latest
    timeout-minutes: 30
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip
      - name: Install
        run: |
          python -m venv .venv
          .venv/bin/pip install --upgrade pip
          .venv/bin/pip install -e ".[dev]" || .venv/bin/pip install -e . pytest hypothesis ruff matplotlib
      - name: Lint
        run: .venv/bin/ruff check . && .venv/bin/ruff format --check .
      - name: Tests
        run: .venv/bin/pytest -q
      - name: Regression gate (scenarios/ci against scenarios/ci/baseline.json)
        env:
          QUADSIM_GATE_RESULTS: ${{ runner.temp }}/gate
        run: status=0; .ci/gate.sh --json > gate.json || status=$?; cat gate.json; exit $status
      - name: Figures and report of the gate suite
        if: always()
        run: |
          for run in "$RUNNER_TEMP"/gate/*/; do
            .venv/bin/quadsim plot "$run" --out "figures/$(basename "$run")" --format png,svg
            .venv/bin/quadsim report "$run" --out "figures/$(basename "$run").html"
          done
      - uses: actions/upload-artifact@v4
        if: always()
        with:
          name: quadsim-figures
          path: |
            figures/
            gate.json
