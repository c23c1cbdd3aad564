"""Variance mesh: per vertex of the textured global mesh, the spread of the linear colours of the views that see it."""

import logging
from pathlib import Path

import numpy as np
from hybridscene.appearance.harmonize import vertex_spread
from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.image_io import read_rgb
from hybridscene.core.mesh_io import Mesh, read_ply, write_ply
from hybridscene.geometry.texturing import TextureParams as Params
from hybridscene.geometry.texturing import check_mesh, gather_samples, vertex_points

log = logging.getLogger(__name__)


def main(textured: str, cameras: str, images: str, variance: str, params: Params) -> None:
    """Project every vertex of ``textured`` (PLY, metres; the global mesh split at uv seams) into the views of
    ``cameras`` that see it (texture baking's visibility: the view's G-buffer depth test, facing, edges; the
    ``max_samples`` of highest weight kept) and sample ``<images>/<view>.exr`` (linear R, G, B).

    Writes ``variance`` (PLY): the mesh (vertices in the same order, faces, normals, uv) with float vertex
    properties ``mean_r mean_g mean_b`` (mean linear colour), ``std_r std_g std_b`` (per-channel standard
    deviation over the views, linear) and ``count`` (views kept); 0 for vertices no view sees."""
    mesh = read_ply(textured)
    check_mesh(mesh, textured)
    cams = load_cameras(cameras)
    by_name = {c.name: c for c in cams}
    folder = Path(images)
    points = vertex_points(mesh)
    samples = gather_samples(mesh, points, cams, lambda n: (read_rgb(folder / f"{n}.exr", by_name[n]), None), params)
    mean, std, count = vertex_spread(samples.buffer.colour, samples.buffer.weight)
    mean, std, count = samples.to_atlas(mean)[0], samples.to_atlas(std)[0], samples.to_atlas(count)[0]
    seen = count > 0
    log.info("%d vertices, %d seen by a view (%.1f%%), mean %.1f views; std (largest channel) median %.4f, "
             "90th percentile %.4f", len(mesh.vertices), int(seen.sum()), 100.0 * seen.mean(),
             float(count[seen].mean()) if seen.any() else 0.0,
             float(np.median(std[seen].max(-1))) if seen.any() else 0.0,
             float(np.quantile(std[seen].max(-1), 0.9)) if seen.any() else 0.0)
    data = {f"mean_{c}": mean[:, i] for i, c in enumerate("rgb")}
    data.update({f"std_{c}": std[:, i] for i, c in enumerate("rgb")})
    data["count"] = count.astype(np.float32)
    write_ply(variance, Mesh(mesh.vertices, mesh.faces, mesh.normals, uv=mesh.uv, vertex_data=data))


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("textured", "cameras", "images"), outputs=("variance",))
