"""Cost of the neural renderer's parts against Mitsuba path tracing on a variable scene (needs no pipeline run).

At each frame size: the G-buffer (AOV) pass at ``--gbuffer-spp``, the per-pixel MLP's inference at the sizes of
``--networks`` (untrained: the cost does not depend on the weights; Diolatzis et al.'s 8x512 included) and path
tracing at each spp of ``--spp`` (wall and CPU seconds, median of ``--repeats`` after one untimed render that
compiles the kernel of that sample count). With ``--weights`` (train_neural's ``weights.pt``) the full
measurement at matched error of :mod:`hybridscene.neural.measure` runs too, with the settings of config
``neural``. Writes ``results/<scene>/report/benchmark_neural_speed.{json,md}``.

Usage: ``python benchmarks/neural_speed.py [--scene cornell] [--sizes 128 256] [--spp 1 4 16 64] [--weights W]``.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

from capture_sfm import write_table  # noqa: E402
from hybridscene.core.threads import set_threads  # noqa: E402


def timed(fn, repeats: int) -> tuple[float, float]:
    """Median (wall, CPU) seconds of ``fn()`` over ``repeats`` calls, after one untimed call."""
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - w)
        cpu.append(time.process_time() - c)
    return float(np.median(wall)), float(np.median(cpu))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="cornell")
    ap.add_argument("--sizes", type=int, nargs="+", default=[128, 256])
    ap.add_argument("--spp", type=int, nargs="+", default=[1, 4, 16, 64])
    ap.add_argument("--networks", nargs="+", default=["4x64", "4x128", "6x256", "8x512"])
    ap.add_argument("--gbuffer-spp", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--weights", default=None)
    args = ap.parse_args()
    set_threads(1)
    from hybridscene.core.threads import configure_torch
    from hybridscene.neural.aov import Renderer
    from hybridscene.neural.generator import GeneratorParams
    from hybridscene.neural.measure import generator_inference_seconds
    from hybridscene.neural.variable_scene import LoadedScene, load_variable_scene

    configure_torch()
    vs = load_variable_scene(REPO / "resources/variable_scenes" / f"{args.scene}.yaml")
    u = np.full(vs.dim, 0.5)
    rows = []
    for size in args.sizes:
        r = Renderer(LoadedScene(vs, size, size, min(32, size)), GeneratorParams().inputs, args.gbuffer_spp)
        w, c = timed(lambda: r.gbuffer(u), args.repeats)
        rows.append({"size": size, "what": f"G-buffer {args.gbuffer_spp} spp", "wall_s": w, "cpu_s": c})
        for net in args.networks:
            depth, width = (int(x) for x in net.split("x"))
            t = generator_inference_seconds(width, depth, size * size, vs.dim, repeats=args.repeats)
            rows.append({"size": size, "what": f"MLP {net} inference", "wall_s": t["wall"], "cpu_s": t["cpu"]})
        for spp in args.spp:
            w, c = timed(lambda: r.path_traced(u, spp, seed=1), args.repeats)
            rows.append({"size": size, "what": f"path tracing {spp} spp", "wall_s": w, "cpu_s": c})
        for row in rows[-(1 + len(args.networks) + len(args.spp)):]:
            print(json.dumps(row), flush=True)
    out = {"scene": args.scene, "rows": rows}
    if args.weights:
        from hybridscene.core.files import read_yaml
        from hybridscene.core.params import from_mapping
        from hybridscene.neural.measure import measure
        from hybridscene.neural.settings import NeuralParams
        from hybridscene.neural.training import load_generator

        params = from_mapping(NeuralParams, read_yaml(REPO / "config/config.yaml").get("neural", {}), "neural")
        model, gen, blob = load_generator(args.weights)
        r = Renderer(LoadedScene(vs, params.width, params.height, params.patch), list(gen.inputs), params.gbuffer_spp)
        training = {"wall": float(blob["progress"]["seconds"]), "cpu": blob["progress"].get("cpu_seconds")}
        out["matched"] = measure(r, model, list(gen.inputs), params, training)["summary"]
        print(json.dumps(out["matched"], indent=1))
    report = REPO / "results" / args.scene / "report"
    report.mkdir(parents=True, exist_ok=True)
    (report / "benchmark_neural_speed.json").write_text(json.dumps(out, indent=1))
    write_table(report / "benchmark_neural_speed.md", rows, ["size", "what", "wall_s", "cpu_s"],
                f"Neural renderer parts against path tracing ({args.scene}, torch 1 thread, Dr.Jit 2)")


if __name__ == "__main__":
    main()
