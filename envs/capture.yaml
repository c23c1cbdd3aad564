# Capture stages (toy scene generation and Mitsuba rendering, photo import, decoding).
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
      - mitsuba>=3.6,<4
      - openimageio>=3.0
      - pyoidn>=2.0
      - plyfile>=1.0
      - tqdm>=4.60
      - flip-evaluator>=1.6
      - imageio-ffmpeg>=0.5
      - -e ..
