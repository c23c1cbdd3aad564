"""The workflow on SLURM (profiles/slurm, snakemake-executor-plugin-slurm) on a real single-node cluster
started on localhost (tests/local_slurm.py), against a local run; the rules' resources that the profile maps;
the README's table of them.

``python tests/test_slurm.py`` prints the README's resources table from the rules."""

from __future__ import annotations

import re
import shutil
import tempfile
import warnings
from pathlib import Path

import pytest
import yaml
from conftest import REPO
from tiny_pipeline import SCENE, compare_runs, result_files, snakemake

import local_slurm

SLURM_TARGETS = [f"{SCENE}/report/sfm.json", f"{SCENE}/mvs/cameras.json"]
BATCHED = re.compile(r"^render_toy_views_.+_\d{3}$")  # one rule per scene and batch of views


def rule_resources() -> dict[str, dict]:
    """rule -> {"threads", "mem_mb", "runtime", "gpu"} as the rules declare them (None where not declared),
    read from the workflow by Snakemake's API; the batched render rules are one entry,
    ``render_toy_views_<scene>_<batch>``, with runtime per view."""
    from snakemake.api import SnakemakeApi
    from snakemake.settings.types import OutputSettings, ResourceSettings

    rules = {}
    with tempfile.TemporaryDirectory() as work, SnakemakeApi(OutputSettings()) as api:
        workflow = api.workflow(snakefile=REPO / "Snakefile", resource_settings=ResourceSettings(),
                                workdir=Path(work))._workflow  # the API has no public list of rules
        for rule in workflow.rules:
            if rule.name == "all":
                continue
            res = {k: getattr(v, "value", v) for k, v in rule.resources.items()
                   if k in ("_cores", "mem_mb", "runtime", "gpu")}
            entry = {"threads": res.get("_cores"), "mem_mb": res.get("mem_mb"), "runtime": res.get("runtime"),
                     "gpu": res.get("gpu", 0)}
            name = rule.name
            if BATCHED.match(name):
                name = "render_toy_views_<scene>_<batch>"
                entry["runtime"] = f"{entry['runtime'] // len(rule.params.view)} per view"
            rules[name] = entry
    return dict(sorted(rules.items()))


def resources_table(rules: dict[str, dict]) -> str:
    lines = ["| rule | threads | mem_mb | runtime (min) | gpu |", "| --- | --- | --- | --- | --- |"]
    for name, r in rules.items():
        lines.append(f"| {name} | {r['threads']} | {r['mem_mb']} | {r['runtime']} | {r['gpu']} |")
    return "\n".join(lines)


@pytest.fixture(scope="module")
def rules():
    return rule_resources()


def test_every_rule_declares_what_the_profile_maps(rules):
    missing = [f"{name}: {k}" for name, r in rules.items() for k in ("mem_mb", "runtime") if r[k] is None]
    assert not missing, missing
    assert all(r["gpu"] in (0, 1) for r in rules.values()), rules
    assert rules["estimate_depth"] == {"threads": 2, "mem_mb": 4000, "runtime": 10, "gpu": 1}


def test_profiles_are_valid_snakemake_profiles():
    slurm = yaml.safe_load((REPO / "profiles/slurm/config.yaml").read_text())
    assert slurm["executor"] == "slurm" and slurm["rerun-incomplete"] is True
    local = yaml.safe_load((REPO / "profiles/local/config.yaml").read_text())
    assert local["resources"] == {"gpu": 1} and local["rerun-incomplete"] is True
    with tempfile.TemporaryDirectory() as work:  # snakemake reads the profile: a dry run with it plans jobs
        res = snakemake(Path(work), "--workflow-profile", str(REPO / "profiles/local"), "-n", SLURM_TARGETS[0])
        assert "run_sfm" in res.stdout + res.stderr


def test_readme_table_of_resources_is_the_rules(rules):
    """Each row of the README's table says what its rule declares (a rule missing from it is a warning)."""
    readme = (REPO / "README.md").read_text()
    table = resources_table(rules).splitlines()
    rows = {line.split("|")[1].strip(): line for line in readme.splitlines()
            if line.startswith("| ") and line.count("|") == 6}
    assert table[0] in rows.values(), "no resources table in README.md (python tests/test_slurm.py prints it)"
    wrong = [f"README: {rows[name]!r}, rules: {line!r}" for name, line in zip(rules, table[2:])
             if name in rows and rows[name] != line]
    assert not wrong, "\n".join(wrong) + "\n(python tests/test_slurm.py prints the table)"
    missing = [name for name in rules if name not in rows]
    if missing:
        warnings.warn(f"rules missing from README's resources table: {', '.join(missing)}")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A running local SLURM cluster, stopped after the module; skipped, with the reason printed, when its
    daemons cannot start here."""
    root = Path(tempfile.mkdtemp(prefix="slurm-", dir="/tmp"))  # short path: the munge socket's limit
    try:
        c = local_slurm.start(root)
    except local_slurm.SlurmUnavailable as e:
        print(f"\nlocal SLURM cluster not started: {e}")
        pytest.skip(f"no local SLURM cluster: {str(e).splitlines()[0]}")
    yield c
    c.stop()
    shutil.rmtree(root, ignore_errors=True)


def test_local_cluster_runs_a_batch_job_with_a_gpu(cluster, tmp_path):
    out = tmp_path / "job.out"
    res = cluster.run("sbatch", "--parsable", "--wait", "--gpus=1", "--mem=100", "-t", "1", "-o", str(out),
                      "--wrap", "srun hostname; echo gpus=$CUDA_VISIBLE_DEVICES", timeout=60)
    assert res.returncode == 0, res.stdout + res.stderr
    assert out.read_text().split() == [cluster.run("hostname").stdout.strip(), "gpus=0"]


@pytest.mark.slow
@pytest.mark.requires_vectorized
def test_tiny_toy_through_slurm_equals_the_local_run(cluster, tiny_run, tmp_path):
    """Capture, SfM and the metric cameras of the tiny toy scene, each job a SLURM job of the profile's
    executor; every file (logs and timings aside) the same as in the local run: the same bytes, or for
    EXR the same pixels and for JSON the same values without timing keys (tests/tiny_pipeline.py)."""
    work = tmp_path / "slurm"
    work.mkdir()
    res = snakemake(work, "--workflow-profile", str(REPO / "profiles/slurm"), "--jobs", "2",
                    "--slurm-status-command", "squeue", "--slurm-init-seconds-before-status-checks", "2",
                    "--latency-wait", "5", *SLURM_TARGETS, env=cluster.env, timeout=3600)
    log = res.stdout + res.stderr
    submitted = re.findall(r"submitted with SLURM jobid (\d+)", log)
    steps = re.findall(r"(\d+) of (\d+) steps \(100%\) done", log)
    # Every job of the DAG (scene, build, 2 render batches, sfm, evaluation, metric cameras) went through SLURM.
    assert steps and len(submitted) == int(steps[-1][1]) >= 7, log[-3000:]
    files = result_files(work)
    assert len(files) > 40 and f"{SCENE}/sfm/cameras.json" in files
    print(f"\nSLURM jobs {len(submitted)}, files compared {len(files)}")
    diffs = compare_runs(tiny_run, work, files)
    assert not diffs, diffs


if __name__ == "__main__":
    print(resources_table(rule_resources()))
