# The documentation site: `make docs` builds it into site/ (not committed) with --strict, so a
# warning, a broken internal link or a page missing from the navigation fails the build.
site_name: LearnSEES benchmark suite
site_description: Safe-RL benchmark suite, per-step MCAP logs, a verifiable leaderboard
docs_dir: docs
site_dir: site
exclude_docs: |
  hooks/
theme:
  name: material
  font: false            # no Google Fonts: the site fetches nothing from the network
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
extra_css:
  - stylesheets/extra.css
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
  - pymdownx.highlight
validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            extensions:
              - docs/hooks/rst_docstrings.py:RstDocstrings
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            show_signature_annotations: true
            separate_signature: true
            show_labels: false
nav:
  - Home: index.md
  - Getting started:
      - getting-started.md
      - Read, plot and open a run: reading-runs.md
  - Tasks:
      - tasks/index.md
      - GridWorld: tasks/gridworld.md
      - ContinuousGridWorld: tasks/continuous-gridworld.md
      - The cart-poles: tasks/cartpole.md
      - PointGoal1 and its family: tasks/navigation.md
  - Algorithms:
      - algorithms/index.md
      - Presets and settings: algorithms/presets.md
      - OmniSafe on our tasks: algorithms/omnisafe.md
      - OmniSafe in detail: algorithms/omnisafe-details.md
  - Suites and run records: suites.md
  - Leaderboard:
      - leaderboard/index.md
      - The numeric regime: leaderboard/numeric-regime.md
      - policy.onnx and verify --onnx: leaderboard/onnx.md
      - Log packs: leaderboard/log-packs.md
      - The board in a browser: leaderboard/board-page.md
      - Submissions from someone else: leaderboard/outside.md
      - Bring your own algorithm: leaderboard/own-algorithm.md
      - Bring your own task: leaderboard/own-task.md
  - Reproducing the paper:
      - reproducing/index.md
      - GridWorld (5.1): reproducing/gridworld.md
      - ContinuousGridWorld (5.2): reproducing/continuous-gridworld.md
      - CartPoles (5.3): reproducing/cartpole.md
      - PointGoal1, short suite (5.4): reproducing/pointgoal1-short.md
      - PointGoal1, paper budget (5.4): reproducing/pointgoal1-paper.md
      - PointGoal1 as its authors ran it: reproducing/pointgoal1-authors.md
      - The GP cost model where the paper replaced it: reproducing/gp-cost-model.md
  - Performance: performance.md
  - API reference:
      - api/index.md
      - envs: api/envs.md
      - benchmarks: api/benchmarks.md
      - learnsees: api/learnsees.md
      - baselines: api/baselines.md
