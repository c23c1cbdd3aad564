# The synthetic training dataset (issue 9): procedural room configurations, all views of a configuration rendered
# in one job, and the dataset's report. One dataset per config section: "dataset" (the default, what training
# uses) and "dataset_tiny" (CI); each writes results/<section>/:
#   configs/{config}.yaml                                   one scene description per configuration
#   {config}/capture/{images,gt,meta}/view_NNN.{png,exr,json}  as a toy capture
#   {config}/capture/gt/{mesh.ply,cameras.json}, {config}/stats.json
#   report/dataset.json, report/dataset.png, report/dataset_contact.png
# Configurations are train_<n> (training rooms) and eval_<n> (dataset.eval_rooms only).
from hybridscene.data import dataset as _dataset

DATASETS = ("dataset", "dataset_tiny")
# The parameters of each dataset section, checked when the workflow is parsed.
_DATASET_PARAMS = {section: _dataset.section_params(config[section], section) for section in DATASETS}


wildcard_constraints:
    dataset="|".join(DATASETS),
    config="(train|eval)_[0-9]+",


rule dataset_config:
    output:
        configuration="results/{dataset}/configs/{config}.yaml",
    params:
        # What one configuration depends on: the section without its counts (raising them adds configurations).
        stage=lambda w: {k: v for k, v in config[w.dataset].items() if k not in _dataset.NOT_PER_CONFIGURATION},
        name=lambda w: w.config,
        dataset=lambda w: w.dataset,
    log:
        "results/{dataset}/logs/dataset_config/{config}.log",
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    conda:
        "../envs/dataset.yaml"
    script:
        "../workflow/scripts/dataset_config.py"


# One render rule per dataset section: its outputs list every view, and the number of views is the section's.
for _section in DATASETS:
    _views = _dataset.view_names(_DATASET_PARAMS[_section])

    rule:
        name:
            f"render_{_section}_config"
        input:
            configuration=f"results/{_section}/configs/{{config}}.yaml",
        output:
            expand(f"results/{_section}/{{config}}/capture/images/{{view}}.png", view=_views, allow_missing=True),
            expand(f"results/{_section}/{{config}}/capture/gt/{{view}}.exr", view=_views, allow_missing=True),
            expand(f"results/{_section}/{{config}}/capture/meta/{{view}}.json", view=_views, allow_missing=True),
            mesh=f"results/{_section}/{{config}}/capture/gt/mesh.ply",
            cameras=f"results/{_section}/{{config}}/capture/gt/cameras.json",
            stats=f"results/{_section}/{{config}}/stats.json",
        params:
            stage=lambda w: stage_params("ground_truth"),
            capture=lambda w, section=_section: f"results/{section}/{w.config}/capture",
        log:
            f"results/{_section}/logs/render_dataset_config/{{config}}.log",
        benchmark:
            f"results/{_section}/benchmarks/render_dataset_config/{{config}}.tsv"
        threads: 2
        resources:
            mem_mb=4000,
            runtime=30,
            # gpu: Mitsuba renders with cuda_ad_rgb when a GPU is usable, else on the CPU (render/variant.py).
            gpu=1,
        conda:
            "../envs/dataset.yaml"
        script:
            "../workflow/scripts/render_dataset_config.py"


rule report_dataset:
    input:
        # view_000 (photo and ground truth) of the configurations the contact sheet shows
        lambda w: expand("results/{dataset}/{config}/capture/{kind}", dataset=w.dataset,
                         config=_dataset.contact_configurations(_dataset.all_configurations(_DATASET_PARAMS[w.dataset]),
                                                                _DATASET_PARAMS[w.dataset].contact_sheet),
                         kind=("images/view_000.png", "gt/view_000.exr")),
        stats=lambda w: expand("results/{dataset}/{config}/stats.json", dataset=w.dataset,
                               config=_dataset.all_configurations(_DATASET_PARAMS[w.dataset])),
    output:
        report="results/{dataset}/report/dataset.json",
        plot=report("results/{dataset}/report/dataset.png", category=REPORT_CATEGORY["dataset"],
                    caption="../workflow/report/dataset_plot.rst"),
        contact=report("results/{dataset}/report/dataset_contact.png", category=REPORT_CATEGORY["dataset"],
                       caption="../workflow/report/dataset_contact.rst"),
    params:
        stage=lambda w: dict(config[w.dataset]),
    log:
        "results/{dataset}/logs/report_dataset.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    conda:
        "../envs/dataset.yaml"
    script:
        "../workflow/scripts/report_dataset.py"


# The reprojected statistics of every view of a configuration (the training inputs of the material networks), from
# its true geometry and its photographs; one job per configuration (its images are read once for all its views).
for _section in DATASETS:
    _views = _dataset.view_names(_DATASET_PARAMS[_section])

    rule:
        name:
            f"stats_{_section}_config"
        input:
            expand(f"results/{_section}/{{config}}/capture/images/{{view}}.png", view=_views, allow_missing=True),
            expand(f"results/{_section}/{{config}}/capture/gt/{{view}}.exr", view=_views, allow_missing=True),
            cameras=f"results/{_section}/{{config}}/capture/gt/cameras.json",
        output:
            expand(f"results/{_section}/{{config}}/stats/{{view}}.exr", view=_views, allow_missing=True),
        params:
            stage=lambda w: stage_params("material_stats"),
            capture=lambda w, section=_section: f"results/{section}/{w.config}/capture",
            stats=lambda w, section=_section: f"results/{section}/{w.config}/stats",
        log:
            f"results/{_section}/logs/stats_dataset_config/{{config}}.log",
        benchmark:
            f"results/{_section}/benchmarks/stats_dataset_config/{{config}}.tsv"
        threads: 1
        resources:
            mem_mb=3000,
            runtime=30,
            gpu=1,
        conda:
            "../envs/dense.yaml"
        script:
            "../workflow/scripts/dataset_stats.py"
