"""Budgeted training of an intrinsic-decomposition network on Mitsuba-pre-generated against on-the-fly neural
data, and active exploration squared against uniform sampling and plain active exploration, at one wall-clock
budget per arm (hybridscene.neural.budget). Output: ``budget`` (JSON: per arm the curve of unique images and
validation MSE against seconds, counts, the guard's checks)."""

import logging

from hybridscene.core import stage
from hybridscene.core.files import read_json, write_json
from hybridscene.neural.settings import NeuralParams as Params

log = logging.getLogger(__name__)


def main(scene: str, weights: str, training: str, budget: str, params: Params, threads: int = 1) -> None:
    """Run every arm on the variable scene ``scene`` with the neural renderer ``weights`` (active) whose training
    report ``training`` lists the states its exploration visited."""
    import numpy as np

    from hybridscene.core.threads import configure_torch
    from hybridscene.neural.aov import Renderer
    from hybridscene.neural.budget import ARMS, run_arm, validation_set, warm_up
    from hybridscene.neural.training import load_generator
    from hybridscene.neural.variable_scene import LoadedScene, load_variable_scene

    configure_torch()
    vs = load_variable_scene(scene)
    model, gen, blob = load_generator(weights)
    names = list(gen.inputs)
    renderer = Renderer(LoadedScene(vs, params.budget_size, params.budget_size, min(params.patch, params.budget_size)),
                        names + ["valid"], params.gbuffer_spp)
    patch_renderer = Renderer(LoadedScene(vs, params.width, params.height, params.patch), names, params.gbuffer_spp)
    explored = np.array([e[:vs.dim] for e in read_json(training)["explored"]], np.float64)
    validation = validation_set(renderer, params)
    setup = warm_up(renderer, patch_renderer, model, names, params)
    arms = {arm: run_arm(arm, renderer, model, names, params, validation, explored, patch_renderer) for arm in ARMS}
    write_json(budget, {"scene": vs.name, "budget_s": params.budget_s, "clock": params.budget_clock,
                        "size": params.budget_size,
                        "validation_images": params.budget_validation, "reference_spp": params.reference_spp,
                        "generator_training_seconds": float(blob["progress"]["seconds"]),
                        "explored_states": len(explored), "setup_seconds_not_budgeted": setup,
                        "arms": arms})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("scene", "weights", "training"), outputs=("budget",))
