# Re-rendering and editing of the recovered asset (issue 12): one job per edit and view (edits in
# config/edits/<edit>.yaml), the MP4 of a camera path, the edited scene as Mitsuba XML with its mesh and textures,
# and the chosen settings against the full setting per edit. rerender.asset: truth (capture/gt/ of a synthetic
# scene) or estimated (the merge_materials asset at the scene root, metric cameras).


rule rerender:
    input:
        unpack(rerender_asset),
        edit_inputs,
        edit=edit_file,
    output:
        exr="results/{scene}/rerender/{edit}/{view}.exr",
        png=report("results/{scene}/rerender/{edit}/{view}.png", category=REPORT_CATEGORY["rerender"],
                   subcategory="{edit}", caption="../workflow/report/rerender_image.rst",
                   labels={"edit": "{edit}", "view": "{view}"}),
        info="results/{scene}/rerender/{edit}/{view}.json",
    params:
        stage=lambda w: stage_params("rerender"),
        view=lambda w: w.view,
        description=lambda w: rerender_asset(w).get("description", ""),
    log:
        "results/{scene}/logs/rerender/{edit}/{view}.log",
    benchmark:
        "results/{scene}/benchmarks/rerender/{edit}/{view}.tsv"
    wildcard_constraints:
        view="[A-Za-z0-9_]+",
    threads: 2
    resources:
        mem_mb=4000,
        runtime=30,
        # gpu: Mitsuba's cuda_ad_rgb variant renders there when a GPU is usable.
        gpu=1,
    conda:
        "../envs/capture.yaml"
    script:
        "../workflow/scripts/rerender.py"


rule rerender_video:
    input:
        frames=lambda w: expand("results/{scene}/rerender/{edit}/{view}.png", scene=w.scene, edit=w.edit,
                                view=edit_frames(w.edit)),
        edit=edit_file,
    output:
        video=report("results/{scene}/rerender/{edit}/path.mp4", category=REPORT_CATEGORY["rerender"],
                     subcategory="{edit}", caption="../workflow/report/rerender_video.rst",
                     labels={"edit": "{edit}", "view": "path.mp4"}),
    params:
        stage=lambda w: stage_params("rerender"),
    log:
        "results/{scene}/logs/rerender_video/{edit}.log",
    benchmark:
        "results/{scene}/benchmarks/rerender_video/{edit}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/capture.yaml"
    script:
        "../workflow/scripts/rerender_video.py"


rule export_edited_scene:
    input:
        unpack(rerender_asset),
        edit_inputs,
        edit=edit_file,
    output:
        scene=directory("results/{scene}/rerender/{edit}/scene"),
    params:
        stage=lambda w: stage_params("rerender"),
        description=lambda w: rerender_asset(w).get("description", ""),
    log:
        "results/{scene}/logs/export_edited_scene/{edit}.log",
    benchmark:
        "results/{scene}/benchmarks/export_edited_scene/{edit}.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=10,
        # gpu: the pilot renders that choose the exported settings use Mitsuba's cuda_ad_rgb when usable.
        gpu=1,
    conda:
        "../envs/capture.yaml"
    script:
        "../workflow/scripts/export_edited_scene.py"


rule compare_rerender:
    input:
        unpack(rerender_asset),
        edit_inputs,
        edit=edit_file,
    output:
        table="results/{scene}/report/rerender/{edit}.json",
        images="results/{scene}/report/rerender/{edit}.exr",
    params:
        stage=lambda w: stage_params("rerender"),
        description=lambda w: rerender_asset(w).get("description", ""),
    log:
        "results/{scene}/logs/compare_rerender/{edit}.log",
    benchmark:
        "results/{scene}/benchmarks/compare_rerender/{edit}.tsv"
    threads: 2
    resources:
        mem_mb=4000,
        runtime=120,
        gpu=1,
    conda:
        "../envs/capture.yaml"
    script:
        "../workflow/scripts/compare_rerender.py"


rule report_rerender:
    input:
        tables=lambda w: expand("results/{scene}/report/rerender/{edit}.json", scene=w.scene,
                                edit=config["rerender"]["edits"]),
        renders=lambda w: [f"results/{w.scene}/rerender/{e}/{v}.json" for e in config["rerender"]["edits"]
                           for v in edit_views(e)],
        videos=lambda w: [f"results/{w.scene}/rerender/{e}/path.mp4" for e in config["rerender"]["edits"]
                          if edit_frames(e)],
        scenes=lambda w: [f"results/{w.scene}/rerender/{e}/scene" for e in config["rerender"]["edits"]],
    output:
        json="results/{scene}/report/rerender.json",
        md=report("results/{scene}/report/rerender.md", category=REPORT_CATEGORY["rerender"],
                  caption="../workflow/report/rerender_table.rst"),
    params:
        stage=lambda w: stage_params("rerender"),
    log:
        "results/{scene}/logs/report_rerender.log",
    benchmark:
        "results/{scene}/benchmarks/report_rerender.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/capture.yaml"
    script:
        "../workflow/scripts/report_rerender.py"


# One line per stage (issue 12, part 3): benchmarks' time and memory, each report's main figure against its goal.
rule summarize_scene:
    input:
        reports=existing_reports,
    output:
        json="results/{scene}/report/summary.json",
        md=report("results/{scene}/report/summary.md", category=REPORT_CATEGORY["summary"],
                  caption="../workflow/report/summary.rst"),
    params:
        scene_dir=lambda w: f"results/{w.scene}",
    log:
        "results/{scene}/logs/summarize_scene.log",
    benchmark:
        "results/{scene}/benchmarks/summarize_scene.tsv"
    threads: 1
    resources:
        mem_mb=500,
        runtime=2,
    conda:
        "../envs/capture.yaml"
    script:
        "../workflow/scripts/summarize_scene.py"
