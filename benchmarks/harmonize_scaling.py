"""How harmonization's time per view grows with the image resolution and with the number of views (issue 8).

Resolution: for ``--views`` views of a scene whose harmonize stages ran, the view's camera at 0.5x, 1x and 2x its
size (:meth:`~hybridscene.core.cameras.Camera.scaled`): the G-buffer of the textured mesh and the texture lookup
(``harmonize_view.reference_in_view``, wall seconds), then :func:`hybridscene.appearance.harmonize.harmonize_image` (the
reference texture of ``harmonize.passes`` 2, the back-projected spread of ``harmonize/variance.ply``, the view's
linear image resized to that size (``core.image_io.resize_linear``); CPU seconds of one thread, per step). A 2x
image made by upsampling is smoother than a photo of that size, which may flatter the graph cut. Number of views:
the per-view jobs do not depend on it; the whole-scene jobs (``variance_mesh``, ``rebake_normalized``,
``rebake_texture``, ``vd_texture``) loop over the views, and their Snakemake benchmark files give their seconds for
the scene's view count.

    .venv/bin/python benchmarks/harmonize_scaling.py [--scene toy] [--views 4]

Writes ``results/<scene>/report/benchmark_harmonize_scaling.{json,md}`` and ``benchmark_harmonize_scaling_jobs.md``.
"""

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(REPO / "benchmarks"))

from capture_sfm import write_table  # noqa: E402
from conftest import load_stage_module  # noqa: E402
from hybridscene.appearance.harmonize import HarmonizeParams, harmonize_image  # noqa: E402
from hybridscene.core.cameras import load_cameras  # noqa: E402
from hybridscene.core.image_io import read_rgb, read_texture, resize_linear  # noqa: E402
from hybridscene.core.mesh_io import read_ply  # noqa: E402
from hybridscene.core.threads import set_threads  # noqa: E402

harmonize_view = load_stage_module("harmonize_view")  # reference_in_view: what the stage renders per view
SCALES = (0.5, 1.0, 2.0)
SCENE_JOBS = ("variance_mesh", "rebake_normalized", "rebake_texture", "vd_texture")


def main(argv=None) -> None:
    from hybridscene.render.scene import mesh_scene

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="toy")
    ap.add_argument("--views", type=int, default=4)
    args = ap.parse_args(argv)
    set_threads(1)  # the rule's thread
    root = REPO / "results" / args.scene
    all_cams = load_cameras(root / "mvs/cameras.json")
    pick = np.linspace(0, len(all_cams) - 1, min(args.views, len(all_cams))).round().astype(int)
    cams = [all_cams[i] for i in pick]
    images = {c.name: read_rgb(root / "mvs/images" / f"{c.name}.exr", c) for c in cams}
    mesh = read_ply(root / "mesh/textured.ply")
    var = read_ply(root / "harmonize/variance.ply")
    std = np.stack([var.vertex_data[k] for k in ("std_r", "std_g", "std_b")], axis=1)
    tex = read_texture(root / "harmonize/normalized/texture.exr")
    scene = mesh_scene(mesh, uv=True)
    params = HarmonizeParams()
    rows = []
    for scale in SCALES:
        per = []
        for cam in cams:
            c = cam.scaled(1.0 / scale)
            t0 = time.perf_counter()
            rendered, valid, spread = harmonize_view.reference_in_view(scene, mesh, tex, std, c)
            render_s = time.perf_counter() - t0
            image = resize_linear(images[cam.name], c.width, c.height)
            _, _, info = harmonize_image(image, rendered[..., :3], valid, spread, params)
            per.append({"render_s": render_s, "cpu_s": info["cpu_seconds"], **info["seconds"]})
        mean = {k: float(np.mean([p[k] for p in per])) for k in per[0]}
        size = cams[0].scaled(1.0 / scale)
        mpx = size.width * size.height / 1e6
        rows.append({"scale": scale, "size": f"{size.width}x{size.height}", "render_s": mean["render_s"],
                     "harmonize_cpu_s": mean["cpu_s"], "diffuse_s": mean["diffuse"], "mask_s": mean["mask"],
                     "poisson_s": mean["poisson"], "harmonize_cpu_s_per_mpx": mean["cpu_s"] / mpx})
        print(rows[-1], flush=True)
    scene_jobs = []
    for job in SCENE_JOBS:
        tsv = root / "benchmarks" / f"{job}.tsv"
        if tsv.is_file():
            with tsv.open() as f:
                first = next(csv.DictReader(f, delimiter="\t"))
            scene_jobs.append({"job": job, "views": len(all_cams),
                               "wall_s": float(first["s"]), "cpu_s": float(first["cpu_time"])})
    report = root / "report"
    report.mkdir(parents=True, exist_ok=True)
    (report / "benchmark_harmonize_scaling.json").write_text(json.dumps(
        {"views": [c.name for c in cams], "by_resolution": rows, "scene_jobs": scene_jobs}, indent=1))
    md = report / "benchmark_harmonize_scaling.md"
    write_table(md, rows, list(rows[0]), f"harmonize_view by resolution ({len(cams)} views, mean; render: wall s, "
                "harmonization: CPU s of one thread)")
    if scene_jobs:
        write_table(report / "benchmark_harmonize_scaling_jobs.md", scene_jobs, list(scene_jobs[0]),
                    "The whole-scene harmonization jobs (Snakemake's benchmark files)")
    print(md.read_text())


if __name__ == "__main__":
    main()
