site_name: underactuated2r
site_description: "A horizontal planar 2R arm with a passive second joint: a Gymnasium env, an iterative-steering expert, the seed paper made executable, and RL baselines."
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

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            merge_init_into_class: true

markdown_extensions:
  - admonition
  - tables
  - attr_list
  - md_in_html
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.snippets:
      base_path: [".", "benchmarks/results"]
      check_paths: true

nav:
  - Home: index.md
  - Environment: environment.md
  - Cycle-level env: cycle-env.md
  - Model and integrator: model.md
  - Expert: expert.md
  - Paper reproduction: paper-reproduction.md
  - RL baselines: rl-baselines.md
  - Scaling: scaling.md
  - Imitation: imitation.md
  - Learned steering: learned-steering.md
  - Robustness: robustness.md
  - Physical limit: physical-limit.md
  - Performance: performance.md
  - Command line: cli.md
  - Datasets: datasets.md
  - API reference:
      - Model: api/model.md
      - Environments: api/envs.md
      - Control: api/control.md
      - Trajectory optimisation: api/trajopt.md
      - Evaluation: api/evaluation.md
      - Metrics and tasks: api/metrics-tasks.md
      - Analysis: api/analysis.md
      - Data: api/data.md
