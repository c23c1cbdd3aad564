# Neural rendering for training data (issue 14): per variable scene (resources/variable_scenes/<vscene>.yaml,
# config neural.scenes) train the neural renderer with active exploration and with the uniform ablation, measure
# it against Mitsuba path tracing (plain and + OIDN) at matched error, run the budgeted training and active
# exploration squared, and write results/<vscene>/report/neural.{json,png}. Training is resumable
# (results/<vscene>/neural/<mode>/checkpoint.pt).

rule train_neural:
    input:
        scene=neural_scene,
    output:
        weights="results/{vscene}/neural/{mode}/weights.pt",
        report="results/{vscene}/neural/{mode}/report.json",
        curves="results/{vscene}/neural/{mode}/curves.png",
    params:
        stage=lambda w: stage_params("neural"),
        generator=lambda w: stage_params("neural_generator"),
        exploration=lambda w: stage_params("neural_exploration"),
        mode=lambda w: w.mode,
    wildcard_constraints:
        vscene=NEURAL_SCENES,
        mode="active|uniform",
    log:
        "results/{vscene}/logs/train_neural_{mode}.log",
    benchmark:
        "results/{vscene}/benchmarks/train_neural_{mode}.tsv"
    # one torch thread (its render worker's Dr.Jit gets 2): the two modes can run side by side on 2 cores (the
    # local profile's single `gpu` slot runs them one after the other)
    threads: 1
    resources:
        mem_mb=6000,
        runtime=180,
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/train_neural.py"


rule measure_neural:
    input:
        scene=neural_scene,
        weights="results/{vscene}/neural/active/weights.pt",
    output:
        measure="results/{vscene}/neural/measure.json",
        preview="results/{vscene}/report/neural_frames.png",
    params:
        stage=lambda w: stage_params("neural"),
    wildcard_constraints:
        vscene=NEURAL_SCENES,
    log:
        "results/{vscene}/logs/measure_neural.log",
    benchmark:
        "results/{vscene}/benchmarks/measure_neural.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/measure_neural.py"


rule budget_neural:
    input:
        scene=neural_scene,
        weights="results/{vscene}/neural/active/weights.pt",
        training="results/{vscene}/neural/active/report.json",
    output:
        budget="results/{vscene}/neural/budget.json",
    params:
        stage=lambda w: stage_params("neural"),
    wildcard_constraints:
        vscene=NEURAL_SCENES,
    log:
        "results/{vscene}/logs/budget_neural.log",
    benchmark:
        "results/{vscene}/benchmarks/budget_neural.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=90,
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/budget_neural.py"


rule report_neural:
    input:
        measure="results/{vscene}/neural/measure.json",
        budget="results/{vscene}/neural/budget.json",
        active="results/{vscene}/neural/active/report.json",
        uniform="results/{vscene}/neural/uniform/report.json",
    output:
        report="results/{vscene}/report/neural.json",
        plot="results/{vscene}/report/neural.png",
    wildcard_constraints:
        vscene=NEURAL_SCENES,
    log:
        "results/{vscene}/logs/report_neural.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/report_neural.py"
