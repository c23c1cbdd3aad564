"""Material estimation (method Ch. 4.4-4.5): the torch BRDF and the lighting of the rendering loss.

:mod:`.brdf_torch` is the project BRDF (docs/conventions.md, "Materials") in torch; :mod:`.sg_lighting`
shades it under spherical-Gaussian lights in closed form and under point lights placed for the loss.
"""
