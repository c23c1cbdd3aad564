# Dense geometry: metric cameras, per-view depth maps (one job per view), fusion, the global mesh.


def dense_images(w):
    return expand("results/{scene}/dense/images/{view}.exr", scene=w.scene, view=registered_views(w.scene))


def dense_depths(kind):
    def inputs(w):
        return expand("results/{scene}/dense/{kind}/{view}.exr", scene=w.scene, kind=kind,
                      view=registered_views(w.scene))

    return inputs


rule metric_cameras:
    input:
        cameras=rules.run_sfm.output.cameras,
        points=rules.run_sfm.output.points,
        alignment=lambda w: rules.evaluate_sfm.output.report if is_synthetic(w.scene) else [],
    output:
        metric="results/{scene}/dense/cameras.json",
        metric_points="results/{scene}/dense/points.ply",
        transform="results/{scene}/dense/transform.json",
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


rule decode_undistorted:
    input:
        rules.run_sfm.output.model,
    output:
        linear="results/{scene}/dense/images/{view}.exr",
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
