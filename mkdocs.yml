# Documentation site: `mkdocs build --strict` (what tests/test_docs.py runs; warnings are
# errors) or `mkdocs serve`. Dependencies: pip install ".[test]" (mkdocs, mkdocstrings).
site_name: fsms
site_description: Flexible-structure-mounted manipulator systems in Python
repo_name: fsms
docs_dir: docs
site_dir: site
strict: true

theme:
  name: readthedocs
  highlightjs: false          # no CDN: the site works offline
  navigation_depth: 3

nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - How-to guides:
      - Identify your rig from a CSV file: howto/identify-csv.md
      - Export to python-control: howto/python-control.md
      - Run on NI hardware: howto/ni-hardware.md
      - Run on a LabJack T4/T7: howto/daq-labjack.md
      - Run on a Measurement Computing device: howto/daq-mcc.md
      - Run on an Arduino (Firmata): howto/daq-firmata.md
      - "Your own firmware: the serial line protocol": howto/daq-serial.md
      - Real-time control (virtual rig, NI boards): realtime.md
  - Explanation:
      - The model and its assumptions: model.md
      - The paper and fsms: paper.md
      - Identification methods: identification.md
      - Convergence of the assumed modes: convergence.md
      - "Vibration control: matched vs mismatched": control.md
      - "Move and settle: slews, shaping, damping, settling maps": move.md
      - Design decisions: decisions.md
      - "Architecture: one line per module": architecture.md
  - Benchmarks: benchmarks.md
  - Signal names: signals.md
  - API reference: api.md

# per-benchmark pages are assembled into benchmarks.md by benchmarks/collect.py
not_in_nav: |
  bench-*.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - toc:
      permalink: true
  - admonition
  - tables

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            # several modules write a free paragraph after `Parameters`; numpydoc reads it
            # as more parameters. Rendered as text; not worth a build failure.
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            heading_level: 2
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            filters: ["!^_"]
