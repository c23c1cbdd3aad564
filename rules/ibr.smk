# Hybrid image-based rendering (issue 10): per-view meshes from the filtered depth maps, their tiling by a
# two-level voxel grid, novel views by TM, ULR, PVM-H, PVM and the hybrid (one job per camera), the camera path
# and the evaluation at the held-out views. {inputs}: "raw" (linear images, texture, no view-dependent texture)
# or "harmonized" (the images harmonize.images selects, the rebaked texture, harmonize/vd_texture.exr);
# rules/common.smk: ibr_inputs.


rule pvm_mesh:
    input:
        depth="results/{scene}/mvs/depth/{view}.exr",
        cameras=rules.metric_cameras.output.metric,
    output:
        mesh="results/{scene}/ibr/pvm/{view}.ply",
        vote_mesh="results/{scene}/ibr/pvm/vote/{view}.ply",
    params:
        stage=lambda w: stage_params("pvm_mesh"),
        view=lambda w: w.view,
    log:
        "results/{scene}/logs/pvm_mesh/{view}.log",
    benchmark:
        "results/{scene}/benchmarks/pvm_mesh/{view}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/pvm_mesh.py"


rule pvm_tiles:
    input:
        pvm_meshes,
        cameras=rules.metric_cameras.output.metric,
    output:
        index="results/{scene}/ibr/tiles/index.npz",
        grid="results/{scene}/ibr/tiles/grid.json",
    params:
        stage=lambda w: stage_params("pvm_tiles"),
        meshes=lambda w: f"results/{w.scene}/ibr/pvm",
    log:
        "results/{scene}/logs/pvm_tiles.log",
    benchmark:
        "results/{scene}/benchmarks/pvm_tiles.tsv"
    threads: 1
    resources:
        mem_mb=8000,
        runtime=10,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/pvm_tiles.py"


rule render_novel_view:
    input:
        unpack(ibr_inputs),
        pvm_meshes,
        cameras=rules.metric_cameras.output.metric,
        tiles=rules.pvm_tiles.output.index,
        novel_cameras=novel_cameras,
    output:
        expand("results/{{scene}}/ibr/{{inputs}}/{method}/{{view}}.{ext}", method=IBR_METHODS, ext=("exr", "png")),
        report("results/{scene}/ibr/{inputs}/hybrid/{view}_mask.png", category=REPORT_CATEGORY["ibr"],
               subcategory="hybrid masks", caption="../workflow/report/ibr_mask.rst",
               labels={"inputs": "{inputs}", "held-out view": "{view}"}),
        info="results/{scene}/ibr/{inputs}/info/{view}.json",
    params:
        stage=lambda w: stage_params("render_novel_view"),
        folder=lambda w: f"results/{w.scene}/ibr/{w.inputs}",
        meshes=lambda w: f"results/{w.scene}/ibr/pvm",
        images=ibr_images_folder,
        view=lambda w: w.view,
    log:
        "results/{scene}/logs/render_novel_view/{inputs}/{view}.log",
    benchmark:
        "results/{scene}/benchmarks/render_novel_view/{inputs}/{view}.tsv"
    wildcard_constraints:
        inputs="raw|harmonized",
    threads: 2
    resources:
        mem_mb=8000,
        runtime=20,
        # gpu: the renderers' torch code and the G-buffer (Mitsuba cuda_ad_rgb) run there when a GPU is usable.
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/render_novel_view.py"


rule render_camera_path:
    input:
        unpack(ibr_inputs),
        pvm_meshes,
        cameras=rules.metric_cameras.output.metric,
        tiles=rules.pvm_tiles.output.index,
        novel_cameras=novel_cameras,
    output:
        frames=directory("results/{scene}/ibr/{inputs}/path"),
        info="results/{scene}/ibr/{inputs}/path.json",
    params:
        stage=lambda w: stage_params("render_camera_path"),
        renderer=lambda w: stage_params("render_novel_view"),
        meshes=lambda w: f"results/{w.scene}/ibr/pvm",
        images=ibr_images_folder,
        views=novel_views,
    log:
        "results/{scene}/logs/render_camera_path/{inputs}.log",
    benchmark:
        "results/{scene}/benchmarks/render_camera_path/{inputs}.tsv"
    wildcard_constraints:
        inputs="raw|harmonized",
    threads: 2
    resources:
        mem_mb=8000,
        runtime=60,
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/render_camera_path.py"


# A photo scene: the same scores at its held-out photos registered into the SfM model (register_heldout), against
# those photos undistorted and decoded (decode_heldout), over the pixels the global mesh covers; the regions that
# need synthetic truth (view-dependent, geometrically hard) are left out.
rule evaluate_ibr_photos:
    input:
        ibr_frames,
        true_cameras="results/{scene}/mvs/heldout_cameras.json",
        registration="results/{scene}/sfm/heldout/registration.json",
        views="results/{scene}/capture/views.json",
        textured=rules.texture_mesh.output.textured,
    output:
        report="results/{scene}/report/ibr.json",
        table=report("results/{scene}/report/ibr.md", category=REPORT_CATEGORY["ibr"],
                     caption="../workflow/report/ibr_table.rst"),
        plot=report("results/{scene}/report/ibr.png", category=REPORT_CATEGORY["ibr"],
                    caption="../workflow/report/ibr_plot.rst"),
    params:
        stage=lambda w: stage_params("evaluate_ibr"),
        folder=lambda w: f"results/{w.scene}/ibr",
        images=lambda w: f"results/{w.scene}/mvs/heldout/images",
        truth="",
    log:
        "results/{scene}/logs/evaluate_ibr.log",
    benchmark:
        "results/{scene}/benchmarks/evaluate_ibr.tsv"
    wildcard_constraints:
        scene=PHOTO_SCENES,
    threads: 1
    resources:
        mem_mb=4000,
        runtime=20,
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/evaluate_ibr.py"


rule evaluate_ibr:
    input:
        ibr_frames,
        heldout_images,
        true_cameras="results/{scene}/capture/gt/cameras.json",
        views="results/{scene}/capture/views.json",
        textured=rules.texture_mesh.output.textured,
    output:
        report="results/{scene}/report/ibr.json",
        table=report("results/{scene}/report/ibr.md", category=REPORT_CATEGORY["ibr"],
                     caption="../workflow/report/ibr_table.rst"),
        plot=report("results/{scene}/report/ibr.png", category=REPORT_CATEGORY["ibr"],
                    caption="../workflow/report/ibr_plot.rst"),
    params:
        stage=lambda w: stage_params("evaluate_ibr"),
        folder=lambda w: f"results/{w.scene}/ibr",
        images=lambda w: f"results/{w.scene}/capture/linear",
        truth=lambda w: f"results/{w.scene}/capture/gt",
    log:
        "results/{scene}/logs/evaluate_ibr.log",
    benchmark:
        "results/{scene}/benchmarks/evaluate_ibr.tsv"
    wildcard_constraints:
        scene=SYNTHETIC_SCENES,
    threads: 1
    resources:
        mem_mb=4000,
        runtime=20,
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/evaluate_ibr.py"


# Accuracy against time (issue 10): PVM and the hybrid at the first sweep_ibr.views held-out views with each value of
# sigma, alpha, gamma, layers, tau_depth, tau_var and sigma_blur, one at a time, the others at render_novel_view's.
# One job per scene: the inputs are loaded and the renderer's per-scene state built once, then every setting is
# re-rendered in the same process (a job per parameter would repeat the loading and setup seven times).
rule sweep_ibr:
    input:
        unpack(sweep_ibr_inputs),
        pvm_meshes,
        cameras=rules.metric_cameras.output.metric,
        tiles=rules.pvm_tiles.output.index,
        true_cameras="results/{scene}/capture/gt/cameras.json",
        views_json="results/{scene}/capture/views.json",
        photos=heldout_images,
        truth=heldout_truth,
    output:
        report="results/{scene}/report/ibr_sweep.json",
        table=report("results/{scene}/report/ibr_sweep.md", category=REPORT_CATEGORY["ibr"],
                     caption="../workflow/report/ibr_sweep_table.rst"),
        plot=report("results/{scene}/report/ibr_sweep.png", category=REPORT_CATEGORY["ibr"],
                    caption="../workflow/report/ibr_sweep_plot.rst"),
    params:
        stage=lambda w: stage_params("sweep_ibr"),
        renderer=lambda w: stage_params("render_novel_view"),
        evaluation=lambda w: stage_params("evaluate_ibr"),
        meshes=lambda w: f"results/{w.scene}/ibr/pvm",
        images=sweep_ibr_images_folder,
        photos=lambda w: f"results/{w.scene}/capture/linear",
        truth=lambda w: f"results/{w.scene}/capture/gt",
    log:
        "results/{scene}/logs/sweep_ibr.log",
    benchmark:
        "results/{scene}/benchmarks/sweep_ibr.tsv"
    wildcard_constraints:
        scene=SYNTHETIC_SCENES,
    threads: 2
    resources:
        mem_mb=8000,
        runtime=120,
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/sweep_ibr.py"
