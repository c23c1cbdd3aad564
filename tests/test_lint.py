"""Static checks of the code base (pyflakes errors, style) with ruff."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from conftest import REPO


def test_ruff_is_clean():
    ruff = shutil.which("ruff") or str(REPO / ".venv" / "bin" / "ruff")
    if not shutil.which(ruff):
        pytest.skip("ruff is not installed (pip install -e .[test])")
    res = subprocess.run([ruff, "check", "--select", "E,F,W", "workflow", "tests", "benchmarks"], cwd=REPO,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr


def test_package_does_not_import_stage_scripts_or_snakemake():
    pkg = REPO / "workflow" / "hybridscene"
    for path in pkg.rglob("*.py"):
        text = path.read_text()
        assert "import snakemake" not in text and "from snakemake" not in text, path
        assert "workflow.scripts" not in text and "load_stage" not in text, path
