# The documentation site: `pip install -e ".[docs]"`, then `mkdocs serve` (live) or
# `mkdocs build --strict` (into site/; CI and tests/test_docs.py build it so).
site_name: apprentice
site_description: Learn policies, and the rewards behind them, from demonstrations.
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - search.highlight
    - content.code.copy
    - toc.follow
  palette:
    - scheme: default
      primary: indigo
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      primary: indigo
      toggle:
        icon: material/brightness-4
        name: Light mode

extra_css:
  - stylesheets/extra.css

exclude_docs: |
  _hooks/

hooks:
  # {{ record("NAME") }} on a page: benchmarks/records/NAME/report.md, read at build time
  - docs/_hooks/records.py

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Guides:
      - Demonstrations: guides/demos.md
      - Evaluate: guides/evaluate.md
      - Experts: guides/experts.md
      - Imitation: guides/imitation.md
      - Inverse RL: guides/irl.md
      - Environments: guides/environments.md
      - Teams: guides/teams.md
      - Benchmark suites: guides/bench.md
      - Hyperparameter search: guides/tune.md
      - Conventions and run folders: guides/conventions.md
      - Python API: guides/python.md
  - Benchmarks:
      - benchmarks/index.md
      - RL learners against stable-baselines3: benchmarks/rl-vs-sb3.md
      - Experts on every preset task: benchmarks/experts.md
      - Continuous control on two cores: benchmarks/continuous-control.md
      - apprentice bench itself: benchmarks/bench-overhead.md
      - apprentice tune: benchmarks/tune.md
      - Classic control: benchmarks/classic-imitation.md
      - The imitation suite: benchmarks/imitation-suite.md
      - The pursuit game: benchmarks/pursuit.md
      - Both teams of the pursuit game: benchmarks/teams.md
      - Inverse RL: benchmarks/irl.md
  - API reference:
      - reference/index.md
      - apprentice: reference/apprentice.md
      - Registry and config: reference/registry.md
      - Runs: reference/runs.md
      - Benchmark suites: reference/bench.md
      - RL learners: reference/rl.md
      - Imitation: reference/il.md
      - Inverse RL: reference/irl.md
      - Experts: reference/experts.md
      - Evaluation: reference/eval.md
      - Data: reference/data.md
      - Environments: reference/envs.md
      - Policies and networks: reference/nn.md
      - Rewards: reference/rewards.md
  - Design: design.md
  - Development: development.md
  - Changelog: changelog.md

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            extensions:
              # the docstrings' Sphinx roles (:class:`Policy`) as cross-references
              - docs/_hooks/griffe_roles.py:SphinxRoles
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            signature_crossrefs: true
            filters: ["!^_"]
            heading_level: 2

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
      toc_depth: 3
  - pymdownx.details
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite
  - pymdownx.superfences
