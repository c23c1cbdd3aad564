# Dense geometry: metric cameras, per-view depth maps (one job per view), fusion, the global mesh.


rule metric_cameras:
    input:
        cameras=rules.run_sfm.output.cameras,
        points=rules.run_sfm.output.points,
        alignment=lambda w: rules.evaluate_sfm.output.report if is_synthetic(w.scene) else [],
    output:
        metric="results/{scene}/mvs/cameras.json",
        metric_points="results/{scene}/mvs/points.ply",
        transform="results/{scene}/mvs/transform.json",
    params:
        stage=lambda w: {"metres_per_unit": scene_cfg(w.scene).get("metres_per_unit", 1.0)},
    log:
        "results/{scene}/logs/metric_cameras.log",
    benchmark:
        "results/{scene}/benchmarks/metric_cameras.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/sfm.yaml"
    script:
        "../workflow/scripts/metric_cameras.py"


# Held-out views (photos or synthetic) registered into the finished SfM model for evaluation: absolute pose against
# its 3D points; the model, its points and the dense inputs stay as they are. A checkpoint: views that do not
# register are left out of the evaluation (common.smk: novel_views).
checkpoint register_heldout:
    input:
        heldout_photos,
        model=rules.run_sfm.output.model,
        attempts=rules.run_sfm.output.attempts,
        views="results/{scene}/capture/views.json",
        transform=rules.metric_cameras.output.transform,
    output:
        cameras="results/{scene}/sfm/heldout/cameras.json",
        images=directory("results/{scene}/sfm/heldout/images"),
        report="results/{scene}/sfm/heldout/registration.json",
        metric="results/{scene}/mvs/heldout_cameras.json",
    params:
        stage=lambda w: stage_params("register_heldout"),
        sfm=lambda w: stage_params("sfm"),
        photos=lambda w: f"results/{w.scene}/capture/images",
    log:
        "results/{scene}/logs/register_heldout.log",
    benchmark:
        "results/{scene}/benchmarks/register_heldout.tsv"
    threads: 2
    resources:
        mem_mb=4000,
        runtime=20,
        # no gpu: pycolmap runs on the CPU (Device.cpu), with the job's threads.
    conda:
        "../envs/sfm.yaml"
    script:
        "../workflow/scripts/register_heldout.py"


rule decode_heldout:
    input:
        rules.register_heldout.output.images,
    output:
        linear="results/{scene}/mvs/heldout/images/{view}.exr",
    params:
        stage=lambda w: stage_params("colour"),
        image=lambda w: f"results/{w.scene}/sfm/heldout/images/{w.view}.png",
    log:
        "results/{scene}/logs/decode_heldout/{view}.log",
    benchmark:
        "results/{scene}/benchmarks/decode_heldout/{view}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/capture.yaml"
    script:
        "../workflow/scripts/decode_image.py"

rule decode_undistorted:
    input:
        rules.run_sfm.output.model,
    output:
        linear="results/{scene}/mvs/images/{view}.exr",
    params:
        stage=lambda w: stage_params("colour"),
        image=lambda w: f"results/{w.scene}/sfm/model/images/{w.view}.png",
    log:
        "results/{scene}/logs/decode_undistorted/{view}.log",
    benchmark:
        "results/{scene}/benchmarks/decode_undistorted/{view}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/capture.yaml"
    script:
        "../workflow/scripts/decode_image.py"


rule select_views:
    input:
        cameras=rules.metric_cameras.output.metric,
        points=rules.metric_cameras.output.metric_points,
    output:
        neighbours="results/{scene}/mvs/neighbours.json",
    params:
        stage=lambda w: stage_params("select_views"),
        transform="",  # the points are already metric
    log:
        "results/{scene}/logs/select_views.log",
    benchmark:
        "results/{scene}/benchmarks/select_views.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/select_views.py"


rule estimate_depth:
    input:
        dense_images,
        cameras=rules.metric_cameras.output.metric,
        neighbours=rules.select_views.output.neighbours,
    output:
        depth="results/{scene}/mvs/depth_raw/{view}.exr",
    params:
        stage=lambda w: stage_params("estimate_depth"),
        images=lambda w: f"results/{w.scene}/mvs/images",
        view=lambda w: w.view,
    log:
        "results/{scene}/logs/estimate_depth/{view}.log",
    benchmark:
        "results/{scene}/benchmarks/estimate_depth/{view}.tsv"
    threads: 2
    resources:
        mem_mb=4000,
        runtime=10,
        # gpu: the plane sweep runs on CUDA through torch when torch sees a GPU, else on the CPU.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/estimate_depth.py"


rule refine_depth:
    input:
        dense_depths("depth_raw"),
        dense_images,
        cameras=rules.metric_cameras.output.metric,
        neighbours=rules.select_views.output.neighbours,
    output:
        refined="results/{scene}/mvs/depth_geom/{view}.exr",
    params:
        stage=lambda w: stage_params("refine_depth"),
        images=lambda w: f"results/{w.scene}/mvs/images",
        depths=lambda w: f"results/{w.scene}/mvs/depth_raw",
        view=lambda w: w.view,
    log:
        "results/{scene}/logs/refine_depth/{view}.log",
    benchmark:
        "results/{scene}/benchmarks/refine_depth/{view}.tsv"
    threads: 2
    resources:
        mem_mb=4000,
        runtime=10,
        # gpu: PatchMatch runs on CUDA through torch when torch sees a GPU, else on the CPU.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/refine_depth.py"


rule filter_depth:
    input:
        dense_depths("depth_geom"),
        cameras=rules.metric_cameras.output.metric,
        neighbours=rules.select_views.output.neighbours,
    output:
        filtered="results/{scene}/mvs/depth/{view}.exr",
    params:
        stage=lambda w: stage_params("filter_depth"),
        depths=lambda w: f"results/{w.scene}/mvs/depth_geom",
        view=lambda w: w.view,
    log:
        "results/{scene}/logs/filter_depth/{view}.log",
    benchmark:
        "results/{scene}/benchmarks/filter_depth/{view}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/filter_depth.py"


rule fuse_depth:
    input:
        dense_depths("depth"),
        dense_images,
        cameras=rules.metric_cameras.output.metric,
    output:
        fused="results/{scene}/mvs/fused.ply",
    params:
        stage=lambda w: stage_params("fuse_depth"),
        images=lambda w: f"results/{w.scene}/mvs/images",
        depths=lambda w: f"results/{w.scene}/mvs/depth",
    log:
        "results/{scene}/logs/fuse_depth.log",
    benchmark:
        "results/{scene}/benchmarks/fuse_depth.tsv"
    # 1 thread: COLMAP's fusion is not reproducible with more (geometry/colmap_dense.py run_fusion).
    threads: 1
    resources:
        mem_mb=8000,
        runtime=20,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/fuse_depth.py"


rule mesh_points:
    input:
        fused=rules.fuse_depth.output.fused,
    output:
        mesh="results/{scene}/mvs/global_mesh.ply",
        stats="results/{scene}/mvs/global_mesh.json",
    params:
        stage=lambda w: stage_params("mesh_points"),
    log:
        "results/{scene}/logs/mesh_points.log",
    benchmark:
        "results/{scene}/benchmarks/mesh_points.tsv"
    # 1 thread: the Poisson solver always runs on one (not reproducible with more, and on a shared 2-core
    # machine 2 threads ran 9x slower than 1; geometry/meshing.py POISSON_THREADS).
    threads: 1
    resources:
        mem_mb=8000,
        runtime=20,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/mesh_points.py"


rule evaluate_mvs:
    input:
        dense_depths("depth"),
        cameras=rules.metric_cameras.output.metric,
        gt_mesh="results/{scene}/capture/gt/mesh.ply",
        mesh=rules.mesh_points.output.mesh,
    output:
        report="results/{scene}/report/mvs.json",
    params:
        stage=lambda w: stage_params("evaluate_mvs"),
        depths=lambda w: f"results/{w.scene}/mvs/depth",
    log:
        "results/{scene}/logs/evaluate_mvs.log",
    benchmark:
        "results/{scene}/benchmarks/evaluate_mvs.tsv"
    wildcard_constraints:
        scene=SYNTHETIC_SCENES,
    threads: 2
    resources:
        mem_mb=4000,
        runtime=10,
        # gpu: true depth maps are ray cast with Mitsuba, cuda_ad_rgb when a GPU is usable.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/evaluate_mvs.py"
