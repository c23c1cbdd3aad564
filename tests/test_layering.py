"""Shape of the code (docs/conventions.md, "Shape of the code"), checked on the syntax trees of the package.

* Imports go downward only: ``core`` -> ``render`` | ``data`` -> ``geometry`` | ``eval`` (| ``appearance``,
  ``ibr``, ``materials``, ``neural``) -> stage scripts. Packages on one level ("side by side") do not import
  each other; a new subpackage gets a level in ``LEVEL`` before it gets code.
* Nothing in the package imports a stage script or Snakemake (statically or with ``importlib``), and stage
  scripts do not import each other.
* torch and Mitsuba (and the other slow native modules) are imported inside the functions that use them,
  never at module level, so that importing any package module, and starting a stage that needs neither,
  stays fast. Checked statically through the package's own imports and at run time in a fresh interpreter.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO

PKG_ROOT = REPO / "workflow"
PKG = PKG_ROOT / "hybridscene"
SCRIPTS = REPO / "workflow" / "scripts"

# Level of each subpackage of hybridscene (docs/conventions.md): a module may import only subpackages of a lower
# level, plus its own subpackage. ``neural`` is above data and above materials and eval, whose networks, losses
# and metrics it reuses (issue 14).
LEVEL = {"core": 0, "render": 1, "data": 1,
         "geometry": 2, "eval": 2, "appearance": 2, "ibr": 2, "materials": 2, "neural": 3}
# Deliberate exceptions to "side by side packages do not import each other", as (importer, imported).
# Empty today; add a pair here (and a line in docs/conventions.md) rather than work around the check.
SIDEWAYS_OK: set[tuple[str, str]] = set()

# Modules too slow to import (or with global side effects) to be imported at module level anywhere in the
# package. Measured on 2 cores: torch ~1.5 s, mitsuba + drjit ~0.5 s, pycolmap / pymeshlab ~0.3 s each.
HEAVY = {"torch", "torchvision", "mitsuba", "drjit", "pycolmap", "pymeshlab", "xatlas", "pyoidn", "maxflow"}
# Package modules allowed to import a heavy module at module level ({module: {heavy}}). Empty today: a module
# whose every function needs torch (say) may go here, if no stage that does not need torch imports it.
TOP_LEVEL_HEAVY_OK: dict[str, set[str]] = {}


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG_ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _package_of(path: Path, name: str) -> str:
    """The package a relative import of ``path`` is resolved against."""
    return name if path.name == "__init__.py" else name.rpartition(".")[0]


def _imports(tree: ast.AST, path: Path, name: str | None):
    """(imported module name, line, top_level) for every import in ``tree``; relative imports resolved
    against ``name`` (None: a script, no relative imports). ``from a import b`` yields ``a`` and ``a.b``
    (``b`` may be a module). ``importlib.import_module("x")`` / ``__import__("x")`` with a constant yield x."""
    top_nodes = set()

    def collect_top(nodes):
        # Module level, including inside if / try / with at module level (but not inside def or class).
        for n in nodes:
            top_nodes.add(id(n))
            for field in ("body", "orelse", "finalbody", "handlers"):
                sub = getattr(n, field, None)
                if isinstance(sub, list) and not isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                                    ast.ClassDef)):
                    collect_top(sub)

    collect_top(tree.body)
    for node in ast.walk(tree):
        top = id(node) in top_nodes
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, node.lineno, top
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                assert name is not None, f"{path}:{node.lineno}: relative import outside the package"
                base = _package_of(path, name).split(".")
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            yield mod, node.lineno, top
            for a in node.names:
                if a.name != "*":
                    yield f"{mod}.{a.name}", node.lineno, top
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            f = node.func
            fname = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
            if fname in ("import_module", "__import__"):
                yield node.args[0].value, node.lineno, False


def _parse(path: Path) -> ast.AST:
    return ast.parse(path.read_text(), filename=str(path))


PACKAGE_FILES = sorted(PKG.rglob("*.py"))
MODULES = {_module_name(p): p for p in PACKAGE_FILES}
SCRIPT_FILES = sorted(SCRIPTS.glob("*.py"))


def _subpackage(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "hybridscene" else None


def _all_imports():
    for name, path in MODULES.items():
        for mod, line, top in _imports(_parse(path), path, name):
            yield name, path, mod, line, top


def test_every_subpackage_has_a_level():
    subs = {p.relative_to(PKG).parts[0] for p in PACKAGE_FILES if len(p.relative_to(PKG).parts) > 1}
    missing = sorted(subs - set(LEVEL))
    assert not missing, f"subpackages without a level in LEVEL (docs/conventions.md 'Shape of the code'): {missing}"


def test_imports_go_downward_only():
    bad = []
    for name, path, mod, line, _ in _all_imports():
        if not mod.startswith("hybridscene."):
            continue
        src, dst = _subpackage(name), _subpackage(mod)
        if src is None or dst is None or dst not in LEVEL or src == dst:
            continue  # hybridscene/__init__.py, or a module importing its own subpackage
        if LEVEL.get(src, -1) > LEVEL[dst]:
            continue
        if LEVEL.get(src) == LEVEL[dst] and (src, dst) in SIDEWAYS_OK:
            continue
        how = "side by side" if LEVEL.get(src) == LEVEL[dst] else "upward"
        bad.append(f"{path.relative_to(REPO)}:{line}: {src} imports {mod} ({how})")
    assert not bad, "imports against the layering:\n" + "\n".join(bad)


def test_package_top_module_imports_nothing_of_its_own():
    """``import hybridscene`` must stay free (the stage scripts import subpackages directly)."""
    tree = _parse(PKG / "__init__.py")
    assert not [m for m, _, _ in _imports(tree, PKG / "__init__.py", "hybridscene")]


def test_package_does_not_import_stage_scripts_or_snakemake():
    stems = {p.stem for p in SCRIPT_FILES}
    bad = []
    for name, path, mod, line, _ in _all_imports():
        root = mod.split(".")[0]
        if root == "snakemake" or root in stems or mod.startswith(("workflow.scripts", "scripts.")) \
                or root.startswith("stage_") or root == "conftest":
            bad.append(f"{path.relative_to(REPO)}:{line}: imports {mod}")
    for path in PACKAGE_FILES:  # the test helper that loads scripts from their files
        if "load_stage" in path.read_text():
            bad.append(f"{path.relative_to(REPO)}: uses load_stage")
    assert not bad, "\n".join(bad)


def test_stage_scripts_import_only_the_package_not_each_other():
    stems = {p.stem for p in SCRIPT_FILES}
    bad = []
    for path in SCRIPT_FILES:
        for mod, line, _ in _imports(_parse(path), path, None):
            root = mod.split(".")[0]
            if root in stems:
                bad.append(f"{path.relative_to(REPO)}:{line}: imports the stage script {mod}")
    assert not bad, "\n".join(bad)


def _top_level_graph() -> dict[str, set[str]]:
    """module -> modules it imports at module level (package modules and heavy roots). Importing
    ``hybridscene.a.b`` also runs ``hybridscene.a/__init__``."""
    graph: dict[str, set[str]] = {}
    for name, path in MODULES.items():
        deps = set()
        for mod, _, top in _imports(_parse(path), path, name):
            if not top:
                continue
            root = mod.split(".")[0]
            if root in HEAVY:
                deps.add(root)
            elif root == "hybridscene":
                parts = mod.split(".")
                for i in range(1, len(parts) + 1):  # parents are imported first
                    if ".".join(parts[:i]) in MODULES:
                        deps.add(".".join(parts[:i]))
        graph[name] = deps - {name}
    return graph


def _heavy_closure(graph: dict[str, set[str]], start: str) -> dict[str, list[str]]:
    """Heavy modules reached from ``start`` through module-level imports -> one import chain to each."""
    seen, stack, found = {start}, [[start]], {}
    while stack:
        chain = stack.pop()
        for dep in sorted(graph.get(chain[-1], ())):
            if dep in HEAVY:
                found.setdefault(dep, chain + [dep])
            elif dep not in seen:
                seen.add(dep)
                stack.append(chain + [dep])
    return found


def test_heavy_modules_not_imported_at_module_level():
    graph = _top_level_graph()
    bad = []
    for name in sorted(MODULES):
        allowed = TOP_LEVEL_HEAVY_OK.get(name, set())
        for heavy, chain in sorted(_heavy_closure(graph, name).items()):
            if heavy not in allowed:
                bad.append(f"import {name} imports {heavy}: {' -> '.join(chain)}")
    assert not bad, "module-level imports of slow modules (import them in the function that needs them):\n" \
        + "\n".join(bad)


def test_scripts_import_heavy_modules_only_where_needed():
    """A stage script imports torch / Mitsuba (directly or through the package) only in its functions; its
    imports at module level are what ``--help`` costs."""
    graph = _top_level_graph()
    bad = []
    for path in SCRIPT_FILES:
        for mod, line, top in _imports(_parse(path), path, None):
            if not top:
                continue
            root = mod.split(".")[0]
            if root in HEAVY:
                bad.append(f"{path.relative_to(REPO)}:{line}: imports {mod} at module level")
            elif mod in MODULES:
                for heavy, chain in _heavy_closure(graph, mod).items():
                    if heavy not in TOP_LEVEL_HEAVY_OK.get(mod, set()):
                        bad.append(f"{path.relative_to(REPO)}:{line}: {' -> '.join(chain)}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("heavy", ["torch", "mitsuba"])
def test_importing_the_whole_package_loads_neither_torch_nor_mitsuba(heavy):
    """The run-time counterpart of the static checks (catches third-party modules that pull them in)."""
    mods = [m for m in sorted(MODULES) if heavy not in TOP_LEVEL_HEAVY_OK.get(m, set())]
    code = ("import importlib, sys\n"
            f"for m in {mods!r}:\n"
            "    importlib.import_module(m)\n"
            f"    if {heavy!r} in sys.modules:\n"
            "        print(m); break\n")
    res = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=300,
                         env={**os.environ, "PYTHONPATH": str(PKG_ROOT)})
    assert res.returncode == 0, res.stderr[-2000:]
    assert not res.stdout.strip(), f"importing {res.stdout.strip()} loads {heavy}"
