"""Held-out evaluation of a textured mesh: render by G-buffer uv lookup, PSNR against the captured images and
against the true radiance."""

import logging
from pathlib import Path

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import write_json
from hybridscene.core.image_io import read_ground_truth, read_rgb, read_texture, write_preview
from hybridscene.core.mesh_io import read_ply
from hybridscene.data.scenes import read_views
from hybridscene.eval.image_metrics import RGBGainFit, heldout_view_scores, mean_scores, psnr, render_textured
from hybridscene.eval.image_metrics import EvaluateTextureParams as Params

log = logging.getLogger(__name__)


def main(textured: str, texture: str, cameras: str, views: str, images: str, report: str, previews: str,
         params: Params, truth: str = "") -> None:
    """Render ``textured`` (PLY with s t) with ``texture`` (EXR R, G, B linear) at each held-out view of
    ``views`` (cameras from ``cameras``, true frame) and compare with ``<images>/<view>.exr`` (linear RGB).

    ``report`` (JSON): per view and mean PSNR (dB, linear RGB clipped to [0, 1], over the pixels the mesh covers)
    raw and after a per-view least-squares RGB gain (exposure / white balance of the capture), the gain, the
    coverage fraction and ``observed`` (fraction of the covered pixels whose texels a train view saw, from the
    texture's ``seen`` channel when it has one). ``psnr_scene``: ``psnr`` after one RGB gain for the scene fitted
    against all held-out photos together (``photo_scene_gain``): what the texture's overall level costs, as opposed
    to each photo's own exposure. With ``truth`` (folder of the synthetic scene's ``capture/gt/<view>.exr``) also
    ``psnr_true``: against the true radiance (before the capture's exposure and white balance) after one RGB gain
    for the whole scene, fitted over all held-out views together. A held-out photo has its own exposure and white
    balance, which no texture can know: ``psnr`` pays for it, ``psnr_gain`` removes it per view, ``psnr_true``
    measures the texture's own colours. Also ``psnr_oracle``: the true radiance itself, after one RGB gain for the
    scene, against the photo over the same pixels: what a perfect renderer that does not know each held-out photo's
    exposure scores (the ceiling of ``psnr``). The same over the covered pixels whose true specular albedo is 0
    (``psnr_diffuse``, ``psnr_gain_diffuse``, ``psnr_scene_diffuse``, ``psnr_oracle_diffuse``: what a diffuse
    texture can render; ``glossy_fraction`` of the covered pixels are not). ``previews`` (folder): ``<view>.png``
    sRGB, rendered | captured | |diff|.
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
    per_view, scene_fit, oracle_fit, photo_fit = {}, RGBGainFit(), RGBGainFit(), RGBGainFit()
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
        photo_fit.add(rendered, img, mask)
        if truth:
            true = read_ground_truth(Path(truth) / f"{name}.exr", cam).radiance
            scene_fit.add(rendered, true, mask)
            oracle_fit.add(true, img, mask)
    photo_gain = photo_fit.gain().astype(np.float32)
    scene_gain, oracle_gain = (scene_fit.gain(), oracle_fit.gain().astype(np.float32)) if truth else (None, None)
    # A second pass renders each view again: one view in memory at a time whatever the number of views.
    for n in heldout:
        rendered, mask = render_textured(scene, cams[n], tex)
        img, rendered = read_rgb(Path(images) / f"{n}.exr", cams[n]), rendered[..., :3]
        per_view[n]["psnr_scene"] = psnr(rendered * photo_gain, img, mask)
        if truth:
            gt = read_ground_truth(Path(truth) / f"{n}.exr", cams[n])
            oracle = gt.radiance * oracle_gain
            # The pixels a diffuse texture can render: true specular albedo 0.
            diffuse = mask & np.all(gt.specular <= 0, axis=-1)
            per_view[n].update(
                psnr_true=psnr(rendered * scene_gain.astype(np.float32), gt.radiance, mask),
                psnr_oracle=psnr(oracle, img, mask),
                psnr_diffuse=psnr(rendered, img, diffuse),
                psnr_gain_diffuse=psnr(rendered * np.float32(per_view[n]["gain"]), img, diffuse),
                psnr_scene_diffuse=psnr(rendered * photo_gain, img, diffuse),
                psnr_oracle_diffuse=psnr(oracle, img, diffuse),
                glossy_fraction=float(1.0 - diffuse.sum() / max(mask.sum(), 1)))
    if truth and per_view:
        log.info("against the true radiance, one RGB gain %s for the scene: mean PSNR %.2f dB; the true radiance "
                 "against the photos (one gain for the scene): %.2f dB", np.round(scene_gain, 3).tolist(),
                 np.mean([v["psnr_true"] for v in per_view.values()]),
                 np.mean([v["psnr_oracle"] for v in per_view.values()]))
    if per_view:
        log.info("one RGB gain %s for the scene against the held-out photos: mean PSNR %.2f dB",
                 np.round(photo_gain, 3).tolist(), np.mean([v["psnr_scene"] for v in per_view.values()]))
    summary = mean_scores(per_view, keys=("psnr", "psnr_gain", "psnr_scene", "psnr_true", "psnr_oracle",
                                          "psnr_diffuse", "psnr_gain_diffuse", "psnr_scene_diffuse",
                                          "psnr_oracle_diffuse", "glossy_fraction", "coverage", "observed"))
    if not per_view:
        log.info("no held-out views in %s: empty report", views)
    write_json(report, {"heldout": heldout, "mean": summary, "views": per_view,
                        "scene_gain": None if scene_gain is None or not per_view else scene_gain.tolist(),
                        "photo_scene_gain": photo_gain.tolist() if per_view else None,
                        "texture": str(texture), "mesh": str(textured)})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("textured", "texture", "cameras", "views", "images"),
                  outputs=("report", "previews"), extra=("truth",))
