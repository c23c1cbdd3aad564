# The one HTML report of a scene (issue 12, part 3), Snakemake's own, over what exists:
#   snakemake --cores 2 results/<scene>/report/contents.md
#   snakemake --report results/<scene>/report.html results/<scene>/report/contents.md
# Snakemake's report covers the jobs behind its targets, and each of their report-flagged outputs must exist, so
# the target is this rule's contents.md, whose inputs are the scene's results that exist when it is planned
# (hybridscene.eval.report_files): the summary, the results no stage report depends on, and the studies of
# benchmarks/*.py (copied into report/studies/ so that the report can show them). Helpers: rules/common.smk.


rule report_contents:
    input:
        summary="results/{scene}/report/summary.md",
        study_files=report_studies,
        roots=existing_report_roots,
    output:
        contents=report("results/{scene}/report/contents.md", category=REPORT_CATEGORY["summary"],
                        caption="../workflow/report/contents.rst"),
        studies=report(directory("results/{scene}/report/studies"), patterns=["{study}.{ext}"],
                       category=report_study_category, subcategory="studies", caption="../workflow/report/study.rst",
                       labels={"study": "{study}", "kind": "{ext}"}),
    params:
        scene_dir=lambda w: f"results/{w.scene}",
    log:
        "results/{scene}/logs/report_contents.log",
    threads: 1
    resources:
        mem_mb=500,
        runtime=2,
    conda:
        "../envs/capture.yaml"
    script:
        "../workflow/scripts/report_contents.py"
