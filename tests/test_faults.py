"""Faults and determinism: a job killed with SIGKILL mid-run and the same command run again gives the files of
an uninterrupted run (capture, SfM, depth, meshing, texturing); two runs of the tiny toy scene give identical
files; a full disk, a read-only results folder and a missing input stop a stage with one line naming the path
and leave no partial file at a final path; the pipeline never modifies its inputs.

The runs are copies of the session's tiny toy run (conftest.tiny_run) in temporary folders."""

from __future__ import annotations

import csv
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO
from tiny_pipeline import SCENE, TARGETS, compare_runs, result_files, snakemake

from hybridscene.core.errors import PipelineError

LOCAL = ["--workflow-profile", str(REPO / "profiles/local")]
# (family, target: one output of the job, its benchmark file); the job is killed after KILL_AT of the time it
# took in the uninterrupted run, so mid-run. Downstream first: a rerun makes its outputs newer than what
# depends on them, and no later target here depends on an earlier one (no cascade of reruns).
KILLED = [
    ("texturing", f"{SCENE}/mesh/textured.ply", "texture_mesh.tsv"),
    ("meshing", f"{SCENE}/mvs/global_mesh.ply", "mesh_points.tsv"),
    ("depth", f"{SCENE}/mvs/depth_raw/view_001.exr", "estimate_depth/view_001.tsv"),
    ("sfm", f"{SCENE}/sfm/cameras.json", "run_sfm.tsv"),
    ("capture", f"{SCENE}/capture/images/view_008.png", "render_toy_views/view_008-view_015.tsv"),
]
KILL_AT, KILL_MAX_S = 0.5, 20.0  # at half of the job's time, at most 20 s after it started
KILL_ATTEMPTS = 4  # a job that finished before the kill is started and killed again, at half the delay
# What the tiny toy runs read of the repository: the scene descriptions and the configuration.
INPUTS = (REPO / "resources/scenes", REPO / "config/config.yaml")


def checksums(*roots: Path) -> dict[str, str]:
    """relative path -> sha256 of every file under the folders (or of the files) given."""
    out = {}
    for root in roots:
        for p in sorted([root] if root.is_file() else root.rglob("*")):
            if p.is_file():
                out[str(p)] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _descendants(pid: int) -> list[int]:
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    out, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def _job_seconds(workdir: Path, benchmark: str) -> float:
    with open(workdir / SCENE / "benchmarks" / benchmark) as f:
        return float(next(csv.DictReader(f, delimiter="\t"))["s"])


@pytest.fixture(scope="module")
def work(tiny_run, tmp_path_factory):
    """A copy of the tiny toy run (results and Snakemake's metadata), shared by the tests of this module, each
    of which leaves it as it found it."""
    dst = tmp_path_factory.mktemp("faults") / "work"
    shutil.copytree(tiny_run, dst, symlinks=True)
    return dst


@pytest.mark.slow
@pytest.mark.requires_vectorized
@pytest.mark.parametrize("family,target,benchmark", KILLED, ids=[k[0] for k in KILLED])
def test_job_killed_mid_run_then_rerun_equals_uninterrupted(tiny_run, work, family, target, benchmark):
    """SIGKILL to Snakemake and its job (every process of the run at once, as a crash or an OOM kill would),
    then the same command again: it completes, and every file equals the uninterrupted run's."""
    files = result_files(tiny_run)
    inputs = checksums(*INPUTS)
    delay = min(KILL_AT * _job_seconds(tiny_run, benchmark), KILL_MAX_S)
    for _ in range(KILL_ATTEMPTS):
        victims = _kill_mid_job(work, family, target, delay)
        # No partial file at a final path: what the killed job had written there is complete (its other
        # outputs, e.g. the first views of a render batch) or absent.
        present = [f for f in files if (work / f).exists()]
        partial = compare_runs(tiny_run, work, present)
        assert not partial, partial
        if any((work / ".snakemake/incomplete").iterdir()):
            break
        # The job (or the whole run) had finished before the kill: faster than in the uninterrupted run, where it
        # shared the cores with other jobs and compiled Dr.Jit's kernels. The kill tested nothing, so again, earlier.
        snakemake(work, "--unlock", target)
        delay /= 2
    else:
        raise AssertionError(f"the {family} job finished before the kill {KILL_ATTEMPTS} times (last after "
                             f"{delay * 2:.1f} s): Snakemake never had it incomplete")
    assert target not in present or family == "capture", f"{target} written before the kill at {delay:.1f} s"
    # Snakemake's lock outlives a killed run (it cannot tell a stale lock): --unlock, then the same command.
    snakemake(work, "--unlock", target)
    res = snakemake(work, *LOCAL, target)
    assert "Finished job" in res.stdout + res.stderr
    leftovers = [p for p in (work / SCENE).rglob(".*") if ".tmp-" in p.name or ".work-" in p.name]
    assert not leftovers, leftovers
    diffs = compare_runs(tiny_run, work, sorted(set(files) | set(result_files(work))))
    assert not diffs, diffs
    assert checksums(*INPUTS) == inputs
    print(f"\n{family}: killed {len(victims)} processes after {delay:.1f} s, rerun equal in {len(files)} files")


def _kill_mid_job(work: Path, family: str, target: str, delay: float) -> list[int]:
    """Remove ``target``, start the command that makes it and SIGKILL Snakemake and every process below it
    ``delay`` seconds after the job's script started; -> the pids killed ([] when the run had ended)."""
    (work / target).unlink(missing_ok=True)
    proc = subprocess.Popen(_command(work, target), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    started = _wait_for_job(proc, work, family)
    time.sleep(max(0.0, started + delay - time.monotonic()))
    victims = [proc.pid] + _descendants(proc.pid)
    if proc.poll() is not None:  # the run ended before the kill (its job done): nothing killed
        assert proc.returncode == 0, f"snakemake failed (exit {proc.returncode}) before the kill at {delay:.1f} s"
        return []
    for pid in victims:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    proc.wait(30)
    return victims


def _command(workdir: Path, target: str) -> list[str]:
    """The command line of tiny_pipeline.snakemake with the local profile."""
    return [sys.executable, "-m", "snakemake", "-s", str(REPO / "Snakefile"), "--directory", str(workdir),
            *LOCAL, target]


def _wait_for_job(proc: subprocess.Popen, work: Path, family: str, timeout: float = 300) -> float:
    """Wait until Snakemake has started the job (a child process runs its script); -> that moment."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"snakemake ended (exit {proc.returncode}) before the {family} job started")
        for pid in _descendants(proc.pid):
            try:
                cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
            except OSError:
                continue
            if b".snakemake/scripts/" in cmdline:
                return time.monotonic()
        time.sleep(0.2)
    raise AssertionError(f"the {family} job did not start in {timeout} s")


@pytest.mark.slow
@pytest.mark.requires_vectorized
def test_two_runs_give_identical_files(tiny_run, tmp_path):
    """The tiny toy scene run again from scratch in another folder: every file the same (tests/tiny_pipeline.py:
    bytes, EXR pixels, JSON values without timings); the scene description and configuration unchanged."""
    inputs = checksums(*INPUTS)
    snakemake(tmp_path, *LOCAL, *TARGETS)
    files = sorted(set(result_files(tiny_run)) | set(result_files(tmp_path)))
    diffs = compare_runs(tiny_run, tmp_path, files)
    assert not diffs, diffs
    assert checksums(*INPUTS) == inputs
    print(f"\ntwo runs: {len(files)} files compared, all equal")


# ------------------------------------------------------------------------------------------ disks
def _mount_tmpfs(where: Path, options: str) -> None:
    where.mkdir(parents=True, exist_ok=True)
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)], capture_output=True,
                         text=True, check=False)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({(res.stderr or res.stdout).strip()}): needs root and "
                    "CAP_SYS_ADMIN")


@pytest.fixture
def full_disk(tmp_path):
    """A 64 KiB tmpfs, mostly filled: writes of more than a few KiB fail with ENOSPC."""
    where = tmp_path / "full"
    _mount_tmpfs(where, "size=64k")
    try:
        (where / "filler").write_bytes(b"\0" * 48 * 1024)
        yield where
    finally:
        subprocess.run(["umount", str(where)], check=False)


@pytest.fixture
def read_only(tmp_path):
    """A read-only tmpfs with an empty ``results`` folder (root ignores permission bits: chmod would not do)."""
    where = tmp_path / "ro"
    _mount_tmpfs(where, "size=64k")
    (where / "results").mkdir()
    subprocess.run(["mount", "-o", "remount,ro", str(where)], check=True)
    try:
        yield where / "results"
    finally:
        subprocess.run(["umount", str(where)], check=False)


def _writers():
    from hybridscene.core.cameras import Camera, save_cameras
    from hybridscene.core.files import write_json
    from hybridscene.core.image_io import write_exr, write_photo
    from hybridscene.core.mesh_io import Mesh, write_ply

    rng = np.random.default_rng(0)
    noise = rng.random((128, 128), dtype=np.float32)  # incompressible: 64 KiB per channel
    cams = [Camera(f"v{i:04d}", 64, 48, np.eye(3), np.eye(3), rng.random(3)) for i in range(400)]
    return [
        ("exr", "map.exr", lambda p: write_exr(p, {"R": noise, "G": noise[::-1], "B": noise.T})),
        ("png", "photo.png", lambda p: write_photo(p, (rng.random((128, 128, 3)) * 255).astype(np.uint8))),
        ("ply", "mesh.ply", lambda p: write_ply(p, Mesh(rng.random((20000, 3)).astype(np.float32)))),
        ("json", "report.json", lambda p: write_json(p, {"values": rng.random(20000)})),
        ("cameras", "cameras.json", lambda p: save_cameras(p, cams)),
    ]


WRITERS = ["exr", "png", "ply", "json", "cameras"]


@pytest.mark.parametrize("kind", WRITERS)
def test_full_disk_is_one_error_naming_the_file_and_leaves_nothing(full_disk, kind):
    name, write = next((n, w) for k, n, w in _writers() if k == kind)
    final = full_disk / "sub" / name
    with pytest.raises(PipelineError) as e:
        write(final)
    assert str(final) in str(e.value) and "\n" not in str(e.value), str(e.value)
    assert "No space left" in str(e.value) or "write" in str(e.value), str(e.value)
    assert sorted(p.name for p in full_disk.rglob("*") if p.is_file()) == ["filler"]


@pytest.mark.parametrize("kind", WRITERS)
def test_read_only_results_folder_is_one_error_naming_the_file(read_only, kind):
    name, write = next((n, w) for k, n, w in _writers() if k == kind)
    final = read_only / "toy" / name
    with pytest.raises(PipelineError) as e:
        write(final)
    assert str(final) in str(e.value) and "Read-only" in str(e.value), str(e.value)


def _decode(image: Path, linear: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(REPO / "workflow/scripts/decode_image.py"), "--image", str(image),
                           "--linear", str(linear)], capture_output=True, text=True, check=False, timeout=120)


@pytest.fixture
def photo(tmp_path):
    from hybridscene.core.image_io import write_photo

    path = tmp_path / "in" / "view.png"
    write_photo(path, (np.random.default_rng(1).random((96, 128, 3)) * 255).astype(np.uint8))
    return path


def test_stage_on_a_full_disk(full_disk, photo):
    """A stage script (decode_image) writing into a full disk: exit 1, one ``error:`` line naming the output."""
    out = full_disk / "linear" / "view.exr"
    before = checksums(photo)
    res = _decode(photo, out)
    assert res.returncode == 1, res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith(f"error: {out}: ") and "Traceback" not in res.stderr, res.stderr
    assert not out.exists() and not list(out.parent.glob(".*")), list(out.parent.iterdir())
    assert checksums(photo) == before  # the input is untouched


def test_stage_into_a_read_only_results_folder(read_only, photo):
    out = read_only / "toy" / "linear" / "view.exr"
    res = _decode(photo, out)
    assert res.returncode == 1 and "Traceback" not in res.stderr, res.stderr
    assert res.stderr.strip().splitlines()[-1].startswith(f"error: {out}: "), res.stderr


def test_stage_with_a_missing_input(tmp_path):
    missing = tmp_path / "gone" / "view.png"
    out = tmp_path / "linear" / "view.exr"
    res = _decode(missing, out)
    assert res.returncode == 1 and "Traceback" not in res.stderr, res.stderr
    assert res.stderr.strip().splitlines()[-1] == f"error: {missing}: file not found", res.stderr
    assert not out.exists()


def test_killed_writer_leaves_no_temporary_file_behind(tmp_path):
    """A temporary file of a killed writer (its ``finally`` never ran) is removed by the next write of the
    same file, so reruns after kill -9 leave no stray ``.name.tmp-*`` files."""
    from hybridscene.core.files import atomic_path, write_json

    final = tmp_path / "report.json"
    stale = tmp_path / ".report.tmp-deadbeef.json"
    stale.write_text("{")
    other = tmp_path / ".other.tmp-deadbeef.json"  # another file's: left alone
    other.write_text("{")
    write_json(final, {"a": 1})
    assert not stale.exists() and other.exists() and final.read_text().strip().startswith("{")
    with pytest.raises(RuntimeError), atomic_path(final) as tmp:
        tmp.write_text("partial")
        raise RuntimeError("killed")
    assert final.read_text().strip().startswith("{") and "partial" not in final.read_text()
