"""Novel views by TM, ULR, PVM-H, PVM and the hybrid, with the time per frame broken down (IBR, issue 10)."""

import logging
import time

from hybridscene.core import stage
from hybridscene.core.cameras import find_camera, load_cameras
from hybridscene.core.files import write_json
from hybridscene.ibr.novel_view import METHODS, IbrRenderer, load_inputs, load_views, write_frame
from hybridscene.ibr.novel_view import IbrParams as Params

log = logging.getLogger(__name__)


def main(cameras: str, tiles: str, textured: str, texture: str, novel_cameras: str, info: str, images: str,
         meshes: str, folder: str, view: str, params: Params, vd_texture: str | None = None) -> None:
    """Render ``view`` of ``novel_cameras`` (metric frame) from the input views of ``cameras`` (``<images>/<v>.exr``
    linear, per-view meshes ``<meshes>/<v>.ply``, ``tiles``), the global mesh ``textured`` with ``texture`` and the
    view-dependent texture ``vd_texture`` (EXR; "" or None: all diffuse). Writes
    ``<folder>/<method>/<view>.{exr,png}`` for every method, ``<folder>/hybrid/<view>_mask.png`` and ``info``
    (JSON: seconds per step and method, after one untimed warm-up frame; shares of the hybrid's algorithms; hole
    pixels; the input views read). Only the images and meshes of the input views the frame uses are read."""
    import torch
    from hybridscene.core.threads import torch_device

    t0 = time.perf_counter()
    inputs = load_inputs(cameras, images, meshes, tiles, textured, texture, vd_texture or None, views=[])
    cam = find_camera(load_cameras(novel_cameras), view, novel_cameras)[1]
    load_s = time.perf_counter() - t0
    with torch.no_grad():
        r = IbrRenderer(inputs, params, torch_device())
        t0 = time.perf_counter()
        used = r.views_used(cam)
        t1 = time.perf_counter()
        r.load(*load_views({c.name: c for c in inputs.cameras}, images, meshes, used,
                           vote=inputs.tiles.vote is not None))
        plan_s, load_s = t1 - t0, load_s + time.perf_counter() - t1
        log.info("%s: %d of %d input views used (found in %.2f s); inputs read in %.1f s", view, len(used),
                 len(r.names), plan_s, load_s)
        r.render(cam)  # warm-up: first calls of torch kernels and Dr.Jit compilation
        out = r.render(cam)
    record = {"view": view, "load_seconds": load_s, "setup_seconds": r.setup_seconds, "plan_seconds": plan_s,
              "views_used": used, "methods": {}}
    for m in METHODS:
        write_frame(folder, m, view, out[m])
        rec = {"seconds": out[m]["seconds"], "holes": int(out[m]["hole"].sum())}
        if "share" in out[m]:
            rec["share"] = out[m]["share"]
        record["methods"][m] = rec
        log.info("%s %s: %.3f s per frame %s, %d holes", view, m, out[m]["seconds"]["total"],
                 {k: round(v, 3) for k, v in out[m]["seconds"].items() if k != "total"}, rec["holes"])
    log.info("hybrid shares %s", out["hybrid"]["share"])
    write_json(info, record)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("cameras", "tiles", "textured", "texture", "novel_cameras", "images", "meshes"),
                  outputs=("info", "folder"), extra=("view", "vd_texture"))
