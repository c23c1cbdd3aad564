"""Parameters of the neural-rendering stages (config section ``neural``; the network is ``neural_generator``, the
exploration ``neural_exploration``). Defaults are a CPU scale that fits a shared 2-core machine; the method's
values are named in the descriptions."""

from __future__ import annotations

from dataclasses import dataclass

from ..core.params import param


@dataclass
class NeuralParams:
    """Frame size, sampling, training and measurement of the neural renderer (config ``neural``)."""

    scenes: list[str] = param(["cornell", "dataset_room"], "variable scenes (resources/variable_scenes/<name>.yaml) "
                              "the rules make reports for")
    width: int = param(128, "frame width, pixels (the method: 256)", minimum=16)
    height: int = param(128, "frame height, pixels (the method: 256)", minimum=16)
    patch: int = param(32, "training patch side, pixels (Diolatzis et al.: 32)", minimum=11)
    gbuffer_spp: int = param(4, "samples per pixel of the G-buffer (AOV) pass, box filter", minimum=1)
    target_spp: int = param(64, "samples per pixel of the path-traced training targets", minimum=1)
    learning_rate: float = param(1e-4, "Adam learning rate (Diolatzis et al.: 1e-4)", exclusive_minimum=0)
    learning_rate_decay: str = param("constant", "constant: learning_rate throughout; cosine: from learning_rate "
                                     "down to 0 over the run (its progress: the larger of steps done / steps and "
                                     "seconds / time_budget_s)", choices=("constant", "cosine"))
    steps: int = param(1500, "training steps (batches of neural_exploration.chains patches)", minimum=1)
    time_budget_s: float = param(0.0, "stop training after this many wall seconds (summed over resumed runs); "
                                 "0: no limit", minimum=0)
    weight_average: float = param(0.0, "decay per step of an exponential moving average of the network's weights "
                                  "(Polyak averaging), which the validation and the saved weights use; 0: the last "
                                  "step's weights", minimum=0.0, exclusive_maximum=1.0)
    validation_patches: int = param(16, "fixed uniformly drawn validation patches (path-traced at reference_spp)",
                                    minimum=1)
    validate_every: int = param(100, "validation loss every this many steps", minimum=1)
    checkpoint_every: int = param(50, "checkpoint every this many steps (and when stopped)", minimum=1)
    log_every: int = param(10, "progress line every this many steps", minimum=1)
    seed: int = param(0, "seed of the chains, the replay draws, the renders and the network's initialization",
                      minimum=0)
    render_timeout_s: float = param(120.0, "a worker that answers no request for this long is restarted",
                                    exclusive_minimum=0)
    start_timeout_s: float = param(600.0, "time a worker may take to load the scene and compile", exclusive_minimum=0)
    max_retries: int = param(3, "times one sample is sent again after worker failures before the run stops",
                             minimum=0)
    reference_spp: int = param(1024, "samples per pixel of the references (validation patches, measured frames)",
                               minimum=1)
    measure_frames: int = param(10, "frames (seeded scene vectors) of the speed / error measurement (3 frames"
                                " left differences below about 2 dB unresolved)", minimum=1)
    measure_spp: list[int] = param([1, 2, 4, 8, 16, 32, 64, 128], "path-tracing spp sweep of the measurement (the "
                                   "error at matched spp is interpolated in log spp)", items={"minimum": 1})
    measure_repeats: int = param(3, "timed repetitions of the neural renderer per frame (the median is kept)",
                                 minimum=1)
    denoise_quality: str = param("high", "OIDN quality of the path tracing + OIDN baseline",
                                 choices=("high", "balanced", "fast"))
    budget_s: float = param(240.0, "budgeted training: total seconds per arm (data generation + training) on the "
                            "budget_clock", exclusive_minimum=0)
    budget_clock: str = param("cpu", "budgeted training: cpu (CPU seconds of the process, all threads: fair on a "
                              "shared machine) or wall", choices=("cpu", "wall"))
    budget_pregenerate_fraction: float = param(0.5, "budgeted training, Mitsuba arm: share of the budget spent "
                                               "path-tracing the training images first", exclusive_minimum=0,
                                               exclusive_maximum=1)
    budget_size: int = param(64, "budgeted training: image side of the downstream network's training images, "
                             "pixels", minimum=16)
    budget_spp: int = param(16, "budgeted training, Mitsuba arm: spp of its training images (then OIDN)", minimum=1)
    budget_batch: int = param(4, "budgeted training: images per step of the downstream network", minimum=1)
    budget_validation: int = param(6, "budgeted training: path-traced validation images (reference_spp)", minimum=1)
    budget_width: int = param(16, "budgeted training: width of the downstream U-Net (materials.networks)", minimum=4)
    guard_every: int = param(10, "active exploration squared: path-trace guard patches every this many steps",
                             minimum=1)
    guard_threshold: float = param(0.25, "active exploration squared: a configuration whose guard patch differs "
                                   "from the neural render by more than this (L1 of log1p radiance) is rejected",
                                   exclusive_minimum=0)
