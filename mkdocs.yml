site_name: gearlib
site_description: Acausal, Modelica-style drivetrain modelling in Python on CasADi
repo_name: gearlib
docs_dir: docs
# `mkdocs build --strict` (.ci/run): a broken link, a missing page or a docstring warning fails
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle: {icon: material/brightness-7, name: dark mode}
    - scheme: slate
      toggle: {icon: material/brightness-4, name: light mode}
hooks:
  # lays gearlib out as installed (components/ -> gearlib/components, systems/ ->
  # gearlib/systems) in build/api-src, where mkdocstrings reads it
  - docs/hooks/package_tree.py
exclude_docs: |
  hooks/
  *.py
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [build/api-src]
          options:
            extensions:
              # Sphinx roles (:class:`...`) of the docstrings as links or code
              - docs/hooks/griffe_roles.py:SphinxRoles
            docstring_style: google
            docstring_section_style: list
            show_root_heading: true
            show_root_full_path: false
            show_source: false
            show_bases: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            show_signature: true
            separate_signature: true
            show_signature_annotations: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            docstring_options:
              warn_unknown_params: false
              # component parameters carry their units in the description, not a type
              warn_missing_types: false
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - Compose a drivetrain: tutorials/compose.md
      - Write a component: tutorials/writing-a-component.md
      - Sensitivities: tutorials/sensitivities.md
      - Optimise a shift: tutorials/optimise.md
      - Calibrate: tutorials/calibrate.md
      - Sweeps and Monte Carlo: tutorials/sweeps.md
  - Component reference:
      - reference/components/index.md
      - rotational: reference/components/rotational.md
      - sources: reference/components/sources.md
      - friction: reference/components/friction.md
      - lossy_gear: reference/components/lossy_gear.md
      - backlash: reference/components/backlash.md
      - translational: reference/components/translational.md
      - thermal: reference/components/thermal.md
      - electrical: reference/components/electrical.md
      - actuators: reference/components/actuators.md
      - loads: reference/components/loads.md
      - blocks: reference/components/blocks.md
      - math_blocks: reference/components/math_blocks.md
      - tables: reference/components/tables.md
  - API reference:
      - Models and components: reference/api/model.md
      - Simulation: reference/api/simulation.md
      - Results: reference/api/results.md
      - Sensitivities: reference/api/sensitivity.md
      - Optimisation: reference/api/optimise.md
      - Sweeps: reference/api/sweeps.md
      - Errors: reference/api/errors.md
      - Units: reference/api/units.md
  - Derivatives and optimisation: optimisation.md
  - Sweeps at scale: sweeps.md
  - What gearlib checks: checks.md
  - Performance: performance.md
  - Chariot validation:
      - Validation report: validation.md
      - Parameters: chariot_parameters.md
      - PID gains: pid_gains.md
  - Developer notes:
      - dev/index.md
      - Sensitivities: dev/sensitivities.md
      - Fuzzing sessions: dev/fuzzing.md
      - Calibration runs: dev/calibration.md
      - Benchmark notes: dev/performance.md
