"""Speed of the neural renderer against Mitsuba path tracing (plain and + OIDN) at matched error.

For ``measure_frames`` seeded scene vectors at the frame size of config ``neural`` (one process, the same
threads for all: torch gets the job's threads, Dr.Jit at least 2):

* reference: path tracing at ``reference_spp`` (its own noise is in every error below; it is reported);
* neural: the G-buffer (AOV) pass and the network timed apart (median of ``measure_repeats``), then composed
  with the emission pass-through;
* path tracing at every spp of ``measure_spp`` (each kernel compiled once before the timings: Mitsuba's kernel
  depends on the sample count; OIDN started once), and the same images denoised by OIDN with albedo (diffuse +
  specular) and normal guides from a G-buffer pass whose time is counted.

Error: PSNR (dB) of the sRGB-encoded images after one exposure per frame (the reference's mean luminance to 0.18,
clipped to [0, 1]), and the L1 of ``log1p`` radiance (the training domain). Matched error: the path tracer's
PSNR is interpolated linearly in log2(spp) to the neural renderer's PSNR; its time at that spp is interpolated
piecewise-linearly in spp (beyond the sweep: extrapolated with MSE ~ 1/spp, flagged; below it: "baseline better").
Speed-up = path-tracing seconds at matched error / neural seconds, per frame, in CPU seconds (the main figures: on
a shared machine wall time mostly measures the other jobs) and in wall seconds; the break-even number of images
is ``training seconds / (t_path - t_neural)``. Every timed block starts once the process's threads are idle
(:func:`settle`): Dr.Jit's workers spin for a while after each launch, and that CPU time is not the next block's.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from ..core.colour import linear_to_srgb, luminance
from ..eval.image_metrics import psnr

log = logging.getLogger(__name__)
KEY = 0.18
STRONGER_AT_DB = (20.0, 25.0, 30.0, 35.0, 40.0)  # PSNR targets at which the two baselines are compared


def display(img: np.ndarray, exposure: float) -> np.ndarray:
    return linear_to_srgb(np.clip(np.nan_to_num(img) * exposure, 0.0, 1.0))


def errors(img: np.ndarray, ref: np.ndarray) -> dict:
    """{"psnr": dB of the displayed images, "log_l1": mean |log1p(img) - log1p(ref)|}."""
    exposure = KEY / max(float(np.mean(luminance(ref))), 1e-6)
    return {"psnr": float(psnr(display(img, exposure), display(ref, exposure))),
            "log_l1": float(np.mean(np.abs(np.log1p(np.maximum(np.nan_to_num(img), 0)) - np.log1p(ref))))}


def settle(max_seconds: float = 0.25, slice_seconds: float = 0.005, idle_cpu_seconds: float = 0.0005) -> float:
    """Wait until the process's threads are idle: until two ``slice_seconds`` sleeps in a row each cost less than
    ``idle_cpu_seconds`` of CPU, at most ``max_seconds``; returns the wall seconds waited. Dr.Jit's worker threads
    spin after each launch (measured here: 12-20 ms of CPU over the next 10-50 ms), which would otherwise be
    charged to whatever block is timed next (the network after the G-buffer pass, OIDN after path tracing)."""
    t0, idle = time.perf_counter(), 0
    while idle < 2 and time.perf_counter() - t0 < max_seconds:
        c = time.process_time()
        time.sleep(slice_seconds)
        idle = idle + 1 if time.process_time() - c < idle_cpu_seconds else 0
    return time.perf_counter() - t0


class Timer:
    """Wall and CPU (all threads of the process) seconds of a block, started once the process is idle
    (:func:`settle`, not timed), so each block's CPU seconds are its own work."""

    def __enter__(self):
        settle()
        self.w, self.c = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall, self.cpu = time.perf_counter() - self.w, time.process_time() - self.c


def neural_frame(renderer, model, names, u, seed: int = 0) -> tuple[np.ndarray, dict, dict]:
    """(H, W, 3) radiance of the neural renderer at scene vector ``u``, {"gbuffer": Timer, "network": Timer} and
    the G-buffer."""
    import torch

    from .aov import stack_channels
    from .generator import compose

    with Timer() as tg:
        g = renderer.gbuffer(u, seed=seed)
    with Timer() as tn:
        with torch.no_grad():
            gb = torch.from_numpy(stack_channels(g, names))[None]
            pred = model(gb, torch.from_numpy(np.asarray(u, np.float32))[None])
            out = compose(pred, torch.from_numpy(np.moveaxis(g["emission"], -1, 0))[None],
                          torch.from_numpy(np.moveaxis(g["emitter"], -1, 0))[None])[0].numpy()
    return np.moveaxis(out, 0, -1), {"gbuffer": tg, "network": tn}, g


def matched(curve: list[dict], target_psnr: float) -> dict:
    """Path-tracing spp and seconds at ``target_psnr`` from a sweep [{"spp", "psnr", "wall", "cpu"}].

    ``how``: "interpolated" (PSNR linear in log2 spp between two sweep points), "extrapolated" (beyond the
    sweep, MSE ~ 1/spp) or "baseline better" (the cheapest setting of the sweep is already better than the target:
    the times are those of that setting, and a speed-up from them is only an upper bound). Seconds are interpolated
    piecewise-linearly in spp between the measured points (beyond the sweep: the last points' seconds per spp)."""
    pts = sorted(curve, key=lambda c: c["spp"])
    spp = np.array([c["spp"] for c in pts], float)
    ps = np.maximum.accumulate(np.array([c["psnr"] for c in pts], float))  # monotone for the interpolation
    if target_psnr <= ps[0]:
        s, how = spp[0], "baseline better"
    elif target_psnr > ps[-1]:
        s, how = spp[-1] * 10 ** ((target_psnr - ps[-1]) / 10), "extrapolated"
    else:
        k = int(np.searchsorted(ps, target_psnr))
        f = (target_psnr - ps[k - 1]) / max(ps[k] - ps[k - 1], 1e-9)
        s, how = 2 ** (math.log2(spp[k - 1]) + f * (math.log2(spp[k]) - math.log2(spp[k - 1]))), "interpolated"
    out = {"spp": float(s), "how": how}
    for key in ("wall", "cpu"):
        t = np.array([c[key] for c in pts], float)
        if s <= spp[-1]:
            out[key] = float(np.interp(s, spp, t))
        else:
            slope = (t[-1] - t[-2]) / (spp[-1] - spp[-2]) if len(t) > 1 else t[-1] / spp[-1]
            out[key] = float(t[-1] + max(slope, 0.0) * (s - spp[-1]))
    return out


def summarize(frames: list[dict], training: dict, width: int, height: int) -> dict:
    """The summary of measured ``frames`` (matched error recomputed from their sweeps). Times in CPU seconds of
    the process (all threads) are the main figures: on a shared, loaded machine wall times mostly measure the
    other jobs; wall seconds are given beside them. ``training``: {"wall", "cpu"} seconds of the generator."""
    for fr in frames:
        target = fr["neural"]["psnr"]
        fr["matched_path"], fr["matched_path_oidn"] = matched(fr["path"], target), matched(fr["path_oidn"], target)

    def med(get):
        return float(np.median([get(fr) for fr in frames]))

    out = {"frames": len(frames), "width": width, "height": height,
           "neural_psnr": med(lambda f: f["neural"]["psnr"]), "neural_log_l1": med(lambda f: f["neural"]["log_l1"])}
    for clock in ("cpu", "wall"):
        t_n = med(lambda f: f["neural"][clock])
        row = {"neural_seconds": t_n, "neural_gbuffer_seconds": med(lambda f: f["neural"][f"gbuffer_{clock}"]),
               "neural_network_seconds": med(lambda f: f["neural"][f"network_{clock}"]),
               "neural_images_per_second": 1.0 / max(t_n, 1e-9)}
        for base in ("path", "path_oidn"):
            t_b = med(lambda f: f[f"matched_{base}"][clock])
            row[f"{base}_seconds_at_matched_error"] = t_b
            row[f"{base}_images_per_second"] = 1.0 / max(t_b, 1e-9)
            row[f"speedup_vs_{base}"] = med(lambda f: f[f"matched_{base}"][clock] / max(f["neural"][clock], 1e-9))
            t_train = training.get(clock)
            n = t_train / (t_b - t_n) if t_train is not None and t_b > t_n else None
            row[f"break_even_images_vs_{base}"] = n
            row[f"break_even_seconds_vs_{base}"] = None if n is None else t_train + n * t_n
        row["training_seconds"] = training.get(clock)  # None: not recorded by that training run
        out[clock] = row
    for base in ("path", "path_oidn"):
        hows = [f[f"matched_{base}"]["how"] for f in frames]
        out[f"matched_spp_{base}"] = med(lambda f: f[f"matched_{base}"]["spp"])
        out[f"matched_{base}_how"] = max(set(hows), key=hows.count)
        out[f"baseline_better_{base}"] = all(h == "baseline better" for h in hows)
        out[f"goal_10x_vs_{base}"] = bool(out["cpu"][f"speedup_vs_{base}"] >= 10.0
                                          and not out[f"baseline_better_{base}"])
    out["stronger_baseline"] = ("path_oidn" if out["cpu"]["path_oidn_seconds_at_matched_error"]
                                < out["cpu"]["path_seconds_at_matched_error"] else "path")
    # which baseline reaches a PSNR for fewer CPU seconds (median over frames), at a few PSNR targets
    out["cheaper_baseline_by_psnr"] = {}
    for target in STRONGER_AT_DB:
        tp = med(lambda f: matched(f["path"], target)["cpu"])
        to = med(lambda f: matched(f["path_oidn"], target)["cpu"])
        out["cheaper_baseline_by_psnr"][f"{target:g} dB"] = {"path_cpu_s": tp, "path_oidn_cpu_s": to,
                                                             "cheaper": "path_oidn" if to < tp else "path"}
    out["method"] = {"neural_images_per_second": 3.0, "path_images_per_second": 0.44, "size": 256,
                     "device": "GPU (Diolatzis et al. 2022 / the method's Ch. 5)"}
    return out


def measure(renderer, model, names: list[str], params, training: dict, seed: int = 0) -> dict:
    """The measurement of the module docstring for the loaded ``renderer`` and trained ``model`` (``training``:
    {"wall", "cpu"} seconds of its training)."""
    from ..render.scene import denoise

    scene = renderer.loaded.scene
    rng = np.random.default_rng(np.random.SeedSequence([params.seed, 7]))
    # once-per-process set-up, not timed: a kernel per spp (the sample count is part of the kernel), OIDN's start
    with Timer() as setup:
        u0 = np.full(scene.dim, 0.5)
        for spp in params.measure_spp:
            renderer.path_traced(u0, spp, seed=1)
        g0 = renderer.gbuffer(u0, seed=1)
        denoise(np.zeros_like(g0["diffuse"]), np.clip(g0["diffuse"], 0, 1), g0["normal"], params.denoise_quality)
        neural_frame(renderer, model, names, u0)
    log.info("set-up (kernels of every spp, OIDN, the network) %.1f s, not in the timings", setup.wall)
    frames = []
    for f in range(params.measure_frames):
        u = rng.uniform(size=scene.dim)
        t0 = time.perf_counter()
        with Timer() as tr:
            ref = renderer.path_traced(u, params.reference_spp, seed=10_000 + f)
        neural_runs = [neural_frame(renderer, model, names, u, seed=f) for _ in range(params.measure_repeats)]
        img = neural_runs[-1][0]
        t_g = float(np.median([r[1]["gbuffer"].wall for r in neural_runs]))
        t_n = float(np.median([r[1]["network"].wall for r in neural_runs]))
        c_g = float(np.median([r[1]["gbuffer"].cpu for r in neural_runs]))
        c_n = float(np.median([r[1]["network"].cpu for r in neural_runs]))
        nerr = errors(img, ref)
        # denoiser guides: one G-buffer pass (albedo = diffuse + specular, normal), its time counted
        with Timer() as tguide:
            gd = renderer.gbuffer(u, seed=f)
            albedo = np.clip(gd["diffuse"] + gd["specular"] + gd["emitter"], 0, 1)
            normal = gd["normal"]
        plain, oidn = [], []
        for spp in params.measure_spp:
            with Timer() as tp:
                pt = renderer.path_traced(u, spp, seed=1000 * f + spp)
            e = errors(pt, ref)
            plain.append({"spp": spp, "wall": tp.wall, "cpu": tp.cpu, **e})
            with Timer() as td:
                dn = denoise(pt, albedo, normal, params.denoise_quality)
            e = errors(dn, ref)
            oidn.append({"spp": spp, "wall": tp.wall + td.wall + tguide.wall, "cpu": tp.cpu + td.cpu + tguide.cpu,
                         "denoise_wall": td.wall, **e})
        m_plain, m_oidn = matched(plain, nerr["psnr"]), matched(oidn, nerr["psnr"])
        t_neural, c_neural = t_g + t_n, c_g + c_n
        frame = {"u": u.tolist(), "reference_seconds": tr.wall,
                 "neural": {"gbuffer_wall": t_g, "network_wall": t_n, "wall": t_neural, "gbuffer_cpu": c_g,
                            "network_cpu": c_n, "cpu": c_neural, **nerr},
                 "path": plain, "path_oidn": oidn}
        frames.append(frame)
        log.info("frame %d: neural %.3f CPU s (G-buffer %.3f + network %.3f), %.2f dB; path tracing matches at %.1f "
                 "spp (%.3f CPU s, %s), + OIDN at %.2f spp (%.3f CPU s, %s) (%.0f s)", f, c_neural, c_g, c_n,
                 nerr["psnr"], m_plain["spp"], m_plain["cpu"], m_plain["how"], m_oidn["spp"], m_oidn["cpu"],
                 m_oidn["how"], time.perf_counter() - t0)
        if f == 0:
            exposure = KEY / max(float(np.mean(luminance(ref))), 1e-6)
            strip = [display(ref, exposure), display(img, exposure)]
            by_spp = {c["spp"]: c for c in plain}
            k = min(by_spp, key=lambda s: abs(math.log2(s) - math.log2(max(m_plain["spp"], 1))))
            strip.append(display(renderer.path_traced(u, k, seed=1000 * f + k), exposure))
            frames[0]["preview"] = {"images": strip, "labels": [f"reference {params.reference_spp} spp",
                                                                f"neural {nerr['psnr']:.1f} dB",
                                                                f"path {k} spp {by_spp[k]['psnr']:.1f} dB"]}

    summary = summarize(frames, training, renderer.loaded.width, renderer.loaded.height)
    summary["setup_seconds_not_timed"] = setup.wall
    return {"summary": summary, "frames": frames}


def generator_inference_seconds(width: int, depth: int, pixels: int, scene_dim: int, repeats: int = 2) -> dict:
    """Median {"wall", "cpu"} seconds of one inference of an untrained MLP of ``width`` x ``depth`` over ``pixels``
    pixels (the architecture's cost at another size, e.g. Diolatzis et al.'s 8 x 512), after one untimed call."""
    import torch

    from .generator import GeneratorParams, build_generator, input_layout

    gen = GeneratorParams(width=width, depth=depth)
    _, c = input_layout(gen)
    model = build_generator(gen, scene_dim).eval()
    side = int(math.sqrt(pixels))
    g, u = torch.rand(1, c, side, pixels // side), torch.rand(1, scene_dim)
    runs = []
    with torch.no_grad():
        model(g, u)
        for _ in range(repeats):
            with Timer() as t:
                model(g, u)
            runs.append((t.wall, t.cpu))
    return {"wall": float(np.median([r[0] for r in runs])), "cpu": float(np.median([r[1] for r in runs]))}
