"""Merge the per-view material maps into the material atlas of the scene's mesh (per texel, the median)."""

import logging
from pathlib import Path

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.image_io import (
    exr_size,
    read_material_view,
    write_atlas,
    write_grey_preview,
    write_preview,
)
from hybridscene.core.mesh_io import read_ply, write_ply
from hybridscene.geometry.material_merge import MergeParams as Params
from hybridscene.geometry.material_merge import merge_material_views

log = logging.getLogger(__name__)


def atlas_size(reference: str, params: Params) -> tuple[int, int]:
    """(width, height) of the ``reference`` EXR, else ``resolution`` squared."""
    if not reference:
        log.info("no reference atlas: a %dx%d atlas (resolution)", params.resolution, params.resolution)
        return params.resolution, params.resolution
    w, h = exr_size(reference)
    log.info("atlas size %dx%d from %s", w, h, reference)
    return w, h


def main(mesh: str, cameras: str, maps: str, atlas: str, merged_mesh: str, previews: str, params: Params,
         reference: str = "") -> None:
    """Merge ``<maps>/<view>.exr`` (MaterialView: diffuse.R/G/B, specular.R/G/B, roughness.Y, valid; linear,
    the size of each camera in ``cameras``, metric frame; every camera of the file is merged) over ``mesh``
    (PLY with s t, metres) into an atlas the size of ``reference`` (any EXR; empty: ``resolution`` squared).

    Writes ``atlas`` (EXR: diffuse.R/G/B, specular.R/G/B, roughness.Y, the per-texel median over the views
    that saw the texel, filled from the nearest seen texel elsewhere; ``coverage``: views that saw the texel,
    0 = filled), ``merged_mesh`` (the mesh the atlas belongs to) and ``<previews>/{diffuse,specular}.png``
    (sRGB), ``{roughness,coverage}.png`` (grey: roughness 0-1, coverage 0 to its maximum).
    """
    m = read_ply(mesh)
    cams = load_cameras(cameras)
    if not cams:
        raise PipelineError("no views", cameras)
    folder = Path(maps)
    for cam in cams:
        if not (folder / f"{cam.name}.exr").is_file():
            raise PipelineError(f"material maps of view {cam.name} not found", folder / f"{cam.name}.exr")
    size = atlas_size(reference, params)
    log.info("merging the material maps of %d views of %s over %s (%s geometry: %d vertices, %d faces)", len(cams),
             cameras, mesh, params.geometry, len(m.vertices), len(m.faces) if m.faces is not None else 0)
    by_name = {c.name: c for c in cams}
    result = merge_material_views(m, cams, lambda n: read_material_view(folder / f"{n}.exr", by_name[n]), size,
                                  params, path=mesh)
    out = result.atlas
    write_atlas(atlas, out)
    write_ply(merged_mesh, m)
    folder_previews = Path(previews)
    folder_previews.mkdir(parents=True, exist_ok=True)
    write_preview(folder_previews / "diffuse.png", out.diffuse)
    write_preview(folder_previews / "specular.png", out.specular)
    write_grey_preview(folder_previews / "roughness.png", out.roughness)
    write_grey_preview(folder_previews / "coverage.png", out.coverage, max(int(np.max(out.coverage)), 1))


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("mesh", "cameras", "maps", "reference"),
                  outputs=("atlas", "merged_mesh", "previews"))
