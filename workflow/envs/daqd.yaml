# Software of every rule: the daqd package and its pinned dependencies (pyproject.toml).
# Used only with `snakemake --sdm conda`; the default is the active venv (pip install -e .).
# pip runs from this file's directory, hence the path to the repository root.
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - pip
  - pip:
      - -e ../..
