# hybridscene: photos -> hybrid IBR views and an editable PBR asset. Stages live in rules/*.smk.
import os

from snakemake.utils import min_version, validate

min_version("9.0")


configfile: os.path.join(workflow.basedir, "config/config.yaml")


validate(config, os.path.join(workflow.basedir, "config/schema.yaml"))


include: "rules/common.smk"
include: "rules/capture.smk"
include: "rules/sfm.smk"
include: "rules/dense.smk"
include: "rules/texture.smk"
include: "rules/harmonize.smk"
include: "rules/dataset.smk"
include: "rules/materials.smk"
include: "rules/training.smk"
include: "rules/evaluate_materials.smk"
include: "rules/ibr.smk"
include: "rules/rerender.smk"
include: "rules/neural.smk"
include: "rules/report.smk"


# The HTML report's front page (snakemake --report: rules/report.smk).
report: "workflow/report/workflow.rst"


rule all:
    default_target: True
    input:
        "results/toy/mesh/textured.obj",
        "results/toy/report/sfm.json",
        "results/toy/report/mvs.json",
        "results/toy/report/texture.json",
        "results/toy/atlas.exr",
        "results/toy/report/rerender.json",  # the example edits (config/edits/), compared with the full setting
