# Structure from motion (pycolmap on CPU) and its evaluation.
# Used with `snakemake --software-deployment-method conda`; versions agree with pyproject.toml
# (tests/test_envs.py). The project package itself is installed from the checkout (path relative to this file).
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - numpy>=1.26
      - scipy>=1.11
      - pyyaml>=6.0
      - jsonschema>=4.0
      - pycolmap>=4.0,<5
      - openimageio>=3.0
      - plyfile>=1.0
      - matplotlib>=3.7
      - tqdm>=4.60
      - -e ..
