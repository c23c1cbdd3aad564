# Structure from motion on the training views, and its evaluation against ground truth (toy scenes).


checkpoint run_sfm:
    input:
        lambda w: expand("results/{scene}/capture/images/{view}.png", scene=w.scene, view=train_views(w.scene)),
        views="results/{scene}/capture/views.json",
    output:
        cameras="results/{scene}/sfm/cameras.json",
        points="results/{scene}/sfm/points.ply",
        model=directory("results/{scene}/sfm/model"),
        attempts="results/{scene}/sfm/attempts.json",
    params:
        stage=lambda w: stage_params("sfm"),
        images=lambda w: f"results/{w.scene}/capture/images",
    log:
        "results/{scene}/logs/run_sfm.log",
    benchmark:
        "results/{scene}/benchmarks/run_sfm.tsv"
    threads: 2
    resources:
        mem_mb=8000,
        runtime=60,
        # no gpu: pycolmap runs on the CPU (Device.cpu), with the job's threads.
    conda:
        "../envs/sfm.yaml"
    script:
        "../workflow/scripts/run_sfm.py"


rule evaluate_sfm:
    input:
        cameras=rules.run_sfm.output.cameras,
        model=rules.run_sfm.output.model,
        attempts=rules.run_sfm.output.attempts,
        truth="results/{scene}/capture/gt/cameras.json",
        views="results/{scene}/capture/views.json",
    output:
        report="results/{scene}/report/sfm.json",
        aligned="results/{scene}/sfm/cameras_aligned.json",
    log:
        "results/{scene}/logs/evaluate_sfm.log",
    benchmark:
        "results/{scene}/benchmarks/evaluate_sfm.tsv"
    wildcard_constraints:
        scene=SYNTHETIC_SCENES,
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/sfm.yaml"
    script:
        "../workflow/scripts/evaluate_sfm.py"
