# Materials: the reprojected multi-view statistics of each view (the inputs of the material networks): the mesh
# is ray cast once per view (render_mesh_depth), each view's statistics read the depth maps of the views that may
# see it (material_stats).

rule render_mesh_depth:
    input:
        mesh=stats_mesh,
        cameras=rules.metric_cameras.output.metric,
    output:
        surface="results/{scene}/materials/surface/{view}.exr",
    params:
        view=lambda w: w.view,
    log:
        "results/{scene}/logs/render_mesh_depth/{view}.log",
    benchmark:
        "results/{scene}/benchmarks/render_mesh_depth/{view}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
        # gpu: ray cast with Mitsuba's cuda_ad_rgb when a GPU is usable.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/render_mesh_depth.py"


rule material_stats:
    input:
        stats_images,
        stats_surfaces,
        cameras=rules.metric_cameras.output.metric,
    output:
        stats="results/{scene}/materials/stats/{view}.exr",
    params:
        stage=lambda w: stage_params("material_stats"),
        surfaces=lambda w: f"results/{w.scene}/materials/surface",
        images=stats_image_folder,
        view=lambda w: w.view,
    log:
        "results/{scene}/logs/material_stats/{view}.log",
    benchmark:
        "results/{scene}/benchmarks/material_stats/{view}.tsv"
    # One thread: the statistics are many small torch kernels; with 2 threads on 2 busy cores they ran 3-8x
    # slower than with 1 (OpenMP threads waiting on each other, measured with other jobs beside).
    threads: 1
    resources:
        mem_mb=4000,
        runtime=10,
        # gpu: the statistics run on CUDA through torch when torch sees a GPU.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/material_stats.py"


# The texture-space merge: per texel of the scene's mesh (merge_materials.geometry), the median of the material
# maps of the views that see it -> the material atlas at the scene root.
rule predict_materials:
    input:
        image=lambda w: f"{stats_image_folder(w)}/{w.view}.exr",
        stats="results/{scene}/materials/stats/{view}.exr",
        cameras=rules.metric_cameras.output.metric,
        network=lambda w: material_weights(),
    output:
        maps="results/{scene}/materials/views/{view}.exr",
        preview="results/{scene}/materials/previews/{view}.png",
    params:
        stage=lambda w: stage_params("predict_materials"),
        view=lambda w: w.view,
    log:
        "results/{scene}/logs/predict_materials/{view}.log",
    benchmark:
        "results/{scene}/benchmarks/predict_materials/{view}.tsv"
    threads: 1
    resources:
        mem_mb=3000,
        runtime=10,
        # gpu: the networks run on CUDA through torch when torch sees a GPU.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/predict_materials.py"


rule merge_materials:
    input:
        material_views,
        unpack(merge_geometry),
        cameras=rules.metric_cameras.output.metric,
    output:
        report("results/{scene}/report/atlas_previews/diffuse.png", category=REPORT_CATEGORY["materials"],
               subcategory="atlas", caption="../workflow/report/atlas_previews.rst"),
        report("results/{scene}/report/atlas_previews/specular.png", category=REPORT_CATEGORY["materials"],
               subcategory="atlas", caption="../workflow/report/atlas_previews.rst"),
        report("results/{scene}/report/atlas_previews/roughness.png", category=REPORT_CATEGORY["materials"],
               subcategory="atlas", caption="../workflow/report/atlas_previews.rst"),
        report("results/{scene}/report/atlas_previews/coverage.png", category=REPORT_CATEGORY["materials"],
               subcategory="atlas", caption="../workflow/report/atlas_previews.rst"),
        atlas="results/{scene}/atlas.exr",
        merged_mesh="results/{scene}/mesh.ply",
    params:
        stage=lambda w: stage_params("merge_materials"),
        maps=lambda w: f"results/{w.scene}/materials/views",
        previews=lambda w: f"results/{w.scene}/report/atlas_previews",
    log:
        "results/{scene}/logs/merge_materials.log",
    benchmark:
        "results/{scene}/benchmarks/merge_materials.tsv"
    threads: 2
    resources:
        mem_mb=8000,
        runtime=30,
        # gpu: visibility is ray cast with Mitsuba, cuda_ad_rgb when a GPU is usable.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/merge_materials.py"
