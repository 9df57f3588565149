site_name: softstart
site_description: Smooth start-up torque profiles for hydraulic forest-crane winches, by optimal control
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  hooks.py
hooks:
  - docs/hooks.py
validation:
  links:
    not_found: warn
    anchors: warn
nav:
  - Home: index.md
  - Commands:
      - run: commands/run.md
      - simulate: commands/simulate.md
      - compare: commands/compare.md
      - pareto: commands/pareto.md
      - robust: commands/robust.md
      - map: commands/map.md
      - sweep: commands/sweep.md
      - fit: commands/fit.md
      - tune: commands/tune.md
      - modes: commands/modes.md
      - report: commands/report.md
      - compile: commands/compile.md
  - Slack rope and breakaway: slack.md
  - The model: model.md
  - Problem files: problem-file.md
  - Python API: api.md
  - Reproducibility: reproducibility.md
  - Troubleshooting: troubleshooting.md
  - Benchmarks: benchmarks.md
  - Random cranes: random-cranes.md
  - Package layout: layout.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: null
            show_source: false
            members_order: source
            show_root_heading: true
            heading_level: 2
