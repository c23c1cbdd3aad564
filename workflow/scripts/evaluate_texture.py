"""Held-out evaluation of a textured mesh: render by G-buffer uv lookup, PSNR against the captured images."""

import logging
from pathlib import Path

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import write_json
from hybridscene.core.image_io import read_rgb, read_texture, write_preview
from hybridscene.core.mesh_io import read_ply
from hybridscene.data.scenes import read_views
from hybridscene.eval.image_metrics import heldout_view_scores, mean_scores, render_textured
from hybridscene.eval.image_metrics import EvaluateTextureParams as Params

log = logging.getLogger(__name__)


def main(textured: str, texture: str, cameras: str, views: str, images: str, report: str, previews: str,
         params: Params) -> None:
    """Render ``textured`` (PLY with s t) with ``texture`` (EXR R, G, B linear) at each held-out view of
    ``views`` (cameras from ``cameras``, true frame) and compare with ``<images>/<view>.exr`` (linear RGB).

    ``report`` (JSON): per view and mean PSNR (dB, linear RGB clipped to [0, 1], over the pixels the mesh
    covers) raw and after a per-view least-squares RGB gain (exposure / white balance of the capture), the
    gain, the coverage fraction and ``observed`` (fraction of the covered pixels whose texels a train view
    saw, from the texture's ``seen`` channel when it has one). ``previews`` (folder): ``<view>.png`` sRGB,
    rendered | captured | |diff|.
    """
    from hybridscene.render.scene import mesh_scene

    mesh = read_ply(textured)
    if mesh.uv is None or mesh.faces is None or len(mesh.faces) == 0:
        raise PipelineError("textured mesh needs faces and s t texture coordinates", textured)
    # The bake's `seen` channel (1 = observed, 0 = filled), when present, tells how much of a view is observed.
    baked = read_texture(texture)
    has_seen = baked.seen is not None
    tex = baked.channels()
    cams = {c.name: c for c in load_cameras(cameras)}
    heldout = read_views(views)["heldout"]
    missing = [v for v in heldout if v not in cams]
    if missing:
        raise PipelineError(f"held-out views without a camera: {missing}", cameras)
    scene = mesh_scene(mesh, uv=True)
    Path(previews).mkdir(parents=True, exist_ok=True)
    per_view = {}
    for name in heldout:
        cam = cams[name]
        path = Path(images) / f"{name}.exr"
        img = read_rgb(path, cam)
        rendered, mask = render_textured(scene, cam, tex)
        rendered, observed = rendered[..., :3], (rendered[..., 3] if has_seen else None)
        per_view[name], comp = heldout_view_scores(rendered, img, mask, observed)
        log.info("%s: PSNR %.2f dB raw, %.2f dB with gain %s, coverage %.3f", name, per_view[name]["psnr"],
                 per_view[name]["psnr_gain"], np.round(per_view[name]["gain"], 3).tolist(),
                 per_view[name]["coverage"])
        diff = np.abs(np.clip(comp, 0, 1) - np.clip(img, 0, 1)) * params.diff_gain * mask[..., None]
        write_preview(Path(previews) / f"{name}.png", np.concatenate([rendered, img, diff], axis=1))
    summary = mean_scores(per_view)
    if not per_view:
        log.info("no held-out views in %s: empty report", views)
    write_json(report, {"heldout": heldout, "mean": summary, "views": per_view,
                        "texture": str(texture), "mesh": str(textured)})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("textured", "texture", "cameras", "views", "images"),
                  outputs=("report", "previews"))
