site_name: hypo-bench
site_description: A benchmark harness for RL from few, imperfect demonstrations in sparse-reward control
docs_dir: docs
theme:
  name: readthedocs
# results/ is part of the site: docs pages link to ../results/<folder>/ as the repository does.
hooks:
  - .ci/mkdocs_hooks.py
# With --strict every warning fails the build: a link to a page, file or anchor that does not exist
# (inside docs/ or under results/) included.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  not_found: warn
nav:
  - Home: index.md
  - Running: running.md
  - Configuration: configuration.md
  - Reproducibility: reproducibility.md
  - Results: results.md
  - Speed: speed.md
  - Reliability: reliability.md
  - Domains:
      - MuJoCo: mujoco.md
      - Football: football.md
      - Multi-agent football: multiagent.md
      - UAV: uav.md
      - Driving: driving.md
  - HYPO: hypo.md
  - Demo study: demo-study.md
  - Adding an algorithm: adding-an-algorithm.md
  - Adding a domain: adding-a-domain.md
