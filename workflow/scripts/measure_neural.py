"""Images per second of the trained neural renderer against Mitsuba path tracing (plain and + OIDN) at matched
error to a high-spp reference, and the break-even time including the training (hybridscene.neural.measure).

Outputs: ``measure`` (JSON: per frame the timings of the G-buffer pass and the network, the path-tracing sweeps,
the matched spp and seconds, speed-ups; a summary) and ``preview`` (PNG: reference, neural, path tracing at
about the matched spp, of the first frame).
"""

import logging

from hybridscene.core import stage
from hybridscene.core.files import write_json
from hybridscene.neural.settings import NeuralParams as Params

log = logging.getLogger(__name__)


def main(scene: str, weights: str, measure: str, preview: str, params: Params, threads: int = 1) -> None:
    """Measure the network ``weights`` (train_neural, active) on the variable scene ``scene``."""
    import numpy as np

    from hybridscene.core.threads import configure_torch
    from hybridscene.eval.neural_report import save_strip
    from hybridscene.neural.aov import Renderer
    from hybridscene.neural.measure import generator_inference_seconds
    from hybridscene.neural.measure import measure as run_measure
    from hybridscene.neural.training import load_generator
    from hybridscene.neural.variable_scene import LoadedScene, load_variable_scene

    configure_torch()
    vs = load_variable_scene(scene)
    model, gen, blob = load_generator(weights)
    names = list(gen.inputs)
    renderer = Renderer(LoadedScene(vs, params.width, params.height, params.patch), names, params.gbuffer_spp)
    renderer.gbuffer(np.full(vs.dim, 0.5))  # compile the kernels before timing
    renderer.path_traced(np.full(vs.dim, 0.5), 1)
    training = {"wall": float(blob["progress"]["seconds"]), "cpu": blob["progress"].get("cpu_seconds")}
    out = run_measure(renderer, model, names, params, training)
    pixels = params.width * params.height
    out["summary"]["generator"] = {"width": gen.width, "depth": gen.depth}
    out["summary"]["inference_seconds_by_size"] = {
        f"{d}x{w}": generator_inference_seconds(w, d, pixels, vs.dim) for d, w in ((4, 64), (4, 128), (6, 256),
                                                                                   (8, 512))}
    out["summary"]["threads"] = {"torch": threads, "drjit": max(threads, 2)}
    prev = out["frames"][0].pop("preview")
    save_strip(prev["images"], prev["labels"], preview)
    write_json(measure, out)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("scene", "weights"), outputs=("measure", "preview"))
