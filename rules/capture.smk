# Capture: toy scenes are generated and rendered with Mitsuba, Mitsuba XML scenes are rendered with the
# camera rig of their description; photo folders are imported.
# Both end with results/{scene}/capture/images/{view}.png (8-bit sRGB) and views.json.


rule write_scene_description:
    input:
        lambda w: _scenes.description_files(scene_cfg(w.scene)["description"])[1:],  # what it extends
        description=lambda w: scene_cfg(w.scene)["description"],
    output:
        resolved="results/{scene}/capture/description.yaml",
    params:
        stage=lambda w: {"overrides": scene_cfg(w.scene).get("overrides", {})},
    log:
        "results/{scene}/logs/write_scene_description.log",
    wildcard_constraints:
        scene=SYNTHETIC_SCENES,
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    conda:
        "../envs/capture.yaml"
    script:
        "../workflow/scripts/write_scene_description.py"


rule build_toy_scene:
    input:
        description=rules.write_scene_description.output.resolved,
    output:
        mesh="results/{scene}/capture/gt/mesh.ply",
        atlas="results/{scene}/capture/gt/atlas.exr",
        cameras="results/{scene}/capture/gt/cameras.json",
        views="results/{scene}/capture/views.json",
    params:
        stage=lambda w: stage_params("ground_truth"),
    log:
        "results/{scene}/logs/build_toy_scene.log",
    benchmark:
        "results/{scene}/benchmarks/build_toy_scene.tsv"
    wildcard_constraints:
        scene=TOY_SCENES,
    threads: 1
    resources:
        mem_mb=4000,
        runtime=10,
    conda:
        "../envs/capture.yaml"
    script:
        "../workflow/scripts/build_toy_scene.py"


# Toy views are rendered in batches of the description's render.views_per_job views (in name order), one job per
# batch: the scene is loaded, the path depth chosen and the kernels compiled once per batch. Each view's files
# (and their content: seeds come from the capture seed and the view index) are as with one job per view. A
# batch's outputs are concrete files, so there is one rule per (toy scene, batch).
for _scene in [n for n, s in config["scenes"].items() if s["kind"] == "toy"]:
    _views = sorted(all_views(_scene))
    _per_job = _scenes.views_per_job(scene_cfg(_scene))
    for _first in range(0, len(_views), _per_job):
        _batch = _views[_first:_first + _per_job]

        rule:
            name:
                "render_toy_views_" + "".join(c if c.isalnum() else "_" for c in _scene) + f"_{_first // _per_job:03d}"
            input:
                mesh=f"results/{_scene}/capture/gt/mesh.ply",
                atlas=f"results/{_scene}/capture/gt/atlas.exr",
                cameras=f"results/{_scene}/capture/gt/cameras.json",
                description=f"results/{_scene}/capture/description.yaml",
            output:
                image=[f"results/{_scene}/capture/images/{v}.png" for v in _batch],
                gt=[f"results/{_scene}/capture/gt/{v}.exr" for v in _batch],
                meta=[f"results/{_scene}/capture/meta/{v}.json" for v in _batch],
            params:
                view=_batch,
            log:
                f"results/{_scene}/logs/render_toy_views/{_batch[0]}-{_batch[-1]}.log",
            benchmark:
                f"results/{_scene}/benchmarks/render_toy_views/{_batch[0]}-{_batch[-1]}.tsv"
            threads: 1
            resources:
                mem_mb=4000,
                runtime=20 * len(_batch),
                # gpu: Mitsuba renders with cuda_ad_rgb when a GPU is usable, else on the CPU (render/variant.py).
                gpu=1,
            conda:
                "../envs/capture.yaml"
            script:
                "../workflow/scripts/render_view.py"


rule prepare_mitsuba_scene:
    input:
        description=rules.write_scene_description.output.resolved,
    output:
        cameras="results/{scene}/capture/gt/cameras.json",
        views="results/{scene}/capture/views.json",
        bsdfs="results/{scene}/capture/gt/bsdfs.json",
        gt_mesh="results/{scene}/capture/gt/mesh.ply",
    params:
        stage=lambda w: stage_params("ground_truth"),
    log:
        "results/{scene}/logs/prepare_mitsuba_scene.log",
    benchmark:
        "results/{scene}/benchmarks/prepare_mitsuba_scene.tsv"
    wildcard_constraints:
        scene=MITSUBA_SCENES,
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
        # gpu: loads the scene with the chosen Mitsuba variant, cuda_ad_rgb when a GPU is usable.
        gpu=1,
    conda:
        "../envs/capture.yaml"
    script:
        "../workflow/scripts/prepare_mitsuba_scene.py"


rule render_mitsuba_view:
    input:
        description=rules.write_scene_description.output.resolved,
        cameras=rules.prepare_mitsuba_scene.output.cameras,
    output:
        image="results/{scene}/capture/images/{view}.png",
        gt="results/{scene}/capture/gt/{view}.exr",
        meta="results/{scene}/capture/meta/{view}.json",
    params:
        view=lambda w: w.view,
    log:
        "results/{scene}/logs/render_mitsuba_view/{view}.log",
    benchmark:
        "results/{scene}/benchmarks/render_mitsuba_view/{view}.tsv"
    wildcard_constraints:
        scene=MITSUBA_SCENES,
    threads: 1
    resources:
        mem_mb=4000,
        runtime=20,
        # gpu: Mitsuba renders with cuda_ad_rgb when a GPU is usable, else on the CPU (render/variant.py).
        gpu=1,
    conda:
        "../envs/capture.yaml"
    script:
        "../workflow/scripts/render_mitsuba_view.py"


rule plan_photos:
    input:
        folder=lambda w: scene_cfg(w.scene)["path"],
    output:
        plan="results/{scene}/capture/photos.json",
        views="results/{scene}/capture/views.json",
    params:
        stage=lambda w: {**stage_params("photos"), "heldout": scene_cfg(w.scene).get("heldout", [])},
    log:
        "results/{scene}/logs/plan_photos.log",
    wildcard_constraints:
        scene=PHOTO_SCENES,
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    conda:
        "../envs/capture.yaml"
    script:
        "../workflow/scripts/plan_photos.py"


rule import_photo:
    input:
        plan=rules.plan_photos.output.plan,
    output:
        image="results/{scene}/capture/images/{view}.png",
    params:
        view=lambda w: w.view,
    log:
        "results/{scene}/logs/import_photo/{view}.log",
    benchmark:
        "results/{scene}/benchmarks/import_photo/{view}.tsv"
    wildcard_constraints:
        scene=PHOTO_SCENES,
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    conda:
        "../envs/capture.yaml"
    script:
        "../workflow/scripts/import_photo.py"


rule decode_image:
    input:
        image="results/{scene}/capture/images/{view}.png",
    output:
        linear="results/{scene}/capture/linear/{view}.exr",
    params:
        stage=lambda w: stage_params("colour"),
    log:
        "results/{scene}/logs/decode_image/{view}.log",
    benchmark:
        "results/{scene}/benchmarks/decode_image/{view}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/capture.yaml"
    script:
        "../workflow/scripts/decode_image.py"


rule capture_all:
    input:
        lambda w: expand("results/{scene}/capture/linear/{view}.exr", scene=w.scene, view=all_views(w.scene)),
    output:
        touch("results/{scene}/capture/done"),
    log:
        "results/{scene}/logs/capture_all.log",
    threads: 1
    resources:
        mem_mb=100,
        runtime=1,
    conda:
        "../envs/capture.yaml"
    shell:
        "echo captured > {log}"
