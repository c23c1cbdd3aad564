"""Neural rendering for training data (method Ch. 5, after Diolatzis et al. 2022, "Active Exploration for
Neural Global Illumination of Variable Scenes").

* :mod:`.variable_scene`: variable scenes (declared parameters, the normalized scene vector u in [0, 1]^P),
  built with the toy / dataset builder (:mod:`hybridscene.data`) and edited through ``mi.traverse``.
* :mod:`.aov`: the Python AOV (G-buffer) integrator and the path-traced targets of patches and frames.
* :mod:`.generator`: the per-pixel MLP generator and its loss (``2 L1 + (1 - SSIM)`` on ``log1p`` radiance).
* :mod:`.exploration`: active exploration (Markov chains over scene vector + patch position, replay buffer).
* :mod:`.worker`: the render worker process (restarted after a crash or a time-out, samples retried).
* :mod:`.training`: the resumable training loop of the generator.
* :mod:`.measure`: speed at matched error against Mitsuba (plain and OIDN), break-even time.
* :mod:`.budget`: budgeted training of a downstream intrinsic-decomposition network and active exploration
  squared.

Layer: above ``data``, ``render``, ``eval`` and ``materials`` (tests/test_layering.py). torch and Mitsuba are
imported inside the functions that use them.
"""
