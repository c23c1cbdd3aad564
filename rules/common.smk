# Helpers shared by the rules: scene kinds, view lists, stage parameters.
from hybridscene.data import scenes as _scenes
# The HTML report's category per stage family: report(..., category=REPORT_CATEGORY[family]) (rules/report.smk).
from hybridscene.eval.report_files import CATEGORIES as REPORT_CATEGORY


def _scene_names(kind):
    names = [n for n, s in config["scenes"].items() if s["kind"] == kind]
    # A regex that matches nothing when there is no scene of this kind.
    return "|".join(names) if names else "(?!x)x"


TOY_SCENES = _scene_names("toy")
MITSUBA_SCENES = _scene_names("mitsuba")
PHOTO_SCENES = _scene_names("photos")
SYNTHETIC_SCENES = "|".join(n for n in (TOY_SCENES, MITSUBA_SCENES) if n != "(?!x)x") or "(?!x)x"


wildcard_constraints:
    scene="[^/]+",
    view="[^/]+",


REPO = workflow.basedir


def scene_cfg(scene):
    """The scene's config entry, with the description path made absolute (relative to the repository)."""
    cfg = dict(config["scenes"][scene])
    if "description" in cfg:
        cfg["description"] = os.path.join(REPO, cfg["description"])
    return cfg


def train_views(scene):
    return _scenes.scene_views(scene_cfg(scene))[0]


def all_views(scene):
    train, heldout = _scenes.scene_views(scene_cfg(scene))
    return train + heldout


def stage_params(section):
    """The config section of a stage, as the dict its parameter dataclass is built from."""
    return dict(config.get(section, {}))


def registered_views(scene):
    """Training views that SfM registered (known once the run_sfm checkpoint has run)."""
    import json

    cameras = checkpoints.run_sfm.get(scene=scene).output.cameras
    with open(cameras) as f:
        return [v["name"] for v in json.load(f)["views"]]


def is_synthetic(scene):
    """Toy and Mitsuba scenes carry ground truth (true cameras, depth, materials)."""
    return scene_cfg(scene)["kind"] in ("toy", "mitsuba")


def dense_images(w):
    """Linear undistorted images of the registered views (inputs of the dense stages)."""
    return expand("results/{scene}/mvs/images/{view}.exr", scene=w.scene, view=registered_views(w.scene))


def dense_depths(kind):
    """Input function: the depth maps of kind "depth_raw", "depth_geom" or "depth" of all registered views."""
    def inputs(w):
        return expand("results/{scene}/mvs/{kind}/{view}.exr", scene=w.scene, kind=kind,
                      view=registered_views(w.scene))

    return inputs


def _heldout_files(w, pattern):
    """``pattern`` ("results/{scene}/...{view}...") for every held-out view of the scene."""
    return expand(pattern, scene=w.scene, view=_scenes.scene_views(scene_cfg(w.scene))[1])


def heldout_images(w):
    """Linear captured images of the held-out views."""
    return _heldout_files(w, "results/{scene}/capture/linear/{view}.exr")


def heldout_photos(w):
    """The captured 8-bit images of the held-out views (register_heldout)."""
    return _heldout_files(w, "results/{scene}/capture/images/{view}.png")


def registered_heldout(scene):
    """Held-out views that register_heldout registered (known once that checkpoint has run)."""
    import json

    with open(checkpoints.register_heldout.get(scene=scene).output.metric) as f:
        return [v["name"] for v in json.load(f)["views"]]


def heldout_truth(w):
    """Ground truth (capture/gt/{view}.exr: radiance before exposure and white balance) of the held-out views."""
    return _heldout_files(w, "results/{scene}/capture/gt/{view}.exr")


# Materials (rules/materials.smk).
# Colours of the statistics by material_stats.image_source (folders under results/{scene}/); "harmonized" is the
# folder harmonize.images selects (HARMONIZED_FOLDERS).
STATS_IMAGE_FOLDERS = {"linear": "mvs/images", "harmonized": "harmonize/images"}


def stats_image_folder(w):
    if config["material_stats"]["image_source"] == "harmonized":
        return harmonized_folder(w)
    return f"results/{w.scene}/{STATS_IMAGE_FOLDERS[config['material_stats']['image_source']]}"


def stats_images(w):
    """The images of every registered view: each view's statistics read the views that see its pixels."""
    return expand("{folder}/{view}.exr", folder=stats_image_folder(w), view=registered_views(w.scene))


def stats_mesh(w):
    """material_stats.mesh_source: the global MVS mesh, or the true mesh of a synthetic scene."""
    if config["material_stats"]["mesh_source"] == "ground_truth":
        if not is_synthetic(w.scene):
            raise ValueError(f"material_stats.mesh_source: ground_truth needs a synthetic scene, {w.scene} is of kind "
                             f"{scene_cfg(w.scene)['kind']}")
        return f"results/{w.scene}/capture/gt/mesh.ply"
    return f"results/{w.scene}/mvs/global_mesh.ply"


def stats_surfaces(w):
    return expand("results/{scene}/materials/surface/{view}.exr", scene=w.scene, view=registered_views(w.scene))


def material_weights(model=None, source=None):
    """The weights file of ``model`` (default predict_materials.model) from ``source`` (default
    predict_materials.weights): the shipped weights, or those the train_materials rule writes."""
    model = model or config["predict_materials"]["model"]
    if (source or config["predict_materials"]["weights"]) == "trained":
        return f"results/models/materials/{model}/weights.pt"
    return os.path.join(REPO, f"resources/models/materials_{model}.pt")


def material_views(w):
    """The per-view material maps (predict_materials) of every registered view."""
    return expand("results/{scene}/materials/views/{view}.exr", scene=w.scene, view=registered_views(w.scene))


def merge_geometry(w):
    """merge_materials.geometry: the mesh the atlas belongs to and the atlas whose size it takes (``reference``;
    none for a provided mesh without a true atlas: merge_materials.resolution)."""
    if config["merge_materials"]["geometry"] == "provided":
        if not is_synthetic(w.scene):
            raise ValueError(f"merge_materials.geometry: provided needs a synthetic scene, {w.scene} is of kind "
                             f"{scene_cfg(w.scene)['kind']}")
        out = {"mesh": f"results/{w.scene}/capture/gt/mesh.ply"}
        if scene_cfg(w.scene)["kind"] == "toy":
            out["reference"] = f"results/{w.scene}/capture/gt/atlas.exr"
        return out
    return {"mesh": f"results/{w.scene}/mesh/textured.ply", "reference": f"results/{w.scene}/mesh/texture.exr"}


# Training of the material networks (rules/training.smk).
# The network section of each model: material_network, with the inputs of the model.
MATERIAL_MODELS = {"ours": {"inputs": "stats"}, "no_rp": {"inputs": "image"}}


def training_dataset():
    """(section, DatasetParams) of the dataset the material networks train on (train_materials.dataset)."""
    section = config["train_materials"]["dataset"]
    return section, _DATASET_PARAMS[section]


def training_inputs(w):
    """Every view's statistics, photograph and ground truth of the training dataset, and the true cameras."""
    section, p = training_dataset()
    return expand("results/{section}/{config}/{kind}", section=section, config=_dataset.all_configurations(p),
                  kind=[f"stats/{v}.exr" for v in _dataset.view_names(p)] + ["capture/gt/cameras.json"])


def warm_start_weights(w):
    """{"shipped": the model's shipped weights} when train_materials.warm_start is on, else {}."""
    if not config["train_materials"].get("warm_start", False):
        return {}
    return {"shipped": material_weights(w.model, "shipped")}


# Harmonization (rules/harmonize.smk). The images harmonize.images selects (folders under results/{scene}/).
HARMONIZED_FOLDERS = {"raw": "mvs/images", "baseline": "harmonize_baseline/images", "ours": "harmonize/images"}


def harmonized_folder(w):
    return f"results/{w.scene}/{HARMONIZED_FOLDERS[config['harmonize']['images']]}"


def harmonized_images(w):
    """The selected harmonized (or raw) images of every registered view."""
    return expand("{folder}/{view}.exr", folder=harmonized_folder(w), view=registered_views(w.scene))


def harmonize_method_images(stage):
    """Input function: the images of the registered views under results/{scene}/{stage}/images."""
    def inputs(w):
        return expand("results/{scene}/{stage}/images/{view}.exr", scene=w.scene, stage=stage,
                      view=registered_views(w.scene))

    return inputs


def harmonize_masks(w):
    return expand("results/{scene}/harmonize/masks/{view}.exr", scene=w.scene, view=registered_views(w.scene))


def harmonize_infos(w):
    return expand("results/{scene}/harmonize/info/{view}.json", scene=w.scene, view=registered_views(w.scene))


# Evaluation of the materials (rules/evaluate_materials.smk).
def evaluation_weights(w):
    """{"weights_<model>"}: the weights (evaluate_materials.weights) of each network of evaluate_materials.models;
    a shipped file that is missing stops the planning, naming it."""
    from hybridscene.core.params import from_mapping
    from hybridscene.eval.material_metrics import EvaluateMaterialsParams

    p = from_mapping(EvaluateMaterialsParams, config.get("evaluate_materials", {}), "evaluate_materials")
    unknown = [m for m in p.models if m not in MATERIAL_MODELS]
    if unknown:
        raise ValueError(f"evaluate_materials.models: {unknown} not among the trained models {list(MATERIAL_MODELS)}")
    out = {}
    for m in p.models:
        path = material_weights(m, p.weights)
        if p.weights == "shipped" and not os.path.exists(path):
            hint = "leave it out (evaluate_materials.models: [ours]) or " if m != "ours" else ""
            raise ValueError(f"evaluate_materials: the shipped weights of {m} are missing: {path}; {hint}evaluate "
                             f"trained weights (evaluate_materials.weights: trained, the train_materials rule)")
        out[f"weights_{m}"] = path
    return out


def material_means_inputs(w):
    """The true views of every training configuration of the dataset (the constant baseline's means)."""
    p = _DATASET_PARAMS[w.dataset]
    return expand("results/{dataset}/{config}/capture/gt/{view}.exr", dataset=w.dataset,
                  config=_dataset.configuration_names(p)["train"], view=_dataset.view_names(p))


def evaluation_config_inputs(w):
    """The files a dataset configuration's evaluation reads: photographs, true views, statistics."""
    views = _dataset.view_names(_DATASET_PARAMS[w.dataset])
    return [f"results/{w.dataset}/{w.config}/{kind}/{v}.{ext}" for kind, ext in
            (("capture/images", "png"), ("capture/gt", "exr"), ("stats", "exr")) for v in views]


def material_reports(w):
    """The per-scene reports of evaluate_materials that report_materials gathers: the dataset's
    evaluate_materials.configurations, or the one toy scene."""
    if w.name in DATASETS:
        return expand("results/{name}/report/materials/{config}.json", name=w.name,
                      config=config["evaluate_materials"]["configurations"])
    return [f"results/{w.name}/report/materials/{w.name}.json"]


def toy_evaluation_inputs(w):
    """A toy scene's evaluation reads: the statistics' images, the statistics and the true views of the registered
    views."""
    views = registered_views(w.scene)
    return (stats_images(w) + expand("results/{scene}/materials/stats/{view}.exr", scene=w.scene, view=views)
            + expand("results/{scene}/capture/gt/{view}.exr", scene=w.scene, view=views))


def harmonize_reference(w):
    """harmonize.passes: the texture harmonize_view harmonizes towards (1: the raw bake; 2: the bake of the
    globally normalized views)."""
    if config["harmonize"]["passes"] == 2:
        return f"results/{w.scene}/harmonize/normalized/texture.exr"
    return f"results/{w.scene}/mesh/texture.exr"


def variance_folder(w):
    """The images of the variance mesh: the globally normalized views with harmonize.passes 2, else the raw."""
    sub = "harmonize/normalized/images" if config["harmonize"]["passes"] == 2 else "mvs/images"
    return f"results/{w.scene}/{sub}"


def variance_images(w):
    return expand("{folder}/{view}.exr", folder=variance_folder(w), view=registered_views(w.scene))


def normalized_images(w):
    return expand("results/{scene}/harmonize/normalized/images/{view}.exr", scene=w.scene,
                  view=registered_views(w.scene))


# IBR (rules/ibr.smk). IBR_METHODS: the renderers, in the order of hybridscene.ibr.novel_view.METHODS.
IBR_METHODS = ("tm", "ulr", "pvm_h", "pvm", "hybrid")


def pvm_meshes(w):
    """Every registered view's per-view mesh and the depth vote's coarser copy."""
    return expand("results/{scene}/ibr/pvm/{level}{view}.ply", scene=w.scene, view=registered_views(w.scene),
                  level=("", "vote/"))


def ibr_images_folder(w):
    """Input images of the IBR renderers: linear ("raw") or those harmonize.images selects ("harmonized")."""
    return harmonized_folder(w) if w.inputs == "harmonized" else f"results/{w.scene}/mvs/images"


def ibr_inputs(w):
    """The images, global mesh, texture and (harmonized) view-dependent texture of the {inputs} set."""
    out = {"images": expand("{folder}/{view}.exr", folder=ibr_images_folder(w), view=registered_views(w.scene)),
           "textured": f"results/{w.scene}/mesh/textured.ply"}
    if w.inputs == "harmonized":
        out.update(texture=f"results/{w.scene}/mesh/textured_harmonized.exr",
                   vd_texture=f"results/{w.scene}/harmonize/vd_texture.exr")
    else:
        out["texture"] = f"results/{w.scene}/mesh/texture.exr"
    return out


def is_photo_scene(scene):
    return scene_cfg(scene)["kind"] == "photos"


def novel_cameras(w):
    """render_novel_view.cameras ('{scene}' replaced; metric frame), or the synthetic scene's true cameras (its
    held-out views), or a photo scene's held-out views registered into its SfM model (register_heldout)."""
    path = config["render_novel_view"]["cameras"]
    if path:
        return path.replace("{scene}", w.scene)
    if is_photo_scene(w.scene):
        return f"results/{w.scene}/mvs/heldout_cameras.json"
    return f"results/{w.scene}/capture/gt/cameras.json"


def novel_views(w):
    """The novel views: every camera of render_novel_view.cameras, the synthetic scene's held-out views, or the
    photo scene's held-out views that registered (register_heldout)."""
    if config["render_novel_view"]["cameras"]:
        import json

        with open(novel_cameras(w)) as f:
            return [v["name"] for v in json.load(f)["views"]]
    if is_photo_scene(w.scene):
        return registered_heldout(w.scene)
    return _scenes.scene_views(scene_cfg(w.scene))[1]


def ibr_frames(w):
    """The frames, info files and path of every evaluate_ibr.inputs set at the held-out views, and their truth (a
    photo scene: its registered held-out photos, undistorted and linear)."""
    views = novel_views(w)
    return (expand("results/{scene}/ibr/{inputs}/{method}/{view}.exr", scene=w.scene,
                   inputs=config["evaluate_ibr"]["inputs"], method=IBR_METHODS, view=views)
            + expand("results/{scene}/ibr/{inputs}/info/{view}.json", scene=w.scene,
                     inputs=config["evaluate_ibr"]["inputs"], view=views)
            + expand("results/{scene}/ibr/{inputs}/path.json", scene=w.scene, inputs=config["evaluate_ibr"]["inputs"])
            + (expand("results/{scene}/mvs/heldout/images/{view}.exr", scene=w.scene, view=views)
               if is_photo_scene(w.scene) else expand("results/{scene}/capture/gt/{view}.exr", scene=w.scene,
                                                      view=views)))


def sweep_ibr_inputs(w):
    """The render_novel_view inputs of sweep_ibr.inputs; the sweep_ibr section checked first, so that an unknown
    parameter or an empty value list stops the planning (hybridscene.ibr.sweep.settings says which)."""
    from types import SimpleNamespace

    from hybridscene.core.params import from_mapping
    from hybridscene.ibr.novel_view import IbrParams
    from hybridscene.ibr.sweep import SweepIbrParams, settings

    sweep = from_mapping(SweepIbrParams, config.get("sweep_ibr", {}), "sweep_ibr")
    settings(from_mapping(IbrParams, config.get("render_novel_view", {}), "render_novel_view"), sweep)
    return ibr_inputs(SimpleNamespace(scene=w.scene, inputs=sweep.inputs))


def sweep_ibr_images_folder(w):
    from types import SimpleNamespace

    return ibr_images_folder(SimpleNamespace(scene=w.scene, inputs=config["sweep_ibr"]["inputs"]))


# The HTML report (rules/report.smk): its inputs are what exists of the scene when Snakemake plans it.
def report_studies(w):
    """The study tables and plots that exist: the scene's, the training dataset's, the shipped weights' curves."""
    from hybridscene.eval.report_files import shipped_curves, study_files

    weights = config["predict_materials"]["weights"]
    files = study_files([f"results/{w.scene}/report", f"results/{training_dataset()[0]}/report"],
                        shipped_curves(weights, list(MATERIAL_MODELS), REPO))
    return [str(p) for p in files]


def existing_report_roots(w):
    """The results of the scene besides its summary that the report covers, those that exist."""
    import os

    from hybridscene.eval.report_files import report_roots

    return [p for p in report_roots(w.scene, training_dataset()[0], config["predict_materials"]["weights"],
                                    list(MATERIAL_MODELS)) if os.path.exists(p)]


def report_study_category(w):
    """The report category of a study file (wildcard study)."""
    from hybridscene.eval.report_files import study_category

    return study_category(w.study)


# Re-rendering (rules/rerender.smk): the asset the edits apply to, the edit files (config/edits/ of the
# repository) and what they name.
def rerender_asset(w):
    """Mesh, atlas and cameras the edits apply to (rerender.asset), plus the scene description (capture lights)."""
    if config["rerender"]["asset"] == "truth":
        if not is_synthetic(w.scene):
            raise ValueError(f"rerender.asset: truth needs a synthetic scene, {w.scene} is of kind "
                             f"{scene_cfg(w.scene)['kind']}")
        out = {"mesh": f"results/{w.scene}/capture/gt/mesh.ply", "atlas": f"results/{w.scene}/capture/gt/atlas.exr",
               "cameras": f"results/{w.scene}/capture/gt/cameras.json"}
    else:
        out = {"mesh": f"results/{w.scene}/mesh.ply", "atlas": f"results/{w.scene}/atlas.exr",
               "cameras": f"results/{w.scene}/mvs/cameras.json"}
    if is_synthetic(w.scene):
        out["description"] = f"results/{w.scene}/capture/description.yaml"
    return out


def edit_file(w):
    return os.path.join(REPO, f"config/edits/{w.edit}.yaml")


def edit_inputs(w):
    """The edit file and the files it names (objects, environment maps)."""
    from hybridscene.render.edits import load_edit

    return [edit_file(w)] + [str(p) for p in load_edit(edit_file(w)).files]


def edit_views(edit):
    from hybridscene.render.edits import load_edit, view_names

    return view_names(load_edit(os.path.join(REPO, f"config/edits/{edit}.yaml")))


def edit_frames(edit):
    from hybridscene.render.edits import load_edit, path_frames

    return path_frames(load_edit(os.path.join(REPO, f"config/edits/{edit}.yaml")))


def existing_reports(w):
    """The stage reports of the scene that exist now (eval.summary.STAGES): the summary's declared inputs."""
    import os

    from hybridscene.eval.summary import STAGES

    return [p for p in (f"results/{w.scene}/report/{r}" for _, _, r, _ in STAGES if r) if os.path.exists(p)]


# Neural rendering (rules/neural.smk): the variable scenes of config neural.scenes (resources/variable_scenes/).
NEURAL_SCENES = "|".join(config.get("neural", {}).get("scenes", ["cornell", "dataset_room"])) or "(?!x)x"


def neural_scene(w):
    return os.path.join(REPO, f"resources/variable_scenes/{w.vscene}.yaml")
