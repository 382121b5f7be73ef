# The documentation site: `make docs` builds it into site/ with --strict (CI runs it).
# The chapters are the pages of docs/; the API reference is generated from the docstrings
# (mkdocstrings reads python/ statically, and the C++ core's names from python/hsr/_core.pyi).
site_name: hsr
site_description: Make a cheap range sensor look like the laser a navigation policy was trained on
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
# The job cache and the raw result files are data, not pages.
exclude_docs: |
  results/cache/
  *.json
  *.csv
  *.txt
  *.npz
validation:
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [python]
          options:
            extensions:
              - tools/griffe_comments.py:CommentDocstrings
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            docstring_style: sphinx
            filters: ["!^_"]
nav:
  - Home: index.md
  - Guide:
      - Design: design.md
      - Method: method.md
      - Simulator: sim.md
      - Learning: rl.md
      - Robot logs: io.md
      - Planner: planner.md
      - Synchronization: sync.md
      - Recording: recording.md
      - Robustness: robustness.md
  - Evidence:
      - Reproduction: reproduce.md
      - Results: results/README.md
      - Benchmarks: benchmarks.md
  - API reference:
      - hsr: api/hsr.md
      - hsr.io: api/io.md
      - hsr.sim: api/sim.md
      - hsr.rl: api/rl.md
      - hsr.stats: api/stats.md
