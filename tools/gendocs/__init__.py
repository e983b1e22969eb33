"""Every number in the README and docs/ from a results file, and every results file from a command.

Three steps, one module each:

* :mod:`.sources` — what is measured: each *source* (a scenario run, a sweep, the tuning
  study, a benchmark script) has the command a reader types and a function that runs it and
  writes ``docs/results/<name>.json`` (the figures, the command, the commit, the date and, for
  timings, the machine and its load);
* :mod:`.tables` — how a results file becomes a Markdown table or an inline value;
* :mod:`.markers` — where the tables go: between ``<!-- generated: NAME -->`` and
  ``<!-- /generated -->`` (and inline ``<!-- value: NAME -->…<!-- /value -->``) in README.md and
  docs/**.md. Text between markers is never typed by hand.

``python -m tools.gendocs render`` rewrites the generated blocks from the committed results
files; ``render --check`` fails (exit 1) if any block differs, naming the file and block and
showing the change; ``check --measure NAMES`` re-runs the named deterministic sources into a
temporary folder first, so a number that drifts in the code fails CI (``.ci/run``).
"""
