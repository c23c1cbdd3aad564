"""What the chosen settings cost against the full setting, for one edit (issue 12, part 2).

At the edit's first view, scaled by ``compare_scale``: the chosen settings (hybridscene.render.simulate, pilot
renders and OIDN included in their time; kernel compilation and OIDN's start are timed apart, once per
process), the full setting (deep paths with Russian roulette, ``full_spp``, no denoiser) and the
reference (the same at ``reference_spp``, another seed). Writes ``table`` (JSON: settings, seconds, PSNR of the
display images against the reference, speed-up, PSNR loss, the goal) and ``images`` (EXR of the three renders).
"""

import copy
import logging
import time

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.files import write_json
from hybridscene.core.image_io import read_atlas, write_exr
from hybridscene.core.mesh_io import read_ply
from hybridscene.data.toy_scene import description_lights as lights_of
from hybridscene.render.simulate import RerenderParams as Params

log = logging.getLogger(__name__)


def main(mesh: str, atlas: str, cameras: str, edit: str, table: str, images: str, description: str | None,
         params: Params) -> None:
    """Render chosen / full / reference of ``edit``'s first view and compare them."""
    from hybridscene.eval.image_metrics import psnr
    from hybridscene.render.edits import edit_cameras, load_edit
    from hybridscene.render.simulate import (
        Settings,
        display,
        full_integrator,
        pilot_settings,
        prepare_edit,
        render_raw,
        render_view,
    )

    e = load_edit(edit)
    cams = edit_cameras(e, load_cameras(cameras))
    cam = cams[0]
    w, h = max(1, round(cam.width * params.compare_scale)), max(1, round(cam.height * params.compare_scale))
    K = cam.K.copy()
    K[0] *= w / cam.width
    K[1] *= h / cam.height
    cam = type(cam)(cam.name, w, h, K, cam.R, cam.t)
    prep = prepare_edit(read_ply(mesh), read_atlas(atlas).as_dict(), e, lights_of(description), cams, params)
    # Once per process, not per view (a job renders one view, a batch or a path renders many): a kernel is compiled
    # for each sampler, sample count and image size (about 1 CPU s each, measured) and OIDN starts (its first call
    # took 5 to 16 s on this machine, then 0.5 s). So each setting runs twice, the first time untimed: its set-up
    # is the first run's time less the second's.
    t0 = time.perf_counter()
    chosen = pilot_settings(prep.scene, cam, copy.deepcopy(prep.settings), params, prep.facts, e.exposure_ev)
    render_view(prep.scene, cam, chosen, params.seed + 7, params.denoise_quality)
    first_chosen = time.perf_counter() - t0
    full = Settings(full_integrator(params), params.full_spp, False, sampler=params.full_sampler)
    t0 = time.perf_counter()
    render_view(prep.scene, cam, full, params.seed + 7, params.denoise_quality)
    first_full = time.perf_counter() - t0
    chosen = pilot_settings(prep.scene, cam, prep.settings, params, prep.facts, e.exposure_ev)
    img_c, sec_c = render_view(prep.scene, cam, chosen, params.seed, params.denoise_quality)
    img_f, sec_f = render_view(prep.scene, cam, full, params.seed, params.denoise_quality)
    setup_chosen, setup_full = max(first_chosen - sec_c["total"], 0.0), max(first_full - sec_f["total"], 0.0)
    t0 = time.perf_counter()
    ref = render_raw(prep.scene, cam, full_integrator(params), params.reference_spp, params.seed + 1_000_003,
                     params.full_sampler)
    t_ref = time.perf_counter() - t0
    d_ref = display(ref, e.exposure_ev)
    p_c, p_f = psnr(display(img_c, e.exposure_ev), d_ref), psnr(display(img_f, e.exposure_ev), d_ref)
    # The speed-up on process CPU seconds (all threads): wall seconds on a shared machine measure the other jobs.
    speed = sec_f["cpu"] / max(sec_c["cpu"], 1e-9)
    row = {"edit": e.path.stem, "view": cam.name, "width": w, "height": h,
           "chosen": {**chosen.summary(), "seconds": sec_c, "psnr_db": p_c},
           "full": {"integrator": full.integrator, "spp": full.spp, "sampler": full.sampler, "denoise": False,
                    "seconds": sec_f, "psnr_db": p_f},
           "reference": {"integrator": full.integrator, "spp": params.reference_spp, "sampler": full.sampler,
                         "seconds": t_ref},
           "setup_seconds": {"chosen": setup_chosen, "full": setup_full,
                             "note": "once per process (kernel compilation, OIDN start: each setting's first run "
                                     "less its second, timed run), not in the per-view times"},
           "speedup": speed, "speedup_wall": sec_f["total"] / max(sec_c["total"], 1e-9),
           "speedup_with_setup": (sec_f["total"] + setup_full) / max(sec_c["total"] + setup_chosen, 1e-9),
           "psnr_loss_db": p_f - p_c,
           "goal": {"speedup_min": 3.0, "psnr_loss_max_db": 1.0, "met": bool(speed >= 3.0 and p_f - p_c <= 1.0)}}
    log.info("%s: chosen %.1f CPU s (%.1f s) %.2f dB, full %.1f CPU s (%.1f s) %.2f dB: %.1fx less CPU, %.2f dB "
             "loss", e.path.stem, sec_c["cpu"], sec_c["total"], p_c, sec_f["cpu"], sec_f["total"], p_f, speed,
             p_f - p_c)
    write_json(table, row)
    ch = {}
    for name, img in (("chosen", img_c), ("full", img_f), ("reference", ref)):
        for i, c in enumerate("RGB"):
            ch[f"{name}.{c}"] = np.asarray(img[..., i], np.float32)
    write_exr(images, ch)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("mesh", "atlas", "cameras", "edit"), outputs=("table", "images"),
                  extra=("description",))
