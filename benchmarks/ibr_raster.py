"""The IBR rasterizer (hybridscene.ibr.raster.rasterize) on synthetic per-view-mesh-like workloads, optionally side
by side with the rasterizer of another git revision.

Workloads: ``dense``, 6 jittered vertex grids of 2 px spacing over a 640x480 frame (0.93 million triangles of 1-4 px,
about the per-view meshes at ``stride`` 2 seen from a nearby novel view) in 12 random layers; ``sparse``, a random
fifth of them (the full-resolution PVM layers rasterize only the faces near the PVM region). Seconds per call
(process CPU and wall, best of ``--repeats``, the versions alternating), microseconds per triangle, and for each
version against the first whether the faces agree (fraction of cells) and the largest depth difference.

    .venv/bin/python benchmarks/ibr_raster.py [--threads 1] [--repeats 3] [--against 8bb8eb5]

Measured here (2026-12-22, 1 torch thread, beside a 2-core dataset job, best of 3), this revision against 8bb8eb5
(the rasterizer before the packed z-buffer): dense 0.41 against 1.03 CPU s (0.44 against 1.11 us per triangle),
sparse 0.086 against 0.19 s; the same faces in every cell, depths within 7e-7 m (float32 rounding).
Barycentric weights are not in these times for this revision (computed where asked, Raster.bary_at); the older
one computed them for every covered cell.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "workflow"))
RASTER = "workflow/hybridscene/ibr/raster.py"
WIDTH, HEIGHT, LAYERS = 640, 480, 12  # the frame and layers every workload is rasterized into


def workload(kind: str, seed: int = 0, width: int = WIDTH, height: int = HEIGHT, spacing: float = 2.0,
             grids: int = 6, layers: int = LAYERS):
    """(xy (F, 3, 2) float32 pixels, z (F, 3) float32 m, layer (F,) int64) of the workload ``kind``."""
    import torch

    g = torch.Generator().manual_seed(seed)
    xys, zs, ls = [], [], []
    for k in range(grids):
        nx, ny = int(width / spacing) + 2, int(height / spacing) + 2
        gy, gx = torch.meshgrid(torch.arange(ny) * spacing - spacing, torch.arange(nx) * spacing - spacing,
                                indexing="ij")
        jitter = torch.rand(2, ny, nx, generator=g) * spacing * 0.6
        v = torch.stack([gx + jitter[0], gy + jitter[1]], -1).view(-1, 2)
        z = (2.0 + 0.5 * torch.sin(gx / 50 + k) * torch.cos(gy / 70)
             + 0.01 * torch.rand(ny, nx, generator=g)).view(-1)
        i = torch.arange(ny * nx).view(ny, nx)
        a, b, c, d = i[:-1, :-1], i[:-1, 1:], i[1:, :-1], i[1:, 1:]
        f = torch.cat([torch.stack([a, b, c], -1).view(-1, 3), torch.stack([b, d, c], -1).view(-1, 3)])
        xys.append(v[f])
        zs.append(z[f])
        ls.append(torch.randint(0, layers, (len(f),), generator=g))
    xy, z, layer = torch.cat(xys).float(), torch.cat(zs).float(), torch.cat(ls)
    if kind == "sparse":
        keep = torch.rand(len(xy), generator=g) < 0.2
        xy, z, layer = xy[keep], z[keep], layer[keep]
    return xy, z, layer


def module_at(rev: str, tmp: Path):
    """The raster module of git revision ``rev`` (imported from a copy; it imports nothing of the package)."""
    path = tmp / f"raster_{rev}.py"
    path.write_text(subprocess.run(["git", "show", f"{rev}:{RASTER}"], cwd=REPO, check=True, capture_output=True,
                                   text=True).stdout)
    spec = importlib.util.spec_from_file_location(f"raster_{rev}", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def main(argv=None) -> None:
    import torch

    from hybridscene.ibr import raster

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--against", nargs="*", default=[], help="git revisions to time side by side")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        versions = {"this": raster, **{rev: module_at(rev, Path(tmp)) for rev in args.against}}
        print("| workload | version | triangles | CPU s | wall s | us per triangle | faces equal | depth max diff |")
        print("|---|---|---|---|---|---|---|---|")
        for kind in ("dense", "sparse"):
            xy, z, layer = workload(kind)
            best = {name: (float("inf"), float("inf")) for name in versions}
            out = {}
            for _ in range(args.repeats):
                for name, mod in versions.items():
                    t, c = time.perf_counter(), time.process_time()
                    out[name] = mod.rasterize(xy, z, layer, LAYERS, WIDTH, HEIGHT)
                    c, t = time.process_time() - c, time.perf_counter() - t
                    best[name] = (min(best[name][0], c), min(best[name][1], t))
            ref = out["this"]

            def hwl(t):  # (H, W, L): the layout since 2026-12-22 (revisions before: (L, H, W))
                return t if t.shape == (HEIGHT, WIDTH, LAYERS) else t.permute(1, 2, 0)

            for name in versions:
                same = float((hwl(out[name].face) == ref.face).float().mean())
                diff = float((hwl(out[name].depth) - ref.depth).abs().max())
                cpu, wall = best[name]
                print(f"| {kind} | {name} | {len(xy)} | {cpu:.3f} | {wall:.3f} | {1e6 * cpu / len(xy):.2f} | "
                      f"{same:.6f} | {diff:.2g} |")


if __name__ == "__main__":
    main()
