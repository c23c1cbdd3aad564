"""Accuracy against time of PVM and the hybrid, one parameter at a time (IBR, issue 10): report/ibr_sweep.*"""

import logging
from pathlib import Path

from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import atomic_path, read_yaml, write_json
from hybridscene.core.image_io import read_ground_truth, read_rgb
from hybridscene.core.params import from_mapping
from hybridscene.data.scenes import read_views
from hybridscene.eval.ibr_metrics import EvaluateIbrParams, frame_scores, heldout_regions, sweep_plot, sweep_rows
from hybridscene.eval.ibr_metrics import sweep_table
from hybridscene.ibr.novel_view import IbrParams, IbrRenderer, load_inputs
from hybridscene.ibr.sweep import AFFECTS, run_sweep, swept_parameters
from hybridscene.ibr.sweep import SweepIbrParams as Params

log = logging.getLogger(__name__)


def _section(value, cls, where):
    """A config section given as a dict (Snakemake) or a YAML file (command line) -> ``cls``."""
    return from_mapping(cls, read_yaml(value) if isinstance(value, (str, Path)) and value else (value or {}), where)


def main(cameras: str, tiles: str, textured: str, texture: str, true_cameras: str, views_json: str, report: str,
         table: str, plot: str, images: str, meshes: str, photos: str, truth: str, renderer, evaluation,
         params: Params, vd_texture: str = "") -> None:
    """Render the first ``params.views`` held-out views of ``views_json`` (capture/views.json) at ``true_cameras``
    from the inputs of render_novel_view (``cameras`` metric, ``<images>/<v>.exr``, ``<meshes>/<v>.ply``, ``tiles``,
    ``textured`` with ``texture``, ``vd_texture`` or "") with every setting of the sweep (``renderer``:
    render_novel_view's section, the base; loaded once, re-rendered per setting); score each frame against
    ``<photos>/<view>.exr`` over the true surface of ``<truth>/<view>.exr`` (``evaluation``: evaluate_ibr's
    section, for the regions). Writes
    ``report`` (JSON: every setting, per view and mean), ``table`` (Markdown) and ``plot`` (PNG)."""
    import torch
    from hybridscene.core.threads import torch_device
    from hybridscene.render.gbuffer import render_depth

    base = _section(renderer, IbrParams, "render_novel_view")
    ev = _section(evaluation, EvaluateIbrParams, "evaluate_ibr")
    heldout = read_views(views_json)["heldout"]
    if not heldout:
        raise PipelineError("no held-out views to sweep over", views_json)
    names = heldout[:params.views]
    cams = {c.name: c for c in load_cameras(true_cameras)}
    missing = [v for v in names if v not in cams]
    if missing:
        raise PipelineError(f"held-out views without a camera: {missing}", true_cameras)
    if len(names) < params.views:
        log.info("sweep_ibr.views = %d, the scene has %d held-out views: all of them", params.views, len(names))
    inputs = load_inputs(cameras, images, meshes, tiles, textured, texture, vd_texture or None)
    with torch.no_grad():
        r = IbrRenderer(inputs, base, torch_device())
    scored = {}
    for v in names:
        mask, reg = heldout_regions(read_ground_truth(Path(truth) / f"{v}.exr", cams[v]),
                                    render_depth(r.scene, cams[v]), ev)
        scored[v] = (read_rgb(Path(photos) / f"{v}.exr", cams[v]), mask, reg)
    swept = swept_parameters(params)
    log.info("sweep over %s at views %s, inputs %s, setup %.1f s", swept, names, params.inputs,
             r.setup_seconds)

    def score(view, frame):
        photo, mask, reg = scored[view]
        return frame_scores(frame, photo, mask, reg)

    records = run_sweep(r, [cams[v] for v in names], base, params, score)
    defaults = {k: getattr(base, k) for k in swept}
    affects = {k: list(AFFECTS[k]) for k in swept}
    rows = sweep_rows(records, defaults, affects)
    write_json(report, {"inputs": params.inputs, "views": names, "defaults": defaults, "affects": affects,
                        "values": {k: params.values[k] for k in swept}, "settings": records, "rows": rows,
                        "device": str(r.dev), "setup_seconds": r.setup_seconds})
    with atomic_path(table) as tmp:
        tmp.write_text(sweep_table(rows, params.inputs, names))
    with atomic_path(plot) as tmp:
        sweep_plot(rows, tmp)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("cameras", "tiles", "textured", "texture", "true_cameras", "views_json",
                                        "images", "meshes", "photos", "truth"),
                  outputs=("report", "table", "plot"), extra=("vd_texture", "renderer", "evaluation"))
