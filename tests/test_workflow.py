"""The Snakemake workflow: lint, config validation, the tiny toy scene end to end, and reruns."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from conftest import REPO

SNAKEMAKE = [sys.executable, "-m", "snakemake", "-s", str(REPO / "Snakefile")]
TARGET = "results/toy_tiny/report/sfm.json"


def snakemake(workdir: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    res = subprocess.run(SNAKEMAKE + ["--directory", str(workdir), *args], capture_output=True, text=True,
                         timeout=1800)
    if check and res.returncode != 0:
        raise AssertionError(f"snakemake {' '.join(args)} failed:\n{res.stdout[-4000:]}\n{res.stderr[-4000:]}")
    return res


def planned_jobs(res: subprocess.CompletedProcess) -> dict[str, int]:
    """Rule -> job count from the 'Job stats' table of a dry run."""
    jobs = {}
    text = res.stdout + res.stderr
    table = text[text.index("Job stats:"):] if "Job stats:" in text else ""
    for line in table.splitlines()[3:]:
        m = re.match(r"^(\w+)\s+(\d+)$", line.strip())
        if m and m.group(1) != "total":
            jobs[m.group(1)] = int(m.group(2))
    return jobs


def test_lint_is_clean(tmp_path):
    res = snakemake(tmp_path, "--lint", check=False)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "Lints for" not in res.stdout + res.stderr, res.stdout + res.stderr


def test_unknown_config_key_is_an_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"sfm": {"max_num_feature": 100}}))
    res = snakemake(tmp_path, "-n", "--configfile", str(REPO / "config/config.yaml"), str(bad), check=False)
    assert res.returncode != 0
    assert "max_num_feature" in res.stdout + res.stderr


def test_dry_run_plans_one_job_per_view(tmp_path):
    res = snakemake(tmp_path, "-n", TARGET)
    jobs = planned_jobs(res)
    # 16 views, every 8th held out: SfM needs the 14 training views only.
    assert jobs["render_toy_view"] == 14 and jobs["run_sfm"] == 1 and jobs["evaluate_sfm"] == 1, jobs


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """Run the tiny toy configuration from capture to the SfM report once per session."""
    workdir = tmp_path_factory.mktemp("tiny")
    snakemake(workdir, "--cores", "2", TARGET)
    return workdir


@pytest.mark.slow
def test_tiny_toy_end_to_end(tiny_run):
    report = json.loads((tiny_run / TARGET).read_text())
    views = json.loads((tiny_run / "results/toy_tiny/capture/views.json").read_text())
    assert report["registered"] == len(views["train"])
    # Measured on this configuration (14 views 320x240, 8 spp): rotation max ~0.47 deg, mean ~0.25 deg,
    # position max ~0.25% of the extent (the default 48-view 640x480 scene reaches 0.04 deg / 0.03%).
    assert report["rotation_error_deg"]["max"] < 1.0
    assert report["rotation_error_deg"]["mean"] < 0.5
    assert report["position_error_fraction"]["max"] < 0.01
    assert report["focal_error_rel"]["max"] < 0.01
    assert report["reprojection_error_px"] < 0.5
    aligned = json.loads((tiny_run / "results/toy_tiny/sfm/cameras_aligned.json").read_text())
    assert {v["name"] for v in aligned["views"]} == set(views["train"] + views["heldout"])


@pytest.mark.slow
def test_parameter_change_reruns_only_dependents(tiny_run, tmp_path):
    res = snakemake(tiny_run, "-n", TARGET)
    assert planned_jobs(res) == {}, "a finished run should plan nothing"
    changed = tmp_path / "changed.yaml"
    changed.write_text(yaml.safe_dump({"sfm": {"max_num_features": 4096}}))
    res = snakemake(tiny_run, "-n", "--configfile", str(REPO / "config/config.yaml"), str(changed), TARGET)
    assert planned_jobs(res) == {"run_sfm": 1, "evaluate_sfm": 1}
