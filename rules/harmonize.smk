# Harmonization (issue 8): the variance mesh, per-view diffuse harmonization with a view-dependent mask and
# Poisson re-injection, the tone-curve baseline, the view-dependent texture, the rebaked texture and the
# evaluation against the synthetic scenes' true radiance. harmonize.images selects the images the later stages
# read as "harmonized" (rules/common.smk: STATS_IMAGE_FOLDERS).


# harmonize.passes 2, first pass: each view scaled by one global gain per channel towards the raw bake, and the
# texture rebaked from those views.
rule normalize_view:
    input:
        image="results/{scene}/mvs/images/{view}.exr",
        textured=rules.texture_mesh.output.textured,
        texture=rules.texture_mesh.output.texture,
        cameras=rules.metric_cameras.output.metric,
    output:
        harmonized="results/{scene}/harmonize/normalized/images/{view}.exr",
        mask="results/{scene}/harmonize/normalized/masks/{view}.exr",
        preview="results/{scene}/harmonize/normalized/previews/{view}.png",
        info="results/{scene}/harmonize/normalized/info/{view}.json",
    params:
        stage=lambda w: {**stage_params("harmonize_view"), "mode": "global", "vd_mask": False},
        view=lambda w: w.view,
        variance="",
    log:
        "results/{scene}/logs/normalize_view/{view}.log",
    benchmark:
        "results/{scene}/benchmarks/normalize_view/{view}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
        # gpu: the G-buffer is ray cast with Mitsuba, cuda_ad_rgb when a GPU is usable.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/harmonize_view.py"


rule rebake_normalized:
    input:
        normalized_images,
        textured=rules.texture_mesh.output.textured,
        texture=rules.texture_mesh.output.texture,
        cameras=rules.metric_cameras.output.metric,
    output:
        rebaked_mesh="results/{scene}/harmonize/normalized/textured.ply",
        rebaked="results/{scene}/harmonize/normalized/texture.exr",
        png="results/{scene}/harmonize/normalized/texture.png",
    params:
        stage=lambda w: stage_params("texture_mesh"),
        images=lambda w: f"results/{w.scene}/harmonize/normalized/images",
    log:
        "results/{scene}/logs/rebake_normalized.log",
    benchmark:
        "results/{scene}/benchmarks/rebake_normalized.tsv"
    threads: 2
    resources:
        mem_mb=8000,
        runtime=30,
        # gpu: visibility is ray cast with Mitsuba, cuda_ad_rgb when a GPU is usable.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/rebake_texture.py"


rule variance_mesh:
    input:
        variance_images,
        textured=rules.texture_mesh.output.textured,
        cameras=rules.metric_cameras.output.metric,
    output:
        variance="results/{scene}/harmonize/variance.ply",
    params:
        stage=lambda w: stage_params("variance_mesh"),
        images=variance_folder,
    log:
        "results/{scene}/logs/variance_mesh.log",
    benchmark:
        "results/{scene}/benchmarks/variance_mesh.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=20,
        # gpu: visibility is ray cast with Mitsuba, cuda_ad_rgb when a GPU is usable.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/variance_mesh.py"


rule harmonize_view:
    input:
        image="results/{scene}/mvs/images/{view}.exr",
        textured=rules.texture_mesh.output.textured,
        texture=harmonize_reference,
        variance=rules.variance_mesh.output.variance,
        cameras=rules.metric_cameras.output.metric,
    output:
        harmonized="results/{scene}/harmonize/images/{view}.exr",
        mask="results/{scene}/harmonize/masks/{view}.exr",
        preview="results/{scene}/harmonize/previews/{view}.png",
        info="results/{scene}/harmonize/info/{view}.json",
    params:
        stage=lambda w: stage_params("harmonize_view"),
        view=lambda w: w.view,
    log:
        "results/{scene}/logs/harmonize_view/{view}.log",
    benchmark:
        "results/{scene}/benchmarks/harmonize_view/{view}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
        # gpu: the G-buffer is ray cast with Mitsuba, cuda_ad_rgb when a GPU is usable.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/harmonize_view.py"


rule harmonize_baseline:
    input:
        image="results/{scene}/mvs/images/{view}.exr",
        textured=rules.texture_mesh.output.textured,
        texture=rules.texture_mesh.output.texture,
        cameras=rules.metric_cameras.output.metric,
    output:
        harmonized="results/{scene}/harmonize_baseline/images/{view}.exr",
        preview="results/{scene}/harmonize_baseline/previews/{view}.png",
        info="results/{scene}/harmonize_baseline/info/{view}.json",
    params:
        stage=lambda w: stage_params("harmonize_baseline"),
        view=lambda w: w.view,
    log:
        "results/{scene}/logs/harmonize_baseline/{view}.log",
    benchmark:
        "results/{scene}/benchmarks/harmonize_baseline/{view}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
        # gpu: the textured mesh is ray cast with Mitsuba, cuda_ad_rgb when a GPU is usable.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/harmonize_baseline.py"


rule vd_texture:
    input:
        harmonized_images,
        textured=rules.texture_mesh.output.textured,
        texture=rules.texture_mesh.output.texture,
        cameras=rules.metric_cameras.output.metric,
    output:
        vd_texture="results/{scene}/harmonize/vd_texture.exr",
        preview=report("results/{scene}/harmonize/vd_texture.png", category=REPORT_CATEGORY["harmonization"],
                       caption="../workflow/report/vd_texture.rst"),
    params:
        stage=lambda w: stage_params("vd_texture"),
        images=harmonized_folder,
    log:
        "results/{scene}/logs/vd_texture.log",
    benchmark:
        "results/{scene}/benchmarks/vd_texture.tsv"
    threads: 2
    resources:
        mem_mb=8000,
        runtime=30,
        # gpu: visibility is ray cast with Mitsuba, cuda_ad_rgb when a GPU is usable.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/vd_texture.py"


rule rebake_texture:
    input:
        harmonized_images,
        textured=rules.texture_mesh.output.textured,
        texture=rules.texture_mesh.output.texture,
        cameras=rules.metric_cameras.output.metric,
    output:
        rebaked_mesh="results/{scene}/mesh/textured_harmonized.ply",
        rebaked="results/{scene}/mesh/textured_harmonized.exr",
        png="results/{scene}/mesh/textured_harmonized.png",
    params:
        # The bake of texture_mesh, from the images harmonize.images selects.
        stage=lambda w: stage_params("texture_mesh"),
        images=harmonized_folder,
    log:
        "results/{scene}/logs/rebake_texture.log",
    benchmark:
        "results/{scene}/benchmarks/rebake_texture.tsv"
    threads: 2
    resources:
        mem_mb=8000,
        runtime=30,
        # gpu: visibility is ray cast with Mitsuba, cuda_ad_rgb when a GPU is usable.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/rebake_texture.py"


rule evaluate_texture_harmonized:
    input:
        heldout_images,
        heldout_truth,
        textured=rules.rebake_texture.output.rebaked_mesh,
        texture=rules.rebake_texture.output.rebaked,
        cameras="results/{scene}/capture/gt/cameras.json",
        views="results/{scene}/capture/views.json",
    output:
        report="results/{scene}/report/texture_harmonized.json",
        previews=report(directory("results/{scene}/report/texture_harmonized_previews"), patterns=["{view}.png"],
                        category=REPORT_CATEGORY["texture"], subcategory="harmonized",
                        caption="../workflow/report/texture_harmonized_previews.rst",
                        labels={"held-out view": "{view}", "texture": "harmonized"}),
    params:
        stage=lambda w: stage_params("evaluate_texture"),
        images=lambda w: f"results/{w.scene}/capture/linear",
        truth=lambda w: f"results/{w.scene}/capture/gt",
    log:
        "results/{scene}/logs/evaluate_texture_harmonized.log",
    benchmark:
        "results/{scene}/benchmarks/evaluate_texture_harmonized.tsv"
    wildcard_constraints:
        scene=SYNTHETIC_SCENES,
    threads: 1
    resources:
        mem_mb=4000,
        runtime=10,
        # gpu: the textured mesh is ray cast with Mitsuba at the held-out views, cuda_ad_rgb when a GPU is usable.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/evaluate_texture.py"


rule evaluate_harmonization:
    input:
        harmonize_masks,
        harmonize_method_images("harmonize"),
        harmonize_method_images("harmonize_baseline"),
        dense_images,
        harmonize_infos,
        cameras=rules.metric_cameras.output.metric,
        true_cameras="results/{scene}/capture/gt/cameras.json",
        true_mesh="results/{scene}/capture/gt/mesh.ply",
        textured=rules.texture_mesh.output.textured,
        texture_report=rules.evaluate_texture.output.report,
        rebaked_report=rules.evaluate_texture_harmonized.output.report,
    output:
        report="results/{scene}/report/harmonize.json",
        table=report("results/{scene}/report/harmonize.md", category=REPORT_CATEGORY["harmonization"],
                     caption="../workflow/report/harmonize_table.rst"),
        plot=report("results/{scene}/report/harmonize.png", category=REPORT_CATEGORY["harmonization"],
                    caption="../workflow/report/harmonize_plot.rst"),
    params:
        stage=lambda w: stage_params("evaluate_harmonization"),
        raw=lambda w: f"results/{w.scene}/mvs/images",
        baseline=lambda w: f"results/{w.scene}/harmonize_baseline/images",
        ours=lambda w: f"results/{w.scene}/harmonize/images",
        masks=lambda w: f"results/{w.scene}/harmonize/masks",
        infos=lambda w: f"results/{w.scene}/harmonize/info",
        truth=lambda w: f"results/{w.scene}/capture/gt",
        rebaked_source=lambda w: config["harmonize"]["images"],
    log:
        "results/{scene}/logs/evaluate_harmonization.log",
    benchmark:
        "results/{scene}/benchmarks/evaluate_harmonization.tsv"
    wildcard_constraints:
        scene=SYNTHETIC_SCENES,
    threads: 1
    resources:
        mem_mb=8000,
        runtime=20,
        # gpu: the true mesh is ray cast with Mitsuba, cuda_ad_rgb when a GPU is usable.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/evaluate_harmonization.py"
