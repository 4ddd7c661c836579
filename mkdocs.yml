# The documentation site: `mkdocs build --strict` (docs/README.md says how it is made and checked).
site_name: reskill_rl
site_description: Residual Skill Policies (ReSkill, Rana et al., CoRL 2022) on TorchRL and MuJoCo
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:        # docs/benchmarks.md includes benchmarks/README.md
      base_path: [.]
      check_paths: true

# Every link, anchor and image in a page must resolve: a broken one fails the strict build.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

exclude_docs: |
  README.md
  /griffe_sphinx_roles.py
  /tutorials/README.md

not_in_nav: |
  /generated/tutorials/mg_execution_times.md

plugins:
  - search
  - gallery:
      examples_dirs: docs/tutorials
      gallery_dirs: docs/generated/tutorials
      filename_pattern: "/tutorial_"
      within_subsection_order: FileNameSortKey
      abort_on_example_error: true
      run_stale_examples: true
      download_all_examples: false
      show_memory: false
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/griffe_sphinx_roles.py:SphinxRoles
            docstring_style: google
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true

nav:
  - Home: index.md
  - Getting started:
      - Install: install.md
      - Quickstart: quickstart.md
  - Tutorials: generated/tutorials
  - The method:
      - Tasks: tasks.md
      - Demonstrations: demonstrations.md
      - Skill models: skills.md
      - Skills on any env: skills_anywhere.md
      - The agent: agent.md
  - Studies:
      - Baselines: baselines.md
      - Exploration: exploration.md
      - Franka Kitchen: kitchen.md
  - Running it:
      - Reliability: reliability.md
      - Benchmarks: benchmarks.md
      - Scaling with Ray: scaling.md
      - Deploying a policy: deploy.md
      - Design: design.md
      - What the reference does differently: reference_differences.md
  - API reference:
      - api/index.md
      - Environments: api/envs.md
      - Controllers: api/controllers.md
      - Data: api/data.md
      - Modules: api/modules.md
      - Objectives: api/objectives.md
      - Agent: api/agent.md
      - Training: api/training.md
      - Recipes: api/recipes.md
      - Analysis: api/analysis.md
      - Bench: api/bench.md
      - Deploy: api/deploy.md
      - Package: api/package.md
