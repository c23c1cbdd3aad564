# The textured global mesh (the "Texture" baseline atlas) and its evaluation at held-out views.


rule texture_mesh:
    input:
        dense_images,
        mesh=rules.mesh_points.output.mesh,
        cameras=rules.metric_cameras.output.metric,
    output:
        "results/{scene}/mesh/textured.mtl",
        "results/{scene}/mesh/textured.png",
        textured="results/{scene}/mesh/textured.ply",
        texture="results/{scene}/mesh/texture.exr",
        obj="results/{scene}/mesh/textured.obj",
    params:
        stage=lambda w: stage_params("texture_mesh"),
        images=lambda w: f"results/{w.scene}/mvs/images",
    log:
        "results/{scene}/logs/texture_mesh.log",
    benchmark:
        "results/{scene}/benchmarks/texture_mesh.tsv"
    threads: 2
    resources:
        mem_mb=8000,
        runtime=30,
        # gpu: visibility is ray cast with Mitsuba, cuda_ad_rgb when a GPU is usable.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/texture_mesh.py"




rule evaluate_texture:
    input:
        heldout_images,
        heldout_truth,
        textured=rules.texture_mesh.output.textured,
        texture=rules.texture_mesh.output.texture,
        cameras="results/{scene}/capture/gt/cameras.json",
        views="results/{scene}/capture/views.json",
    output:
        report="results/{scene}/report/texture.json",
        previews=report(directory("results/{scene}/report/texture_previews"), patterns=["{view}.png"],
                        category=REPORT_CATEGORY["texture"], caption="../workflow/report/texture_previews.rst",
                        labels={"held-out view": "{view}"}),
    params:
        stage=lambda w: stage_params("evaluate_texture"),
        images=lambda w: f"results/{w.scene}/capture/linear",
        truth=lambda w: f"results/{w.scene}/capture/gt",
    log:
        "results/{scene}/logs/evaluate_texture.log",
    benchmark:
        "results/{scene}/benchmarks/evaluate_texture.tsv"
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
