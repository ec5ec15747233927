# The documentation site: guides, the API reference (from docstrings) and the results report.
#   python -m mkdocs build --strict     # into site/ (every warning fails the build)
#   python -m mkdocs serve              # live preview on http://127.0.0.1:8000
# It builds offline: no web fonts, no plugin that fetches at build time, no remote inventories.
site_name: sitcom-gym
site_description: Make any robot policy plan before it acts (SITCOM as Gymnasium and TorchRL tools).
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  font: false  # system fonts: nothing is fetched from Google Fonts
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle: {icon: material/brightness-7, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/brightness-4, name: Light mode}

nav:
  - Home: index.md
  - Guide:
      - Wrapping an env or a policy: guide/wrapping.md
      - Planners and rollout backends: guide/planning.md
      - The world model as a TorchRL env: guide/world_model.md
      - Rewards: guide/rewards.md
      - Training and reproduction: guide/training.md
      - Evaluation with sitcom-eval: guide/evaluation.md
      - Guarantees: guide/guarantees.md
  - API reference:
      - api/index.md
      - SITCOM wrapper: api/wrapper.md
      - Planning: api/planning.md
      - World model: api/world_model.md
      - Policies: api/policies.md
      - Environments: api/envs.md
      - Episode data: api/data.md
      - Evaluation: api/eval.md
  - Results: RESULTS.md
  - Changelog: CHANGELOG.md

# Pages that are built and linked to, but kept out of the navigation.
not_in_nav: |
  /history/
  /figures/
  /results/

# The griffe extension below is build code, not a page.
exclude_docs: |
  /api/*.py

# Broken links between pages and links to missing anchors fail the strict build.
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

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
      # GitHub's anchors, so links written for the repository's Markdown work on the site too.
      slugify: !!python/object/apply:pymdownx.slugs.slugify {kwds: {case: lower}}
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
          options:
            extensions:
              # envs/ and trainers/ install as sitcom_gym.envs and sitcom_gym.trainers (setup.cfg).
              - docs/api/griffe_conventions.py:ProjectConventions
            docstring_style: google
            docstring_options:
              warn_missing_types: false  # types live in the signatures
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
