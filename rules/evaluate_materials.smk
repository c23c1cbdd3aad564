# Evaluation of the material estimation (issue 11, part 4): the training set's mean maps (the constant baseline),
# one job per evaluated scene (the networks of evaluate_materials.models, the merges, the baselines, the
# re-renderings: results/<name>/report/materials/<scene>.json and previews) and the report over the scenes
# (results/<name>/report/materials.{json,md,png}). Scenes: the held-out configurations of a dataset
# (evaluate_materials.configurations) or a toy scene (its SfM cameras, statistics and true atlas).

rule average_materials:
    input:
        material_means_inputs,
    output:
        means="results/{dataset}/report/material_means.json",
    params:
        dataset=lambda w: f"results/{w.dataset}",
        configurations=lambda w: _dataset.configuration_names(_DATASET_PARAMS[w.dataset])["train"],
    log:
        "results/{dataset}/logs/average_materials.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=20,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/material_means.py"


rule evaluate_materials_config:
    input:
        evaluation_config_inputs,
        unpack(evaluation_weights),
        description="results/{dataset}/configs/{config}.yaml",
        mesh="results/{dataset}/{config}/capture/gt/mesh.ply",
        cameras="results/{dataset}/{config}/capture/gt/cameras.json",
        true_cameras="results/{dataset}/{config}/capture/gt/cameras.json",
        means="results/{dataset}/report/material_means.json",
    output:
        report="results/{dataset}/report/materials/{config}.json",
        preview_atlas=report("results/{dataset}/report/materials/{config}_atlas.png",
                             category=REPORT_CATEGORY["materials"], subcategory="{config}",
                             caption="../workflow/report/materials_atlas.rst"),
        preview_views=report("results/{dataset}/report/materials/{config}_views.png",
                             category=REPORT_CATEGORY["materials"], subcategory="{config}",
                             caption="../workflow/report/materials_views.rst"),
        preview_rerender=report("results/{dataset}/report/materials/{config}_rerender.png",
                                category=REPORT_CATEGORY["materials"], subcategory="{config}",
                                caption="../workflow/report/materials_rerender.rst"),
    params:
        stage=lambda w: stage_params("evaluate_materials"),
        merge=lambda w: stage_params("merge_materials"),
        # The dataset's views are at the training resolution: the networks run at their full size.
        predict=lambda w: {**stage_params("predict_materials"), "scale": 1.0},
        name=lambda w: w.config,
        truth=lambda w: f"results/{w.dataset}/{w.config}/capture/gt",
        images=lambda w: f"results/{w.dataset}/{w.config}/capture/images",
        stats=lambda w: f"results/{w.dataset}/{w.config}/stats",
        # Read where they exist (not inputs: Snakemake does not track logs and benchmarks).
        stats_benchmark=lambda w: f"results/{w.dataset}/benchmarks/stats_dataset_config/{w.config}.tsv",
        stats_log=lambda w: f"results/{w.dataset}/logs/stats_dataset_config/{w.config}.log",
    log:
        "results/{dataset}/logs/evaluate_materials/{config}.log",
    benchmark:
        "results/{dataset}/benchmarks/evaluate_materials/{config}.tsv"
    threads: 2
    resources:
        mem_mb=6000,
        runtime=60,
        # gpu: the networks (torch) and the re-renderings (Mitsuba) use a GPU when one is visible.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/evaluate_materials.py"


rule evaluate_materials_scene:
    input:
        toy_evaluation_inputs,
        unpack(evaluation_weights),
        description="results/{scene}/capture/description.yaml",
        mesh="results/{scene}/capture/gt/mesh.ply",
        cameras=rules.metric_cameras.output.metric,
        true_cameras="results/{scene}/capture/gt/cameras.json",
        true_atlas="results/{scene}/capture/gt/atlas.exr",
        means=lambda w: f"results/{training_dataset()[0]}/report/material_means.json",
    output:
        report="results/{scene}/report/materials/{scene}.json",
        preview_atlas=report("results/{scene}/report/materials/{scene}_atlas.png",
                             category=REPORT_CATEGORY["materials"], subcategory="{scene}",
                             caption="../workflow/report/materials_atlas.rst"),
        preview_views=report("results/{scene}/report/materials/{scene}_views.png",
                             category=REPORT_CATEGORY["materials"], subcategory="{scene}",
                             caption="../workflow/report/materials_views.rst"),
        preview_rerender=report("results/{scene}/report/materials/{scene}_rerender.png",
                                category=REPORT_CATEGORY["materials"], subcategory="{scene}",
                                caption="../workflow/report/materials_rerender.rst"),
    params:
        stage=lambda w: stage_params("evaluate_materials"),
        merge=lambda w: stage_params("merge_materials"),
        predict=lambda w: stage_params("predict_materials"),
        name=lambda w: w.scene,
        truth=lambda w: f"results/{w.scene}/capture/gt",
        images=stats_image_folder,
        stats=lambda w: f"results/{w.scene}/materials/stats",
        stats_benchmark=lambda w: f"results/{w.scene}/benchmarks/material_stats",
        stats_log=lambda w: f"results/{w.scene}/logs/material_stats",
    wildcard_constraints:
        scene=TOY_SCENES,
    log:
        "results/{scene}/logs/evaluate_materials.log",
    benchmark:
        "results/{scene}/benchmarks/evaluate_materials.tsv"
    threads: 2
    resources:
        mem_mb=12000,
        runtime=120,
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/evaluate_materials.py"


rule report_materials:
    input:
        scenes=material_reports,
    output:
        report="results/{name}/report/materials.json",
        table=report("results/{name}/report/materials.md", category=REPORT_CATEGORY["materials"],
                     caption="../workflow/report/materials_table.rst"),
        plot=report("results/{name}/report/materials.png", category=REPORT_CATEGORY["materials"],
                    caption="../workflow/report/materials_plot.rst"),
    wildcard_constraints:
        name="|".join((*DATASETS, TOY_SCENES)),
    log:
        "results/{name}/logs/report_materials.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/report_materials.py"
