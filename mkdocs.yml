# The documentation site: pip install '.[docs]' && mkdocs serve (CI: mkdocs build --strict).
# docs/index.md is README.md, copied by python -m tools.gendocs render.
site_name: quadsim
site_description: Batch experiment runner for quadrotor control research (FOSMC, FBL and baselines)
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: info
nav:
  - Home: index.md
  - User guide:
      - Scenarios: scenarios.md
      - Running and what a run writes: running.md
      - Sweeps: sweeps.md
      - Naming any field (--set, sweeps, tuning): targets.md
      - Command-line options: command_line.md
      - Tuning: tuning.md
      - Studies: studies.md
      - Comparing and the CI gate: compare.md
      - Figures and reports: plotting.md
      - Reading results with pandas: reading_results.md
      - What quadsim writes and checks: outputs.md
      - Random streams: random_streams.md
      - Scenario reference: scenario_reference.md
  - Controller authors:
      - Writing a controller: controllers.md
      - Controllers, wind, rotors, sensors: extensions.md
  - Model and fractional calculus:
      - The model and laws: model.md
      - Fractional operators: fractional.md
  - Reproducing the paper: paper.md
  - Benchmarks: benchmarks.md
  - API reference:
      - Running: api/running.md
      - Scenario schema: api/schema.md
      - Controllers: api/controllers.md
      - Fractional operators: api/fractional.md
      - Experiments: api/experiments.md
      - Results and figures: api/results.md
      - Gate: api/gate.md
