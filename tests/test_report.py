"""The one HTML report (issue 12, part 3): Snakemake's report of a scene over what exists
(``snakemake --report results/<scene>/report.html results/<scene>/report/contents.md``, rules/report.smk), opened as a
page in headless Chromium (tests/headless_chromium.py): it loads without console errors, shows a page that is not
blank, and every image it lists loads; its categories, captions and studies (hybridscene.eval.report_files). Once
over stand-ins of every family's files (no pipeline run), once over the tiny toy scene's run (slow)."""

from __future__ import annotations

import io
import json
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO
from headless_chromium import Page, chromium_path
from tiny_pipeline import SCENE, snakemake

from hybridscene.core.errors import PipelineError
from hybridscene.eval import report_files
from hybridscene.eval.report_files import CATEGORIES, STUDIES

CHROMIUM = chromium_path()
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="no chromium on the PATH (bash bootstrap.sh chromium installs Debian's; or set CHROMIUM)")
CONTENTS = f"{SCENE}/report/contents.md"
APP_READY = "typeof app !== 'undefined' && typeof results !== 'undefined' && document.querySelector('nav') !== null"


def embedded(html_text: str, name: str) -> dict:
    """The JSON object the report's page keeps in ``var <name> = {...};`` (results, categories)."""
    m = re.search(rf"var {name} = (\{{.*?\}});\n", html_text)
    assert m, f"no {name} in the report"
    return json.loads(m.group(1))


def not_blank(png: bytes) -> str | None:
    """None when a screenshot shows something: several colours, spread. Else why it looks blank."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.float64)
    colours = len(np.unique(img.reshape(-1, 3)[::7], axis=0))
    if img.std() < 5 or colours < 16:
        return f"blank screenshot: std {img.std():.2f}, {colours} colours"
    return None


# Studies and contents (no browser, no run).
def test_study_files_are_found_once_and_sorted(tmp_path):
    scene, dataset = tmp_path / "scene", tmp_path / "dataset"
    for folder, names in ((scene, ["benchmark_sfm.md", "benchmark_sfm.png", "benchmark_sfm.json", "notes.md"]),
                          (dataset, ["benchmark_dataset.md", "benchmark_sfm.md"])):
        folder.mkdir()
        for n in names:
            (folder / n).write_text(n)
    curves = tmp_path / "materials_ours_curves.png"
    curves.write_text("png")
    files = report_files.study_files([scene, dataset, tmp_path / "missing"], [curves, tmp_path / "gone.png"])
    assert [f.name for f in files] == ["benchmark_dataset.md", "benchmark_sfm.md", "benchmark_sfm.png",
                                       "materials_ours_curves.png"]
    assert files[1].parent == scene  # the first folder's wins
    copied = report_files.collect_studies(files, tmp_path / "out")
    assert copied == [f.name for f in files] and (tmp_path / "out/benchmark_sfm.md").read_text() == "benchmark_sfm.md"


def test_collect_studies_refuses_two_of_a_name_and_other_files(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    for d in ("a", "b"):
        (tmp_path / d / "benchmark_mvs.md").write_text("x")
    with pytest.raises(PipelineError, match="two studies named benchmark_mvs.md"):
        report_files.collect_studies([tmp_path / "a/benchmark_mvs.md", tmp_path / "b/benchmark_mvs.md"], tmp_path / "o")
    (tmp_path / "benchmark_mvs.json").write_text("{}")
    with pytest.raises(PipelineError, match="benchmark_mvs.json: a study is a .md table or a .png plot"):
        report_files.collect_studies([tmp_path / "benchmark_mvs.json"], tmp_path / "o")


def test_every_study_has_a_family_category():
    assert {report_files.study_category(s) for s in STUDIES} <= set(CATEGORIES.values())
    assert report_files.study_category("benchmark_mesh") == "MVS and meshing"
    assert report_files.study_category("materials_ours_curves") == "Materials"
    assert report_files.study_category("benchmark_new_thing") == "Other studies"


def test_contents_lists_found_and_missing(tmp_path):
    scene = tmp_path / "toy"
    (scene / "report").mkdir(parents=True)
    (scene / "report/sfm.json").write_text("{}")
    c = report_files.contents(scene, ["benchmark_sfm.md", "benchmark_sfm.png"], ["results/toy/atlas.exr"])
    found = {s["stage"]: s["found"] for s in c["stages"]}
    assert found["sfm"] and not found["mvs"] and not found["rerender"]
    missing = {m["study"]: m["command"] for m in c["studies"]["missing"]}
    assert "benchmark_sfm" not in missing
    assert missing["benchmark_capture"] == "python benchmarks/capture_sfm.py --scene toy --part capture"
    md = report_files.contents_markdown(c)
    assert "| sfm | report/sfm.json | yes |" in md and "| mvs | report/mvs.json | not run |" in md
    assert "- results/toy/atlas.exr" in md


def test_every_report_flag_has_a_caption_and_a_category():
    """Each output flagged with report(...) names a caption file that exists and a category of the families (or a
    function of the wildcards); the front page exists. Snakemake itself would only fail when writing a report."""
    from snakemake.api import SnakemakeApi
    from snakemake.io import get_flag_value, is_flagged
    from snakemake.settings.types import OutputSettings, ResourceSettings

    flagged = {}
    with tempfile.TemporaryDirectory() as work, SnakemakeApi(OutputSettings()) as api:
        workflow = api.workflow(snakefile=REPO / "Snakefile", resource_settings=ResourceSettings(),
                                workdir=Path(work))._workflow
        assert Path(str(workflow.report_text.get_path_or_uri(secret_free=True))).is_file()
        for rule in workflow.rules:
            for f in rule.output:
                if is_flagged(f, "report"):
                    flagged[f"{rule.name}: {f}"] = get_flag_value(f, "report")
    assert len(flagged) >= 25, sorted(flagged)
    for name, r in flagged.items():
        assert r.caption is not None, name
        assert Path(str(r.caption.get_path_or_uri(secret_free=True))).is_file(), name
        assert callable(r.category) or r.category in CATEGORIES.values(), name
    # the outputs people read, as the issue lists them, are flagged
    for rule in ("evaluate_texture", "evaluate_harmonization", "evaluate_ibr", "merge_materials", "report_materials",
                 "report_dataset", "rerender", "report_rerender", "summarize_scene", "report_contents"):
        assert any(k.startswith(f"{rule}: ") for k in flagged), rule
    assert not [k for k in flagged if k.endswith(".json") or k.endswith(".exr")], "JSON and EXR are not for people"


# Every family: a report over stand-in files (no pipeline run).
FAKE = "results/toy_tiny"  # the stand-in scene: the tiny toy's views; the dataset section's configurations
STAND_IN_CONFIG = ["evaluate_materials={weights: trained}"]  # the evaluation's networks: results/models/materials/


def _png(path: Path, colour: tuple[int, int, int], size=(48, 32)):
    """A small PNG with a gradient in ``colour`` (not blank)."""
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    ramp = np.linspace(0.2, 1.0, size[0])[None, :, None] * np.asarray(colour)[None, None, :]
    Image.fromarray(np.broadcast_to(ramp, (size[1], size[0], 3)).astype(np.uint8)).save(path)


def stand_in_results(work: Path) -> dict[str, list[str]]:
    """Stand-ins (small PNGs, Markdown tables, empty JSON) for every file people read of the tiny toy scene, of its
    training dataset and of the example edits, as if every stage had run, in ``work``; the SfM cameras (the
    checkpoint that per-view rules read) and the config folder (the edits) as the rules need them. -> {"images":
    paths, "tables": paths, "other": paths} of the flagged files."""
    import yaml

    from hybridscene.data.scenes import scene_views
    from hybridscene.render.edits import load_edit, path_frames, view_names

    (work / "config").symlink_to(REPO / "config")
    config = yaml.safe_load((REPO / "config/config.yaml").read_text())
    scene_cfg = dict(config["scenes"]["toy_tiny"], description=str(REPO / config["scenes"]["toy_tiny"]["description"]))
    train, heldout = scene_views(scene_cfg)
    r, ds = work / FAKE, work / "results" / config["train_materials"]["dataset"]
    (r / "sfm").mkdir(parents=True)
    (r / "sfm/cameras.json").write_text(json.dumps({"views": [{"name": v} for v in train]}))
    images = [f"report/texture_previews/{v}.png" for v in heldout]
    images += [f"report/texture_harmonized_previews/{v}.png" for v in heldout]
    # not harmonize/vd_texture.png: its rule's inputs wait for the SfM checkpoint, which the stand-ins leave
    # incomplete, so Snakemake plans that job later and the report does not see it (a real run: test below)
    images += ["report/harmonize.png", "report/ibr.png", "report/materials.png"]
    images += [f"ibr/{i}/hybrid/{v}_mask.png" for i in config["evaluate_ibr"]["inputs"] for v in heldout]
    images += [f"report/atlas_previews/{m}.png" for m in ("diffuse", "specular", "roughness", "coverage")]
    images += [f"report/materials/toy_tiny_{k}.png" for k in ("atlas", "views", "rerender")]
    videos = []
    for e in config["rerender"]["edits"]:
        edit = load_edit(REPO / f"config/edits/{e}.yaml")
        images += [f"rerender/{e}/{v}.png" for v in view_names(edit)]
        videos += [f"rerender/{e}/path.mp4"] if path_frames(edit) else []
    tables = [f"report/{t}.md" for t in ("harmonize", "ibr", "materials", "rerender", "summary", "contents")]
    images = [str(r / p) for p in images] + [str(ds / f"report/{p}") for p in
                                             ["dataset.png", "dataset_contact.png", "materials.png"] +
                                             [f"materials/{c}_{k}.png" for c in config["evaluate_materials"]
                                              ["configurations"] for k in ("atlas", "views", "rerender")]]
    # the material evaluation's networks: trained ones (STAND_IN_CONFIG)
    models = work / "results/models/materials"
    for m in ("ours", "no_rp"):
        (models / m).mkdir(parents=True)
        (models / m / "weights.pt").write_bytes(b"")
        (models / m / "report.json").write_text("{}")
    images += [str(models / m / "curves.png") for m in ("ours", "no_rp")]
    studies = r / "report/studies"  # as report_contents copies them: one study of a family without other figures
    images += [str(studies / f"{s}.png") for s in ("benchmark_capture", "benchmark_sfm", "benchmark_mesh")]
    tables = [str(r / t) for t in tables] + [str(ds / "report/materials.md"), str(studies / "benchmark_mesh.md")]
    other = [str(r / v) for v in videos]
    for i, p in enumerate(images):
        _png(Path(p), ((60 * i) % 255, (110 + 40 * i) % 255, (200 + 70 * i) % 255))
    for p in tables:
        Path(p).parent.mkdir(parents=True, exist_ok=True)
        Path(p).write_text(f"# {Path(p).stem}\n\n| method | PSNR |\n| --- | --- |\n| ours | 30.0 |\n")
    for p in other:
        Path(p).write_bytes(b"\0\0\0\x18ftypmp42")
    # the reports and results whose jobs the report covers
    for rep in ("sfm", "mvs", "texture", "harmonize", "ibr", "materials", "rerender"):
        (r / f"report/{rep}.json").write_text("{}")
    (r / "atlas.exr").write_bytes(b"")
    for rep in ("dataset", "materials"):
        (ds / f"report/{rep}.json").write_text("{}")
    return {"images": images, "tables": tables, "other": other}


def test_report_of_every_family(tmp_path):
    """With a stand-in for every file people read (as if every stage had run), ``snakemake --report`` writes the
    report: every caption renders (the tables' text in them), every family has its category, and the report lists
    exactly the flagged files; in headless Chromium (where there is one) the page loads without errors."""
    work = tmp_path / "work"
    work.mkdir()
    files = stand_in_results(work)
    html = work / "report.html"
    res = snakemake(work, "--report", str(html), f"{FAKE}/report/contents.md", "--config", *STAND_IN_CONFIG)
    assert html.is_file(), res.stdout[-3000:] + res.stderr[-3000:]
    text = html.read_text()
    listed = embedded(text, "results")
    expected = {str(Path(p).relative_to(work)) for k in files.values() for p in k}
    assert set(listed) == expected, (sorted(set(listed) - expected), sorted(expected - set(listed)))
    categories = embedded(text, "categories")
    assert set(CATEGORIES.values()) == set(categories), categories
    for key, entry in listed.items():
        assert entry["caption"], key
        if key.endswith(".md"):
            assert "| ours | 30.0 |" in entry["caption"], key
    if CHROMIUM is None:
        pytest.skip("report written and checked; no chromium for the page (bash bootstrap.sh chromium)")
    shown = check_page(html, {k for k in listed if k.endswith(".png")})
    assert shown == len(files["images"])


def check_page(html: Path, images: set[str], timeout: float = 120) -> int:
    """Open the report ``html`` in headless Chromium as a reader would: the front page is not blank, the report
    lists exactly ``images`` as its figures, each one opened shows (the first one's screenshot is not blank) and
    has loaded, Snakemake's runtime statistics draw, and no console error or uncaught exception happened on the
    way. -> the number of figures shown."""
    with Page.open(CHROMIUM, html.as_uri(), timeout=timeout, width=1000, height=700) as page:
        page.wait_for(APP_READY)
        page.settle(1.0)
        assert not_blank(page.screenshot()) is None
        listed = page.evaluate("Object.fromEntries(Object.entries(results).map(([k, v]) => [k, v.mime_type]))")
        assert {k for k, mime in listed.items() if mime.startswith("image/")} == images, listed
        shown = 0
        for key in sorted(images):  # open each figure (the result's view), wait for it to load
            page.evaluate(f"app.setView({{content: 'img', contentPath: results[{key!r}].data_uri, "
                          f"resultPath: {key!r}}})")
            size = page.wait_for(f"(() => {{ const i = [...document.images].find(i => i.src === results[{key!r}]"
                                 ".data_uri); return i && i.complete && i.naturalWidth > 0 && "
                                 "[i.naturalWidth, i.naturalHeight]; })()", timeout=30)
            assert size[0] >= 16 and size[1] >= 16, (key, size)
            if not shown:  # a screenshot costs seconds on a loaded machine: the first figure's
                assert not_blank(page.screenshot()) is None, key
            shown += 1
        page.evaluate("app.setView({content: 'stats'})")
        assert page.wait_for("document.querySelectorAll('#runtimes svg, #runtimes canvas').length", timeout=30)
        page.settle(0.5)
        assert not_blank(page.screenshot()) is None, "statistics"
        assert not page.errors, page.errors
    return shown

@needs_chromium
def test_page_checks_see_errors_and_images(tmp_path):
    """The checks themselves: a console error and an uncaught exception are seen; an image loads; a white page is
    blank and a drawn one is not."""
    page_file = tmp_path / "page.html"
    page_file.write_text(
        "<html><body style='margin:0;background:#fff'><canvas id=c width=300 height=200></canvas>"
        "<img id=i src='data:image/png;base64,iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQDwAE"
        "hQGAhKmMIQAAAABJRU5ErkJggg=='><script>console.error('boom');"
        " setTimeout(() => { throw new Error('late') }, 10);</script></body></html>")
    with Page.open(CHROMIUM, page_file.as_uri(), width=400, height=300) as page:
        assert page.evaluate("document.getElementById('i').complete && document.getElementById('i').naturalWidth") == 1
        page.settle(0.5)
        assert "console.error: boom" in page.errors and any("late" in e for e in page.errors), page.errors
        assert not_blank(page.screenshot())  # white
        page.evaluate("(() => { const g = document.getElementById('c').getContext('2d');"
                      " for (let i = 0; i < 300; i += 3) { g.fillStyle = `hsl(${i}, 80%, 50%)`;"
                      " g.fillRect(i, 0, 3, 200); } })()")
        assert not_blank(page.screenshot()) is None


@pytest.fixture(scope="module")
def tiny_report(tiny_run, tmp_path_factory):
    """A copy of the tiny toy run (results and Snakemake's metadata) with its report written: contents.md (and the
    summary) built, then ``snakemake --report``. -> (work folder, report path)."""
    work = tmp_path_factory.mktemp("report") / "work"
    shutil.copytree(tiny_run, work, symlinks=True)
    snakemake(work, "--cores", "1", CONTENTS)
    html = work / SCENE / "report.html"
    res = snakemake(work, "--report", str(html), CONTENTS)
    assert html.is_file(), res.stdout + res.stderr
    return work, html


@pytest.mark.slow
@pytest.mark.requires_vectorized
@needs_chromium
def test_tiny_report_opens_as_a_page(tiny_report):
    """The tiny toy scene's report in headless Chromium: no console errors; the front page is not blank; it lists
    every figure of the run (the texture previews of the held-out views, the shipped networks' training curves)
    and each one loads and shows; the summary's table is in its description; Snakemake's runtime statistics
    draw."""
    work, html = tiny_report
    previews = sorted((work / SCENE / "report/texture_previews").glob("*.png"))
    assert len(previews) == 2  # the held-out views of toy_tiny
    expected_images = {f"{SCENE}/report/texture_previews/{p.name}" for p in previews} | {
        f"{SCENE}/report/studies/{p.name}" for p in (REPO / "resources/models").glob("materials_*_curves.png")}
    assert check_page(html, expected_images) == len(expected_images)
    text = html.read_text()
    listed = embedded(text, "results")
    assert {f"{SCENE}/report/summary.md", f"{SCENE}/report/contents.md"} <= set(listed), sorted(listed)
    categories = embedded(text, "categories")
    assert {"Summary", "Texture", "Materials"} <= set(categories), categories
    caption = listed[f"{SCENE}/report/summary.md"]["caption"]
    assert "time, memory and accuracy per stage" in caption and "| texture |" in caption, caption[:500]
