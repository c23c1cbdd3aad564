# Training of the material networks (issue 11) on a synthetic dataset (config train_materials.dataset): the
# method's model ("ours": image, statistics, depth, normals) and the No RP ablation ("no_rp": the image only),
# with the same budget. Outputs results/models/materials/{model}/{weights.pt, report.json, curves.png}; the run
# is resumable (checkpoint.pt beside them). The weights that inference uses by default are the shipped ones
# (resources/models/), copied from here by people, with their report (README, "Material networks").

rule train_materials:
    input:
        training_inputs,
        unpack(warm_start_weights),
    output:
        weights="results/models/materials/{model}/weights.pt",
        report="results/models/materials/{model}/report.json",
        curves=report("results/models/materials/{model}/curves.png", category=REPORT_CATEGORY["materials"],
                      subcategory="training", caption="../workflow/report/training_curves.rst"),
    params:
        stage=lambda w: stage_params("train_materials"),
        dataset=lambda w: f"results/{training_dataset()[0]}",
        train_configs=lambda w: _dataset.configuration_names(training_dataset()[1])["train"],
        eval_configs=lambda w: _dataset.configuration_names(training_dataset()[1])["eval"],
        network=lambda w: {**config["material_network"], **MATERIAL_MODELS[w.model]},
        loss=lambda w: stage_params("material_loss"),
        model=lambda w: w.model,
    wildcard_constraints:
        model="|".join(MATERIAL_MODELS),
    log:
        "results/models/materials/{model}/train.log",
    benchmark:
        "results/models/materials/{model}/benchmark.tsv"
    threads: 2
    resources:
        mem_mb=12000,
        runtime=1440,
        gpu=1,
    conda:
        "../envs/dense.yaml"
    script:
        "../workflow/scripts/train_materials.py"
