site_name: dqnlib
site_description: The DQN family in PyTorch, built from small composable parts.
site_url: https://dqnlib.github.io/dqnlib/
repo_url: https://github.com/dqnlib/dqnlib
repo_name: dqnlib/dqnlib
edit_uri: ""
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - navigation.footer
  palette:
    scheme: default
    primary: indigo
  font: false  # the system's fonts: no request to Google Fonts, so pages read the same offline

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Observation spaces and action masks: spaces.md
  - The modern DQN family:
      - family/index.md
      - "Distributional heads and rules: C51, QR-DQN, IQN": family/distributional.md
      - NoisyNets: family/noisy.md
      - "Munchausen: M-DQN and M-IQN": family/munchausen.md
      - Rainbow: family/rainbow.md
      - PQN: family/pqn.md
      - "Recurrent DQN: DRQN and R2D2": family/recurrent.md
  - "Offline DQN: Minari datasets, CQL, BC, BCQ and REM": offline.md
  - Presets: presets.md
  - Guides:
      - "Saving, loading and exporting": guides/saving-and-exporting.md
      - Reading the logged metrics: guides/metrics.md
      - Troubleshooting: guides/troubleshooting.md
      - "Pixel environments: MinAtar and Atari": guides/pixels.md
  - Examples: examples.md
  - Research recipes: recipes.md
  - Seeds, comparisons and tuning: experimenting.md
  - Distributed training (Ape-X): distributed.md
  - 'Past this machine: a throughput model': distributed-scaling.md
  - Experiments: experiments.md
  - Results per environment: results.md
  - Benchmarks:
      - benchmarks.md
      - "Where a CartPole step's time goes": benchmark-notes.md
      - Benchmark archive: benchmarks-archive.md
  - Picking environment: picking.md
  - CLI reference: cli.md
  - Upgrading: migration.md
  - Project:
      - Changelog: changelog.md
      - References: references.md
      - Citing and licence: citing.md
      - Contributing: contributing.md
  - API reference:
      - api/index.md
      - Protocols: api/protocols.md
      - The math layer: api/math.md
      - Configuration and the command line: api/config.md
      - Registry and named parts: api/registry.md
      - Update rules: api/update_rule.md
      - Networks: api/networks.md
      - Replay: api/replay.md
      - Exploration and schedules: api/exploration.md
      - Observation spaces: api/spaces.md
      - Environments: api/envs.md
      - "Agents: actor and learner": api/agent.md
      - Collector and episodes: api/collector.md
      - "Trainer, sources, update schedules and callbacks": api/trainer.md
      - "Building: launch and the builders": api/build.md
      - Run directories: api/run.md
      - Distributed training: api/distributed.md
      - Offline datasets: api/offline.md
      - "Plots, saved models, videos and export": api/plotting.md
      - "Experiments: seeds, comparisons and tuning": api/experiments.md

hooks:
  - docs/hooks.py

# Mermaid ships with the site, so the concepts page's diagram draws without internet:
# @mermaid-js/tiny 11.17.2 (mermaid without mindmap, architecture and KaTeX; MIT licence,
# docs/javascripts/mermaid-LICENSE.txt), unmodified from npm's dist/mermaid.tiny.js. Material
# uses a global `mermaid` when one is loaded and fetches it from unpkg only when none is;
# docs/hooks.py loads it (javascripts/mermaid.tiny.js, then mermaid-init.js) only on the
# pages that draw a diagram.
extra_css:
  - stylesheets/extra.css

exclude_docs: |
  hooks.py
  gen_cli.py
  preset_tables.py
  config_tables.py
  registry_tables.py
  api_links.py
  benchmark_pages.py
  recipes/*.py
  guides/*.py
  guides/*.csv

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.snippets:
      base_path: [docs/recipes, .]
      check_paths: true
  - pymdownx.superfences:
      custom_fences:
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format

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
            show_root_full_path: false
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
            heading_level: 2
