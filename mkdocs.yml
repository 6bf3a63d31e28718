# The documentation site: the guide in docs/ plus an API reference generated from the
# docstrings (mkdocstrings). Built with warnings as errors by scripts/docs.sh and .ci/run:
#   .venv/bin/mkdocs build --strict --site-dir site
site_name: rlcore
site_description: >-
  Reinforcement learning from exact MDP solvers to deep Q-learning, policy search and
  bandits, with exact diagnostics.
docs_dir: docs
site_dir: site
strict: true
# The figures script is a tool for writing the guide, not a page of it.
exclude_docs: |
  make_bandit_figures.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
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

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - autorefs:
      link_titles: external
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          # Static analysis of the working tree's source (Griffe): rlcore is never imported,
          # so the build runs no rlcore code and rlcore.deep needs no torch; with inspection
          # off, a module Griffe could not read fails the build instead of being imported.
          paths: [.]
          options:
            allow_inspection: false
            extensions:
              # Bare doctests into code fences, #: comments into attribute docstrings,
              # Sphinx roles (:func:`x`, :class:`x`) into code that links where it can.
              - !relative $config_dir/scripts/griffe_docstrings.py
            # Docstrings are Google style ("Args:", "Returns:", "Raises:").
            docstring_style: google
            docstring_options:
              ignore_init_summary: true
              trim_doctest_flags: true
              warn_unknown_params: false
              warn_missing_types: false
            docstring_section_style: table
            merge_init_into_class: true
            # Every name of a package's __all__ is shown, documented or not.
            show_if_no_docstring: true
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_submodules: false
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            summary:
              attributes: true
              classes: true
              functions: true
              modules: false
            members_order: source
            # A module shows its __all__; a class its names without a leading underscore
            # (and special methods it defines, such as __call__).
            filters: public
            heading_level: 1

nav:
  - Home: index.md
  - Guide:
      - MDPs and exact solutions: mdp.md
      - Environments: envs.md
      - Tabular learning: tabular.md
      - The hallway (13.2.8): hallway.md
      - Model-based learning: model_based.md
      - Deep Q-learning: deep.md
      - Catastrophic forgetting: forgetting.md
      - Policy search: policy_search.md
      - Bandits: bandits.md
      - "Concept 62: the horizon": bandits-concept-62.md
      - "Concept 63: bad luck and good luck": bandits-concept-63.md
      - Experiments and reports: experiments.md
      - Saved files: saving.md
      - Developer guide: developer.md
  - API reference:
      - Overview: api/index.md
      - rlcore: api/rlcore.md
      - rlcore.mdp: api/mdp.md
      - rlcore.envs: api/envs.md
      - rlcore.tabular: api/tabular.md
      - rlcore.model_based: api/model_based.md
      - rlcore.deep: api/deep.md
      - rlcore.policy_search: api/policy_search.md
      - rlcore.bandits: api/bandits.md
      - rlcore.evaluation: api/evaluation.md
      - rlcore.experiments: api/experiments.md
      - The bottom floor:
          - rlcore.schedules: api/schedules.md
          - rlcore.exploration: api/exploration.md
          - rlcore.budget: api/budget.md
          - rlcore.validation: api/validation.md
          - rlcore.configuration: api/configuration.md
          - rlcore.saving: api/saving.md
          - rlcore.seeding: api/seeding.md
