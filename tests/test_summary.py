"""report/summary.{json,md} (issue 12, part 3): benchmark totals per stage, report figures against goals."""

from __future__ import annotations

import json

from hybridscene.eval.summary import benchmark_totals, markdown, summarize_scene

HEADER = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"


def _tsv(path, s, rss):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(HEADER + f"{s}\t0:00:01\t{rss}\t1\t1\t1\t0\t0\t0\t{s}\n")


def test_benchmarks_sum_per_stage_and_prefix_rules(tmp_path):
    b = tmp_path / "benchmarks"
    _tsv(b / "run_sfm.tsv", 10.0, 200.0)
    _tsv(b / "estimate_depth" / "v0.tsv", 3.0, 500.0)
    _tsv(b / "estimate_depth" / "v1.tsv", 4.0, 700.0)
    _tsv(b / "render_toy_views_toy_0.tsv", 5.0, 100.0)
    _tsv(b / "render_toy_views_toy_1.tsv", 6.0, 90.0)
    (b / "broken.tsv").write_text(HEADER + "NA\tNA\tNA\tNA\tNA\tNA\tNA\tNA\tNA\tNA\n")
    t = benchmark_totals(b, ("estimate_depth", "run_sfm"))
    assert t["jobs"] == 3 and t["seconds"] == 17.0 and t["max_rss_mb"] == 700.0
    assert benchmark_totals(b, ("render_toy_view*",))["seconds"] == 11.0
    assert benchmark_totals(b, ("rerender", "broken"))["jobs"] == 0


def test_scene_summary_figures_and_goals(tmp_path):
    r = tmp_path / "report"
    r.mkdir()
    (r / "sfm.json").write_text(json.dumps({"registered": 5, "total": 5, "rotation_error_deg": {"max": 0.05},
                                            "position_error_fraction": {"max": 0.001}}))
    (r / "mvs.json").write_text(json.dumps({"mesh": {"fscore": 0.7}}))
    (r / "texture.json").write_text(json.dumps({"views": {}}))  # lacks "mean"
    (r / "rerender.json").write_text(json.dumps({"worst": {"speedup": 4.0, "psnr_loss_db": 0.5},
                                                 "goal": {"met_all": True}}))
    (r / "ibr.json").write_text(json.dumps({"inputs": {"raw": {"goals": {"a": True, "b": False}}}}))
    _tsv(tmp_path / "benchmarks" / "run_sfm.tsv", 12.0, 300.0)
    s = {row["stage"]: row for row in summarize_scene(tmp_path)["stages"]}
    assert s["sfm"]["goal_met"] is True and s["sfm"]["seconds"] == 12.0
    assert s["mvs"]["goal_met"] is False and "0.700" in s["mvs"]["figure"]
    assert s["texture"]["figure"] == "report lacks 'mean'"
    assert s["harmonization"]["figure"] == "not run" and s["harmonization"]["goal_met"] is None
    assert s["ibr"]["goal_met"] is False and s["rerender"]["goal_met"] is True
    md = markdown(summarize_scene(tmp_path))
    assert md.count("\n| ") == 2 + len(s) and "NOT met" in md  # header, rule, one line per stage
