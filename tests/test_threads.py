"""The job's thread count reaches the libraries (core/threads.py through the stage runner), and every rule
whose code uses a GPU when present (torch CUDA, Mitsuba cuda_ad_rgb) declares the ``gpu`` resource."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from conftest import REPO, load_stage_module
from hybridscene.core import stage, threads
from hybridscene.core.errors import PipelineError
from hybridscene.core.mesh_io import Mesh, write_ply


@pytest.fixture
def poisson_calls(monkeypatch):
    """Record the keyword arguments the pipeline hands to pymeshlab's screened Poisson filter."""
    import pymeshlab

    calls: list[dict] = []

    class Recording(pymeshlab.MeshSet):
        def generate_surface_reconstruction_screened_poisson(self, **kw):
            calls.append(kw)
            return super().generate_surface_reconstruction_screened_poisson(**kw)

    monkeypatch.setattr(pymeshlab, "MeshSet", Recording)
    return calls


def _sphere_cloud(path, n=3000, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    write_ply(path, Mesh((0.5 * d).astype(np.float32), normals=d.astype(np.float32)))


def _libraries_report() -> dict:
    """What each library reports now, after the call sites that configure them."""
    from hybridscene.core.threads import torch_device
    from hybridscene.render.variant import use_mitsuba

    torch_device()  # the torch entry of the pipeline (estimate_depth)
    import torch

    report = {"get_threads": threads.get_threads(), "torch": torch.get_num_threads(),
              "OMP_NUM_THREADS": os.environ["OMP_NUM_THREADS"]}
    try:
        use_mitsuba()  # the Mitsuba entry of the pipeline (rendering, texturing, evaluation)
        import drjit

        report["drjit"] = drjit.thread_count()
    except ImportError:
        pass
    return report


def _expect_one(report):
    assert report["get_threads"] == 1 and report["torch"] == 1 and report["OMP_NUM_THREADS"] == "1", report
    if "drjit" in report:  # Dr.Jit's pool has at least 2 threads: with 1, Mitsuba's Bitmap I/O hangs
        assert report["drjit"] == threads.DRJIT_MIN_THREADS == 2, report


def test_cli_threads_reach_the_libraries(tmp_path, restore_threads, poisson_calls):
    threads.set_threads(2)  # a different count first, so the stage's 1 is what the libraries end with
    mesh_points = load_stage_module("mesh_points")
    _sphere_cloud(tmp_path / "fused.ply")
    stage.run_cli(mesh_points.main, mesh_points.MeshingParams, inputs=("fused",), outputs=("mesh", "stats"),
                  argv=["--fused", str(tmp_path / "fused.ply"), "--mesh", str(tmp_path / "mesh.ply"),
                        "--stats", str(tmp_path / "stats.json"), "--threads", "1", "--depth", "5",
                        "--face-budget", "2000"])
    assert (tmp_path / "mesh.ply").exists()
    # Poisson always runs on 1 thread (meshing.POISSON_THREADS: more threads give a different mesh each run).
    assert [c["threads"] for c in poisson_calls] == [1]
    _expect_one(_libraries_report())


def test_snakemake_threads_reach_the_libraries(tmp_path, restore_threads, poisson_calls):
    threads.set_threads(2)
    mesh_points = load_stage_module("mesh_points")
    _sphere_cloud(tmp_path / "fused.ply")
    smk = SimpleNamespace(
        input={"fused": str(tmp_path / "fused.ply")},
        output={"mesh": str(tmp_path / "mesh.ply"), "stats": str(tmp_path / "stats.json")},
        params={"stage": {"depth": 5, "face_budget": 2000}}, log=[str(tmp_path / "log.txt")], threads=1)
    stage.run_snakemake(mesh_points.main, mesh_points.MeshingParams, smk)
    assert (tmp_path / "mesh.ply").exists()
    assert [c["threads"] for c in poisson_calls] == [1]
    assert "threads: 1" in (tmp_path / "log.txt").read_text()
    _expect_one(_libraries_report())


def test_pycolmap_options_get_the_job_threads(tmp_path, restore_threads, monkeypatch):
    """SfM builds its pycolmap options with get_threads(); fusion runs on 1 thread whatever the job's count
    (more threads fuse a different cloud each run). The calls are stopped there."""
    import pycolmap

    from hybridscene.geometry.colmap_dense import run_fusion
    from hybridscene.geometry.colmap_utils import SfmParams, run_sfm

    seen: dict[str, int] = {}

    class Stop(BaseException):
        pass

    def fusion(output, workspace, **kw):
        seen["stereo_fusion"] = kw["options"].num_threads

    def extract(*args, **kw):
        seen["extract_features"] = kw["extraction_options"].num_threads
        raise Stop

    monkeypatch.setattr(pycolmap, "stereo_fusion", fusion)
    monkeypatch.setattr(pycolmap, "extract_features", extract)
    threads.set_threads(2)
    with pytest.raises(PipelineError, match="no point cloud"):  # the fake fusion writes nothing
        run_fusion(tmp_path, tmp_path / "fused.ply")
    from hybridscene.core.image_io import write_photo

    for i in range(3):
        write_photo(tmp_path / f"v{i}.png", np.full((8, 8, 3), 40 * i, np.uint8))
    with pytest.raises(Stop):
        run_sfm(tmp_path, [f"v{i}.png" for i in range(3)], tmp_path / "work", SfmParams())
    assert seen == {"stereo_fusion": 1, "extract_features": 2}


def test_bad_thread_count_is_one_error_line(tmp_path, restore_threads):
    mesh_points = load_stage_module("mesh_points")
    with pytest.raises(SystemExit) as e:
        stage.run_cli(mesh_points.main, mesh_points.MeshingParams, inputs=("fused",), outputs=("mesh", "stats"),
                      argv=["--fused", "x.ply", "--mesh", "m.ply", "--stats", "s.json", "--threads", "0"])
    assert e.value.code == 1


def test_stage_without_torch_or_mitsuba_does_not_import_them(tmp_path):
    """A fresh process runs the mesh_points CLI with --threads 1: neither torch nor Mitsuba is loaded."""
    _sphere_cloud(tmp_path / "fused.ply")
    script = REPO / "workflow" / "scripts" / "mesh_points.py"
    code = (f"import runpy, sys\nsys.argv = [{str(script)!r}, '--fused', {str(tmp_path / 'fused.ply')!r}, "
            f"'--mesh', {str(tmp_path / 'mesh.ply')!r}, '--stats', {str(tmp_path / 'stats.json')!r}, "
            "'--threads', '1', '--depth', '5', '--face-budget', '2000']\n"
            f"runpy.run_path({str(script)!r}, run_name='__main__')\n"
            "import os\nprint('loaded', [m for m in ('torch', 'mitsuba', 'drjit') if m in sys.modules],"
            " os.environ['OMP_NUM_THREADS'])\n")
    env = {k: v for k, v in os.environ.items() if k not in threads.ENV_VARS}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "loaded [] 1" in res.stdout, res.stdout + res.stderr[-2000:]


# --- gpu resources --------------------------------------------------------------------------------------

GPU_LIBS = {"torch", "mitsuba", "drjit"}
# set_threads (the stage runner's call) configures torch / Dr.Jit only when they are already loaded: it is
# not a use of them. configure_torch / configure_drjit, called where they are used, are.
NOT_A_USE = {("hybridscene.core.threads", "set_threads")}


_DEFS = (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)


class _Module:
    def __init__(self, name: str, tree: ast.Module, is_pkg: bool):
        self.name, self.tree, self.is_pkg = name, tree, is_pkg
        self.defs = {n.name: n for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
        self.imports = _imports([n for n in tree.body if not isinstance(n, _DEFS)], name, is_pkg)  # top level


def _imports(nodes, module: str, is_pkg: bool) -> dict[str, tuple[str, str | None]]:
    """local name -> (module, attribute or None) of the import statements anywhere in ``nodes``."""
    out = {}
    for node in nodes:
        for n in ast.walk(node):
            if isinstance(n, ast.Import):
                for a in n.names:
                    out[a.asname or a.name.split(".")[0]] = (a.name if a.asname else a.name.split(".")[0], None)
            elif isinstance(n, ast.ImportFrom):
                base = module.split(".") if is_pkg else module.split(".")[:-1]
                base = ".".join(base[: len(base) - n.level + 1] + [n.module or ""]) if n.level else n.module
                for a in n.names:
                    out[a.asname or a.name] = (base.rstrip("."), a.name)
    return out


def _package() -> dict[str, _Module]:
    pkg = REPO / "workflow" / "hybridscene"
    mods = {}
    for path in pkg.rglob("*.py"):
        parts = list(path.relative_to(pkg.parent).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        name = ".".join(parts[:-1] if is_pkg else parts)
        mods[name] = _Module(name, ast.parse(path.read_text()), is_pkg)
    return mods


def gpu_use(script) -> str | None:
    """How the stage script reaches an import of torch, Mitsuba or Dr.Jit (a chain of functions), or None.

    A static call graph: the script, and each top-level function or class of the package (a class with
    all its methods) that it names, directly or through the functions it names, and so on."""
    mods = _package()
    tree = ast.parse(script.read_text())
    start = _Module("__main__", tree, False)

    def resolve(module: str, attr: str | None):
        for _ in range(5):  # through re-exports
            m = mods.get(module)
            if m is None or (module, attr) in NOT_A_USE or attr is None:
                return None
            if attr in m.defs:
                return module, attr
            if f"{module}.{attr}" in mods:
                return None  # a module object; its attributes are resolved where they are used
            if attr not in m.imports:
                return None
            module, attr = m.imports[attr]
        return None

    parent: dict = {("__main__", None): None}
    stack = [("__main__", None)]
    while stack:
        key = stack.pop()
        mod = start if key[0] == "__main__" else mods[key[0]]
        body = tree if key[1] is None else mod.defs[key[1]]
        imports = dict(mod.imports) if key[1] is not None else {}
        imports.update(_imports([body], mod.name, mod.is_pkg))
        names = {n.id for n in ast.walk(body) if isinstance(n, ast.Name)}
        used = {m for n, (m, _) in imports.items() if m.split(".")[0] in GPU_LIBS and n in names}
        for n in ast.walk(body):  # an import statement in this function counts even if unused
            if isinstance(n, (ast.Import, ast.ImportFrom)):
                used |= {m for m, _ in _imports([n], mod.name, mod.is_pkg).values() if m.split(".")[0] in GPU_LIBS}
        if used:
            chain, k = [], key
            while k is not None:
                chain.append(k[1] or script.name)
                k = parent[k]
            return " <- ".join([f"import {sorted(used)[0]}"] + chain)
        targets = [(mod.name, n) for n in names if key[1] is not None and n in mod.defs]
        targets += [imports[n] for n in names if n in imports]
        for n in ast.walk(body):
            if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id in imports:
                m, a = imports[n.value.id]
                targets.append((f"{m}.{a}" if a else m, n.attr))
        for m, a in targets:
            t = resolve(m, a)
            if t and t not in parent:
                parent[t] = key
                stack.append(t)
    return None


def _rules() -> dict[str, dict]:
    """rule name -> {"script": stem or None, "gpu": declared value or None}, from rules/*.smk."""
    rules = {}
    for path in sorted((REPO / "rules").glob("*.smk")):
        text = path.read_text()
        # A named rule, or a rule made in a loop (``rule:`` + ``name:``, named by its first string literal); a
        # ``for`` at the top level also ends the block before it.
        heads = list(re.finditer(r"^(?:(?:rule|checkpoint) (\w+):|\s+rule:\s*\n\s+name:\s*\n\s+\"(\w+)\"|for )",
                                 text, re.M))
        for i, h in enumerate(heads):
            if not (h.group(1) or h.group(2)):
                continue
            block = text[h.end(): heads[i + 1].start() if i + 1 < len(heads) else len(text)]
            script = re.search(r"^\s+script:\s*\n\s+\"[^\"]*/workflow/scripts/(\w+)\.py\"", block, re.M)
            gpu = re.search(r"^\s+gpu\s*=\s*(\w+)", block, re.M)
            rules[h.group(1) or h.group(2)] = {"script": script.group(1) if script else None,
                                               "gpu": gpu.group(1) if gpu else None}
    return rules


def test_gpu_use_is_found_statically():
    scripts = REPO / "workflow" / "scripts"
    assert "estimate_depth" in gpu_use(scripts / "estimate_depth.py")
    texturing = gpu_use(scripts / "texture_mesh.py")  # Mitsuba/Dr.Jit reached through the baker's ray casts
    assert texturing.startswith(("import mitsuba", "import drjit")) and texturing.endswith("<- texture_mesh.py")
    assert gpu_use(scripts / "decode_image.py") is None
    assert gpu_use(scripts / "run_sfm.py") is None  # pycolmap on the CPU


def test_rules_declare_gpu_exactly_when_their_code_uses_one():
    rules = _rules()
    assert len(rules) > 15 and "estimate_depth" in rules and "render_toy_views_" in rules
    wrong = []
    for name, r in sorted(rules.items()):
        if r["script"] is None:
            if r["gpu"] is not None:
                wrong.append(f"{name}: no script but gpu={r['gpu']}")
            continue
        use = gpu_use(REPO / "workflow" / "scripts" / f"{r['script']}.py")
        if use and r["gpu"] != "1":
            wrong.append(f"{name}: uses a GPU when present ({use}) but declares gpu={r['gpu']}")
        if not use and r["gpu"] is not None:
            wrong.append(f"{name}: no torch/Mitsuba code but declares gpu={r['gpu']}")
    assert not wrong, "\n".join(wrong)


def test_mitsuba_bitmap_io_finishes_in_a_one_thread_job(tmp_path):
    """With Dr.Jit's pool at 1 thread, writing a Bitmap never returned (Mitsuba 3.9.1, Dr.Jit 1.5.0): a job
    declared with 1 thread must still write and load bitmaps (fresh process, bounded in time)."""
    code = (
        "import sys, numpy as np\n"
        "from hybridscene.core import threads\n"
        "from hybridscene.render.variant import use_mitsuba\n"
        "threads.set_threads(1)\n"
        "mi = use_mitsuba()\n"
        "path = sys.argv[1]\n"
        "mi.Bitmap(np.full((8, 8, 3), 0.5, np.float32)).write(path)\n"
        "scene = mi.load_dict({'type': 'scene', 'r': {'type': 'rectangle', 'bsdf': {'type': 'diffuse',"
        " 'reflectance': {'type': 'bitmap', 'filename': path}}}})\n"
        "print('ok', len(scene.shapes()))\n")
    res = subprocess.run([sys.executable, "-c", code, str(tmp_path / "t.exr")], capture_output=True, text=True,
                         timeout=120, cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO / "workflow")})
    assert res.returncode == 0 and "ok 1" in res.stdout, res.stderr[-2000:]
