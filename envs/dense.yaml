# Dense geometry and texturing: depth estimation (torch), fusion (pycolmap), meshing (pymeshlab),
# UV unwrapping (xatlas), ray casting (mitsuba), graph cuts (PyMaxflow: harmonization). Used with `snakemake --software-deployment-method conda`;
# versions agree with pyproject.toml (tests/test_envs.py). The project package is installed from the checkout.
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
      - torch==2.13.0
      - pycolmap>=4.0,<5
      - pymeshlab>=2023.12
      - xatlas>=0.0.9
      - PyMaxflow>=1.3
      - mitsuba>=3.6,<4
      - openimageio>=3.0
      - plyfile>=1.0
      - matplotlib>=3.7
      - tqdm>=4.60
      - flip-evaluator>=1.6
      - imageio-ffmpeg>=0.5
      - -e ..
