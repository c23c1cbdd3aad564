"""Training of the material networks on the synthetic dataset (method Ch. 4.4.3): staged, resumable, reported.

Data: every view of the dataset's configurations (``results/<dataset>/<config>/``): its photograph
(``capture/images/{view}.png``, 8-bit sRGB decoded to linear), its statistics (``stats/{view}.exr`` of
``dataset_stats``: min/median/max, depth, normals) and its ground truth (``capture/gt/{view}.exr``: diffuse,
specular, roughness, valid). Training configurations give random crops (``crop`` pixels square, ``batch`` per
step, a new draw every step: fresh data rather than epochs over fixed crops); evaluation configurations (base rooms
never trained on) give the validation views, whole images.

Schedule (:data:`STAGES`): ``diffuse`` (the diffuse track; the true specular and roughness enter the renderings of
the loss), ``specular`` (the specular track; the true diffuse), ``diffuse_refine`` (the diffuse track again, a
second cosine cycle from ``refine_lr_fraction`` of the rate), ``joint`` (both tracks, all maps predicted). Adam,
cosine learning-rate decay within each stage to ``final_lr_fraction``. Everything random is drawn from
``(seed, step)``, so a killed run resumed from its checkpoint continues exactly as it would have. A checkpoint or
warm start continues under settings that differ only in the stages after its step (lengthened, added, dropped):
a run can be extended without starting over.

Progress: a log line every ``log_every`` steps (stage, step, loss terms, seconds per step, ETA), validation
every ``validate_every`` steps (MSE per map on the validation views), the curves as a PNG rewritten at each
validation, the checkpoint every ``checkpoint_every`` steps and at the end of each stage.
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..core.cameras import Camera, load_cameras
from ..core.colour import decode_8bit
from ..core.errors import PipelineError
from ..core.image_io import read_ground_truth, read_photo, read_statistics
from ..core.params import param
from .losses import MAPS, LossParams, draw_lights, material_loss, render_maps
from .networks import (PRECISIONS, TRACKS, NetworkParams, autocast, build_networks, camera_normals,
                       network_inputs, predict_maps)

log = logging.getLogger(__name__)

STAGES = ("diffuse", "specular", "diffuse_refine", "joint")
TRACK_OF_STAGE = {"diffuse": ("diffuse",), "specular": ("specular",), "diffuse_refine": ("diffuse",),
                  "joint": ("diffuse", "specular", "confidence")}
MAPS_OF_STAGE = {"diffuse": ("diffuse",), "specular": ("specular", "roughness"), "diffuse_refine": ("diffuse",),
                 "joint": MAPS}
# The stages that start at a fraction of learning_rate, and the TrainParams field holding it (the others: 1).
LR_FRACTION_OF_STAGE = {"joint": "joint_lr_fraction", "diffuse_refine": "refine_lr_fraction"}
# Channels of a loaded view, (C, H, W) float16: inputs then ground truth.
LAYOUT = {"image": (0, 3), "min": (3, 6), "median": (6, 9), "max": (9, 12), "depth": (12, 13),
          "normal_cam": (13, 16), "valid": (16, 17), "diffuse": (17, 20), "specular": (20, 23),
          "roughness": (23, 24)}
N_CHANNELS = 24


@dataclass
class TrainParams:
    """The training run (config ``train_materials``); the architecture is ``material_network``, the loss
    ``material_loss``."""

    dataset: str = param("dataset", "the dataset section trained on (chosen by the rules)",
                         choices=("dataset", "dataset_tiny"))
    seed: int = param(0, "seed of every random draw (crops, lights, dropout, initialization)")
    batch: int = param(8, "crops per step", minimum=1)
    crop: int = param(128, "crop side, pixels (a multiple of 2**levels)", minimum=16)
    diffuse_steps: int = param(2000, "steps of the diffuse stage", minimum=0)
    specular_steps: int = param(2000, "steps of the specular stage", minimum=0)
    diffuse_refine_steps: int = param(0, "steps of a second diffuse stage after the specular one (measured: 2000 "
                                      "steps lowered the training loss by a quarter and raised the validation MSE "
                                      "of the diffuse map from 0.0228 to 0.0246, see README)", minimum=0)
    joint_steps: int = param(1000, "steps of the joint fine-tuning", minimum=0)
    learning_rate: float = param(5e-4, "Adam learning rate at the start of each stage", exclusive_minimum=0.0)
    final_lr_fraction: float = param(0.05, "the cosine decay ends each stage at this fraction of the rate",
                                     minimum=0.0, maximum=1.0)
    joint_lr_fraction: float = param(
        0.1, "the joint fine-tuning starts at this fraction of learning_rate (measured: at the full rate the joint "
        "stage raised the validation MSE of the diffuse map from 0.023 to 0.034 within 500 steps)",
        exclusive_minimum=0.0, maximum=1.0)
    refine_lr_fraction: float = param(0.5, "the diffuse_refine stage starts at this fraction of learning_rate",
                                      exclusive_minimum=0.0, maximum=1.0)
    validate_every: int = param(250, "steps between validations", minimum=1)
    checkpoint_every: int = param(100, "steps between checkpoints", minimum=1)
    log_every: int = param(20, "steps between progress lines", minimum=1)
    validation_views: int = param(32, "validation views, spread over the evaluation configurations", minimum=1)
    precision: str = param("auto", "the networks' arithmetic: bfloat16 autocast (auto: where the device computes it "
                           "natively, e.g. CPUs with AMX; measured 2.1x faster steps here) or float32",
                           choices=PRECISIONS)
    compile_loss: bool = param(True, "compile the renderings of the loss with torch.compile (measured: 3x faster "
                               "on the CPU; the first steps of each stage take about 2 minutes to compile)")
    cache_mb: int = param(6000, "views kept in memory (float16) up to this size; the rest are read per step",
                          minimum=0)
    warm_start: bool = param(False, "without a checkpoint, start from the model's shipped weights "
                             "(resources/models/materials_<model>.pt and its .json report: their step, history and "
                             "settings) with a fresh Adam state (the moments are not shipped): continues a run on "
                             "a machine without its checkpoint, close to but not bit-identical with an uninterrupted "
                             "run")


@dataclass(frozen=True)
class ViewFiles:
    """The files of one dataset view and its camera."""

    name: str
    camera: Camera
    image: Path
    stats: Path
    truth: Path


def dataset_views(config_dir: str | Path) -> list[ViewFiles]:
    """The views of one configuration folder (``<dataset>/<config>``), from its true cameras."""
    d = Path(config_dir)
    cams = load_cameras(d / "capture" / "gt" / "cameras.json")
    return [ViewFiles(f"{d.name}/{c.name}", c, d / "capture" / "images" / f"{c.name}.png",
                      d / "stats" / f"{c.name}.exr", d / "capture" / "gt" / f"{c.name}.exr") for c in cams]


def load_view(v: ViewFiles) -> np.ndarray:
    """(N_CHANNELS, H, W) float16 in :data:`LAYOUT` order: linear image and statistics, depth (m), camera-space
    normals, valid (the statistics and the truth agree that the pixel sees the surface), true maps."""
    stats = read_statistics(v.stats, v.camera, geometry=True)
    gt = read_ground_truth(v.truth, v.camera)
    image = decode_8bit(read_photo(v.image))
    if image.shape != (v.camera.height, v.camera.width, 3):
        raise PipelineError(f"{v.image}: expected {v.camera.width}x{v.camera.height} RGB, got {image.shape}")
    valid = (stats.valid & gt.valid).astype(np.float32)
    parts = [image, stats.min, stats.median, stats.max, stats.depth[..., None],
             camera_normals(stats.normals, v.camera.R), valid[..., None], gt.diffuse, gt.specular,
             gt.roughness[..., None]]
    out = np.concatenate([np.asarray(p, np.float32) for p in parts], axis=-1).transpose(2, 0, 1)
    if not np.isfinite(out).all():
        raise PipelineError(f"view {v.name}: NaN or Inf in its image, statistics or ground truth")
    return out.astype(np.float16)


class ViewCache:
    """Views loaded on first use and kept up to ``cache_mb`` megabytes."""

    def __init__(self, views: list[ViewFiles], cache_mb: int):
        self.views, self.budget, self.used, self.kept = views, cache_mb * 2 ** 20, 0, {}

    def __len__(self):
        return len(self.views)

    def __getitem__(self, i: int) -> np.ndarray:
        if i in self.kept:
            return self.kept[i]
        arr = load_view(self.views[i])
        if self.used + arr.nbytes <= self.budget:
            self.kept[i] = arr
            self.used += arr.nbytes
        return arr


def split(tensor) -> dict:
    """{name: (B, c, H, W)} slices of a (B, N_CHANNELS, H, W) batch (:data:`LAYOUT`)."""
    return {k: tensor[:, a:b] for k, (a, b) in LAYOUT.items()}


def sample_batch(cache: ViewCache, params: TrainParams, step: int):
    """(B, N_CHANNELS, crop, crop) float32 numpy batch of random crops drawn from ``(seed, step)``."""
    rng = np.random.default_rng([params.seed, step])
    out = np.zeros((params.batch, N_CHANNELS, params.crop, params.crop), np.float32)
    for b, i in enumerate(rng.integers(0, len(cache), params.batch)):
        arr = cache[int(i)]
        h, w = arr.shape[1:]
        ch, cw = min(params.crop, h), min(params.crop, w)
        y, x = rng.integers(0, h - ch + 1), rng.integers(0, w - cw + 1)
        out[b, :, :ch, :cw] = arr[:, y:y + ch, x:x + cw]  # smaller views: zero padded, valid 0 there
    return out


def run_networks(nets, batch: dict, net_params: NetworkParams, refined: bool | None = None,
                 stage: str | None = None):
    """Predicted {"diffuse", "specular", "roughness"} of a :func:`split` batch (tensors); ``refined`` as
    :func:`~.networks.predict_maps`. ``stage``: only the tracks it trains run (the other maps are None: the
    loss uses the truth for them); None: both."""
    d_in, s_in = network_inputs(batch["image"], batch["min"], batch["median"], batch["max"], batch["depth"],
                                batch["normal_cam"], batch["valid"], net_params)
    tracks = TRACKS if stage is None else tuple(t for t in TRACKS if t in TRACK_OF_STAGE[stage])
    d, s, r = predict_maps(nets, d_in, s_in, net_params, refined, tracks)
    return {"diffuse": d, "specular": s, "roughness": r}


def validate(nets, cache: ViewCache, net_params: NetworkParams, device, refined: bool | None = None,
             precision: str = "float32") -> dict:
    """MSE per map over the valid pixels of all validation views (whole images), nets in eval mode, in
    ``precision`` (:func:`~.networks.autocast`)."""
    import torch

    nets.eval()
    se = {m: 0.0 for m in MAPS}
    n = 0.0
    with torch.no_grad():
        for i in range(len(cache)):
            b = split(torch.as_tensor(cache[i][None].astype(np.float32), device=device))
            with autocast(device, precision):
                pred = run_networks(nets, b, net_params, refined)
            v = b["valid"]
            for m in MAPS:
                se[m] += float((((pred[m] - b[m]) ** 2) * v).sum() / pred[m].shape[1])
            n += float(v.sum())
    nets.train()
    return {m: se[m] / max(n, 1.0) for m in MAPS}


def stage_at(step: int, params: TrainParams) -> tuple[str, int, int]:
    """(stage, step within it, its length) of global ``step`` (0-based); ("done", 0, 0) past the end."""
    for name in STAGES:
        length = getattr(params, f"{name}_steps")
        if step < length:
            return name, step, length
        step -= length
    return "done", 0, 0


def total_steps(params: TrainParams) -> int:
    return sum(getattr(params, f"{s}_steps") for s in STAGES)


def learning_rate(step_in_stage: int, length: int, params: TrainParams, stage: str = "diffuse") -> float:
    """Cosine decay from the stage's starting rate (``learning_rate``; times ``joint_lr_fraction`` in the joint
    stage, ``refine_lr_fraction`` in diffuse_refine) to ``final_lr_fraction`` of it over the stage."""
    f = params.final_lr_fraction + (1 - params.final_lr_fraction) * 0.5 * (1 + math.cos(math.pi * step_in_stage
                                                                                        / max(length, 1)))
    start = getattr(params, LR_FRACTION_OF_STAGE[stage]) if stage in LR_FRACTION_OF_STAGE else 1.0
    return params.learning_rate * start * f


def _optimizer(nets, stage: str, params: TrainParams):
    import torch

    trained = [p for t in TRACK_OF_STAGE[stage] if t in nets for p in nets[t].parameters()]
    return torch.optim.Adam(trained, lr=params.learning_rate)


class _StopOnSignal:
    """Records SIGTERM / SIGINT (Snakemake's shutdown, Ctrl-C) so that the loop checkpoints before it stops; only
    in the main thread (elsewhere signals cannot be caught and the last checkpoint is what a rerun resumes)."""

    def __init__(self):
        import signal
        import threading

        self.requested, self.previous = None, {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGTERM, signal.SIGINT):
                self.previous[sig] = signal.signal(sig, self._handle)

    def _handle(self, signum, frame):
        self.requested = signum

    def restore(self):
        import signal

        for sig, handler in self.previous.items():
            signal.signal(sig, handler)


def plot_curves(history: dict, path: Path, title: str) -> None:
    """Training loss (mean per log interval) and validation MSE per map against the step, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    tr = history["train"]
    if tr:
        a.plot([t["step"] for t in tr], [t["total"] for t in tr], label="total")
        a.plot([t["step"] for t in tr], [t.get("render", np.nan) for t in tr], label="render", alpha=0.7)
    a.set_xlabel("step"), a.set_ylabel("training loss"), a.set_yscale("log"), a.legend(), a.grid(alpha=0.3)
    va = history["validation"]
    for m in MAPS:
        if va:
            b.plot([v["step"] for v in va], [v[m] for v in va], marker="o", label=f"MSE {m}")
    for s in history.get("stage_starts", []):
        for ax in (a, b):
            ax.axvline(s["step"], color="grey", lw=0.8, ls="--")
    b.set_xlabel("step"), b.set_ylabel("validation MSE"), b.set_yscale("log"), b.grid(alpha=0.3)
    if va:
        b.legend()
    fig.suptitle(title)
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(path)


def save_weights(path: Path, nets, net_params: NetworkParams, info: dict) -> None:
    """The networks' weights (float16, a few MB) with their architecture and ``info`` (what they were trained
    on, the validation error): what inference loads."""
    import torch

    state = {k: v.detach().to("cpu", torch.float16) if v.is_floating_point() else v.cpu()
             for k, v in nets.state_dict().items()}
    tmp = path.with_suffix(".tmp")
    torch.save({"network": asdict(net_params), "state": state, "info": info}, tmp)
    tmp.replace(path)


def load_weights(path: str | Path, device=None):
    """(nets in eval mode on ``device``, NetworkParams, info) from :func:`save_weights`'s file; a
    PipelineError naming the file when it is missing or not such a file."""
    import torch

    p = Path(path)
    if not p.is_file():
        raise PipelineError(f"{p}: material network weights not found (train them: the train_materials rule)")
    try:
        blob = torch.load(p, map_location="cpu", weights_only=True)
        net_params = NetworkParams(**blob["network"])
        nets = build_networks(net_params)
        nets.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in blob["state"].items()})
    except (KeyError, TypeError, RuntimeError, ValueError) as e:
        raise PipelineError(f"{p}: not a material network weights file ({e})") from e
    nets.eval()
    if device is not None:
        nets.to(device)
    return nets, net_params, blob.get("info", {})


def _comparable(settings: dict, step: int) -> dict:
    """``settings`` as JSON keeps them (tuples as lists) without what does not change the first ``step`` steps:
    ``warm_start`` (where the run started from), the lengths of the stages that start at or after ``step`` and the
    starting rates of those stages."""
    plain = json.loads(json.dumps(settings))
    # A setting added after the run started is taken at its default (the run used what the default does).
    train = {**json.loads(json.dumps(asdict(TrainParams()))), **plain["train"]}
    schedule, start = [], 0
    for s in STAGES:
        length = train.pop(f"{s}_steps")
        if length and start < step:
            schedule.append([s, length])
        start += length
    stages = {s for s, _ in schedule}
    for s, key in LR_FRACTION_OF_STAGE.items():
        if s not in stages:
            train.pop(key)
    train.pop("warm_start")
    return {**plain, "train": {**train, "schedule": schedule}}


def train(train_views: list[ViewFiles], val_views: list[ViewFiles], out_dir: str | Path, params: TrainParams,
          net_params: NetworkParams, loss_params: LossParams, device=None, name: str = "materials",
          stop_after: int | None = None, start_weights: str | Path | None = None) -> dict:
    """Train (or resume, from ``out_dir/checkpoint.pt``) and write ``out_dir/{weights.pt, report.json,
    curves.png}``. ``stop_after``: return after that many steps of this call (tests, bounded runs); the
    checkpoint then holds the state. ``start_weights``: exported weights (``<prefix>.pt`` beside its
    ``<prefix>.json`` report, :mod:`.export`) to continue from when there is no checkpoint (``warm_start``).
    Returns the report (dict)."""
    import torch

    from ..core.threads import torch_device

    device = device or torch_device()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not train_views:
        raise PipelineError("no training views")
    if not val_views:
        raise PipelineError("no validation views")
    if params.crop % 2 ** net_params.levels:
        raise PipelineError(f"train_materials.crop {params.crop} is not a multiple of 2**levels = "
                            f"{2 ** net_params.levels}")
    torch.manual_seed(params.seed)
    nets = build_networks(net_params).to(device)
    cache = ViewCache(train_views, params.cache_mb)
    val_cache = ViewCache(val_views, params.cache_mb)
    ckpt_path = out / "checkpoint.pt"
    step, seconds = 0, 0.0
    history = {"train": [], "validation": [], "stage_starts": []}
    opt, opt_stage = None, None
    settings = {"train": asdict(params), "network": asdict(net_params), "loss": asdict(loss_params)}
    if ckpt_path.exists():
        ck = torch.load(ckpt_path, map_location=device, weights_only=False)
        if _comparable(ck["settings"], ck["step"]) != _comparable(settings, ck["step"]):
            raise PipelineError(f"{ckpt_path}: was written with other settings; delete it to start over "
                                f"(it has {ck['settings']}, now {settings})")
        nets.load_state_dict(ck["nets"])
        step, seconds, history = ck["step"], ck["seconds"], ck["history"]
        opt_stage = ck["stage"]
        if opt_stage != "done":
            opt = _optimizer(nets, opt_stage, params)
            opt.load_state_dict(ck["optimizer"])
        log.info("resumed %s at step %d (%s stage), %.0f s of training so far", ckpt_path, step, opt_stage, seconds)
    elif start_weights is not None:
        step, seconds, history = _warm_start(Path(start_weights), nets, settings, name)
        nets.to(device)

    data = {"training_views": len(train_views),
            "training_configurations": sorted({v.name.split("/")[0] for v in train_views}),
            "validation_views": [v.name for v in val_views], "device": str(device)}

    def checkpoint():
        tmp = ckpt_path.with_suffix(".tmp")
        torch.save({"nets": nets.state_dict(), "optimizer": opt.state_dict() if opt else None, "stage": opt_stage,
                    "step": step, "seconds": seconds, "history": history, "settings": settings, "data": data}, tmp)
        tmp.replace(ckpt_path)

    total = total_steps(params)
    log.info("%s: %d training views, %d validation views, %d steps (%s), batch %d of %dx%d crops, device %s, "
             "%d parameters", name, len(train_views), len(val_views), total,
             ", ".join(f"{s} {getattr(params, f'{s}_steps')}" for s in STAGES), params.batch, params.crop,
             params.crop, device, sum(p.numel() for p in nets.parameters()))
    render = torch.compile(render_maps, dynamic=False) if params.compile_loss else render_maps
    nets.train()
    window, t_window, done_here = [], time.perf_counter(), 0
    stop = _StopOnSignal()
    try:
        while step < total and (stop_after is None or done_here < stop_after):
            if stop.requested:
                checkpoint()
                raise PipelineError(f"{name}: stopped by signal {stop.requested} at step {step}; checkpoint written to "
                                    f"{ckpt_path}: run the same command again to continue")
            stage, k, length = stage_at(step, params)
            if stage != opt_stage:
                opt, opt_stage = _optimizer(nets, stage, params), stage
                history["stage_starts"].append({"step": step, "stage": stage})
                log.info("stage %s: steps %d-%d", stage, step, step - k + length - 1)
            t0 = time.perf_counter()
            for g in opt.param_groups:
                g["lr"] = learning_rate(k, length, params, stage)
            torch.manual_seed(params.seed * 1_000_003 + step)  # dropout
            gen = torch.Generator(device=device).manual_seed(params.seed * 1_000_033 + step)
            batch = split(torch.as_tensor(sample_batch(cache, params, step), device=device))
            # the refinement in the joint stage only (the confidences learn on trained tracks)
            refined = net_params.bilateral and stage == "joint"
            with autocast(device, params.precision):
                pred = run_networks(nets, batch, net_params, refined, stage)  # the other track is not needed
            # the maps of the track not trained in this stage are the truth (they only enter the renderings)
            used = {m: pred[m] if m in MAPS_OF_STAGE[stage] else batch[m] for m in MAPS}
            lights = draw_lights(params.batch, loss_params, gen, device)
            loss, terms = material_loss(used, {m: batch[m] for m in MAPS}, batch["valid"], lights, loss_params,
                                        MAPS_OF_STAGE[stage], render)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            step += 1
            done_here += 1
            seconds += time.perf_counter() - t0
            window.append(terms)
            if step % params.log_every == 0 or step == total:
                mean = {key: float(np.mean([t[key] for t in window if key in t])) for key in window[-1]}
                history["train"].append({"step": step, "stage": stage, **mean})
                per_step = (time.perf_counter() - t_window) / len(window)
                log.info("%s step %d/%d (%s %d/%d): loss %.4f (%s), %.2f s/step, ETA %.0f min", name, step, total,
                         stage, k + 1, length, mean["total"],
                         ", ".join(f"{key} {v:.4f}" for key, v in mean.items() if key != "total"), per_step,
                         per_step * (total - step) / 60)
                window, t_window = [], time.perf_counter()
            stage_end = stage_at(step, params)[0] != stage
            if step % params.validate_every == 0 or stage_end or step == total:
                val = validate(nets, val_cache, net_params, device, net_params.bilateral and stage == "joint",
                               params.precision)
                history["validation"].append({"step": step, "stage": stage, **val})
                log.info("%s validation at step %d: MSE %s", name, step,
                         ", ".join(f"{m} {v:.4f}" for m, v in val.items()))
                plot_curves(history, out / "curves.png", f"{name}: {len(train_views)} training views")
            if step % params.checkpoint_every == 0 or stage_end or step == total:
                if step == total:
                    opt_stage = "done"
                checkpoint()
    finally:
        stop.restore()
    if step < total:
        checkpoint()  # stopped early (stop_after): the next call resumes here
    report = make_report(name, step, total, seconds, history, settings, data)
    write_model(out / "weights.pt", out / "report.json", nets, net_params, report)
    return report


def _warm_start(weights: Path, nets, settings: dict, name: str) -> tuple[int, float, dict]:
    """Load exported ``weights`` (and the report beside them) into ``nets`` -> (step, seconds, history) to
    continue from; a PipelineError when they are missing, of another model or trained with other settings."""
    report_path = weights.with_suffix(".json")
    if not report_path.is_file():
        raise PipelineError(f"{report_path}: the report of the warm-start weights {weights.name} is missing")
    rep = json.loads(report_path.read_text())
    if rep.get("name") != name:
        raise PipelineError(f"{weights}: weights of model {rep.get('name')!r}, not {name!r}")
    if _comparable(rep["settings"], rep["step"]) != _comparable(settings, rep["step"]):
        raise PipelineError(f"{weights}: trained with other settings than train_materials, material_network and "
                            f"material_loss now have (they have {rep['settings']}); turn warm_start off")
    shipped, _, _ = load_weights(weights)
    nets.load_state_dict(shipped.state_dict())
    history = rep["history"]
    history.setdefault("warm_starts", []).append({"step": rep["step"], "from": str(weights)})
    log.info("warm start from %s at step %d (%.0f s of training so far; fresh optimizer state)", weights,
             rep["step"], rep["training_seconds"])
    return rep["step"], rep["training_seconds"], history


def make_report(name: str, step: int, total: int, seconds: float, history: dict, settings: dict,
                data: dict) -> dict:
    """The training report: where the run stands, its settings, data, last validation and history."""
    return {"name": name, "step": step, "total_steps": total, "finished": step >= total, "training_seconds": seconds,
            **data, "settings": settings, "validation": history["validation"][-1] if history["validation"] else None,
            "history": history}


def write_model(weights: Path, report_path: Path, nets, net_params: NetworkParams, report: dict) -> None:
    """The weights (:func:`save_weights`, with the report's summary) and the report as JSON."""
    save_weights(weights, nets, net_params, {k: report.get(k) for k in ("name", "step", "total_steps", "finished",
                                                                        "training_seconds", "training_views",
                                                                        "validation")})
    tmp = report_path.with_suffix(".tmp.json")
    tmp.write_text(json.dumps(report, indent=1))
    tmp.replace(report_path)


def export_checkpoint(checkpoint: str | Path, weights: str | Path, report: str | Path, name: str,
                      data: dict | None = None) -> dict:
    """Weights and report of a checkpoint (a run in progress or stopped): what can be shipped before the run
    ends. ``data``: the description of the training data, for checkpoints written before it was stored in them.
    Returns the report."""
    import torch

    ck = torch.load(checkpoint, map_location="cpu", weights_only=False)
    net_params = NetworkParams(**ck["settings"]["network"])
    nets = build_networks(net_params)
    nets.load_state_dict(ck["nets"])
    total = total_steps(TrainParams(**ck["settings"]["train"]))
    rep = make_report(name, ck["step"], total, ck["seconds"], ck["history"], ck["settings"],
                      ck.get("data") or data or {})
    write_model(Path(weights), Path(report), nets, net_params, rep)
    return rep


def validation_subset(views: list[ViewFiles], count: int) -> list[ViewFiles]:
    """``count`` views spread evenly over ``views`` (all of them when fewer)."""
    if len(views) <= count:
        return list(views)
    return [views[i] for i in np.linspace(0, len(views) - 1, count).round().astype(int)]
