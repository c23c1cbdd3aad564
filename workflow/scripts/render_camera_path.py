"""A camera path through the held-out views rendered by the hybrid in one process (IBR, issue 10): PNG frames, MP4."""

import logging
import time
from collections import Counter
from pathlib import Path

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import find_camera, load_cameras, save_cameras
from hybridscene.core.files import write_json
from hybridscene.core.image_io import write_preview
from hybridscene.core.stage import params_from_dict
from hybridscene.ibr.novel_view import IbrParams, IbrRenderer, camera_path, load_inputs, load_views
from hybridscene.ibr.novel_view import PathParams as Params

log = logging.getLogger(__name__)


def main(cameras: str, tiles: str, textured: str, texture: str, novel_cameras: str, frames: str, info: str,
         images: str, meshes: str, views: list, renderer: dict, params: Params, vd_texture: str | None = None) -> None:
    """Hybrid frames along :func:`camera_path` through ``views`` of ``novel_cameras`` -> ``<frames>/frame_NNNN.png``
    (sRGB), ``<frames>/path.mp4`` when imageio-ffmpeg is installed, ``<frames>/cameras.json`` and ``info`` (JSON:
    seconds per frame and step, the video or why there is none). Inputs as render_novel_view; ``renderer`` its
    config section."""
    import torch
    from hybridscene.core.threads import torch_device

    cams = load_cameras(novel_cameras)
    keys = [find_camera(cams, v, novel_cameras)[1] for v in views]
    path = camera_path(keys, params.frames_between)
    out = Path(frames)
    out.mkdir(parents=True, exist_ok=True)
    save_cameras(out / "cameras.json", path)
    inputs = load_inputs(cameras, images, meshes, tiles, textured, texture, vd_texture or None, views=[])
    seconds, pngs = [], []
    with torch.no_grad():
        r = IbrRenderer(inputs, params_from_dict(IbrParams, renderer or {}), torch_device())
        # The images and meshes of the input views the frames use, read once; of more than max_input_views, those
        # most frames use. With no more views than that, the search stops when every view is used (the toy scene:
        # at the first frame).
        frames_using: Counter = Counter()
        for cam in path:
            frames_using.update(r.views_used(cam))
            if len(frames_using) == len(r.names) <= r.p.max_input_views:
                break
        used = sorted(v for v, _ in frames_using.most_common(r.p.max_input_views))
        r.load(*load_views({c.name: c for c in inputs.cameras}, images, meshes, used,
                           vote=inputs.tiles.vote is not None))
        log.info("%d of %d input views read for the %d frames", len(used), len(r.names), len(path))
        for i, cam in enumerate(path):
            t0 = time.perf_counter()
            res = r.render(cam, ("hybrid",))["hybrid"]
            seconds.append(res["seconds"])
            pngs.append(out / f"{cam.name}.png")
            write_preview(pngs[-1], res["image"])
            log.info("frame %d/%d: %.2f s (%.2f s with writing)", i + 1, len(path), res["seconds"]["total"],
                     time.perf_counter() - t0)
    video = None
    try:
        import imageio_ffmpeg
        from hybridscene.core.image_io import read_photo

        if pngs:
            first = read_photo(pngs[0])
            h, w = first.shape[0] // 2 * 2, first.shape[1] // 2 * 2
            writer = imageio_ffmpeg.write_frames(str(out / "path.mp4"), (w, h), fps=params.fps, macro_block_size=2)
            writer.send(None)
            for p in pngs:
                writer.send(np.ascontiguousarray(read_photo(p)[:h, :w]))
            writer.close()
            video = str(out / "path.mp4")
    except ImportError:
        log.info("imageio-ffmpeg is not installed: PNG frames only")
    steps = sorted({k for s in seconds for k in s})
    # The first frame includes torch's and Dr.Jit's first calls: the mean leaves it out when there are others.
    timed = seconds[1:] or seconds
    write_json(info, {"frames": len(path), "video": video, "keys": list(views),
                      "mean_seconds": {k: float(np.mean([s.get(k, 0.0) for s in timed])) for k in steps},
                      "seconds": seconds})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("cameras", "tiles", "textured", "texture", "novel_cameras", "images", "meshes"),
                  outputs=("frames", "info"), extra=("views", "vd_texture", "renderer"))
