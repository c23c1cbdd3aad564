# Template of config/schema.yaml (python -m hybridscene.core.config_schema --write config/schema.yaml).
# Hand-written here: the top level and the scenes. Stage sections name their parameter dataclass
# (x-params: module:Class; x-exclude: fields a rule fills from elsewhere), single keys a dataclass field
# (x-param: module:Class.field); their properties, types, defaults, bounds and descriptions are generated.
$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Configuration of the hybridscene pipeline. Every key has a description and a default; unknown keys
  are errors. Stage sections are passed as they are to the stage's parameter dataclass.
type: object
additionalProperties: false
properties:
  scenes:
    description: Scenes by name; the name is the {scene} wildcard in results/{scene}/...
    type: object
    default:
      toy: {kind: toy, description: resources/scenes/toy/scene.yaml}
    additionalProperties:
      type: object
      additionalProperties: false
      required: [kind]
      properties:
        kind:
          description: >
            toy: generated and rendered from a description; mitsuba: a Mitsuba XML scene (the description's
            mitsuba_xml) rendered with the description's camera rig; photos: a folder of 8-bit photos.
          type: string
          enum: [toy, mitsuba, photos]
          default: toy
        description:
          description: >
            (toy, mitsuba) YAML scene description, relative to the repository root. Its camera_rig,
            capture (with the capture seed) and render sections are read by hybridscene.data.camera_rig and
            hybridscene.data.capture.
          type: string
          default: resources/scenes/toy/scene.yaml
        overrides:
          x-param: hybridscene.data.scenes:DescriptionParams.overrides
          description: >
            (toy, mitsuba) values merged (deeply) over the scene description, e.g.
            {camera_rig: {n_views: 16}, capture: {seed: 1}, render: {spp: 8}}.
        path:
          description: (photos) folder holding the photos (JPEG/PNG, 8-bit sRGB).
          type: string
          default: ""
        heldout:
          x-param: hybridscene.data.photos:PhotoPlanParams.heldout
          description: (photos) photo stems kept out of SfM for evaluation.
        metres_per_unit:
          x-param: hybridscene.geometry.align:MetricParams.metres_per_unit
          description: >
            (photos) metres per SfM unit for the stages that need metric scale (synthetic scenes take it
            from the alignment to their true cameras).
  colour:
    description: How 8-bit images are decoded to linear at the entrance of the pipeline.
    x-params: hybridscene.core.colour:DecodeParams
  photos:
    description: Import of a folder of photos (kind photos).
    x-params: hybridscene.data.photos:PhotoPlanParams
    x-exclude: [heldout]
  ground_truth:
    description: >
      Material classes of the ground-truth surfaces (per-class geometry metrics) and the tessellation of
      analytic Mitsuba shapes in the ground-truth mesh (build_toy_scene, prepare_mitsuba_scene).
    x-params: hybridscene.core.material_classes:GroundTruthParams
  sfm:
    description: Structure from motion with pycolmap (CPU).
    x-params: hybridscene.geometry.colmap_utils:SfmParams
  register_heldout:
    description: Held-out views registered into the finished SfM model (absolute pose against its 3D points).
    x-params: hybridscene.geometry.colmap_utils:RegisterParams
  select_views:
    description: Neighbour views and depth ranges for MVS.
    x-params: hybridscene.geometry.view_selection:SelectParams
  estimate_depth:
    description: Per-view depth estimation (plane sweep, ZNCC, PatchMatch propagation of slanted planes).
    x-params: hybridscene.geometry.plane_sweep:DepthParams
  refine_depth:
    description: Geometric refinement of the depth maps (PatchMatch with a reprojection-error cost).
    x-params: hybridscene.geometry.depth_refinement:RefineParams
  filter_depth:
    description: Multi-view geometric consistency filter of the depth maps.
    x-params: hybridscene.geometry.depth_filter:FilterParams
  fuse_depth:
    description: Fusion of the filtered depth maps into points (pycolmap stereo_fusion).
    x-params: hybridscene.geometry.colmap_dense:FusionParams
  mesh_points:
    description: The global mesh from the fused points (screened Poisson, cleaning, decimation).
    x-params: hybridscene.geometry.meshing:MeshingParams
  evaluate_mvs:
    description: Depth and mesh accuracy against the ground truth.
    x-params: hybridscene.eval.geometry_metrics:EvaluateMvsParams
  texture_mesh:
    description: UV unwrapping and texture baking of the global mesh.
    x-params: hybridscene.geometry.texturing:TextureParams
  evaluate_texture:
    description: Held-out view rendering of the textured mesh.
    x-params: hybridscene.eval.image_metrics:EvaluateTextureParams
  harmonize:
    description: Which images the later stages read as harmonized (material_stats.image_source harmonized, the rebake).
    x-params: hybridscene.appearance.harmonize:HarmonizedImagesParams
  variance_mesh:
    description: >
      Per vertex of the textured mesh, the standard deviation of the views' linear colours (harmonize/variance.ply);
      the visibility and weights of texture baking.
    x-params: hybridscene.geometry.texturing:TextureParams
    x-exclude: [resolution, texels_per_unit, padding, max_chart_cost]
  harmonize_view:
    description: >
      Per-view harmonization (harmonize/images, masks): diffuse gains towards the textured mesh, a graph-cut
      view-dependent mask, Poisson re-injection of the original gradients inside it.
    x-params: hybridscene.appearance.harmonize:HarmonizeParams
  harmonize_baseline:
    description: The baseline (after Huang et al. 2017), a per-image, per-channel tone curve (harmonize_baseline/images).
    x-params: hybridscene.appearance.harmonize:BaselineParams
  vd_texture:
    description: >
      The view-dependent texture (harmonize/vd_texture.exr): per texel the relative spread of the harmonized
      colours of the views that see it; the visibility and weights of texture baking.
    x-params: hybridscene.geometry.texturing:VdTextureParams
    x-exclude: [resolution, texels_per_unit, padding, max_chart_cost]
  evaluate_harmonization:
    description: Evaluation of harmonization against the true radiance of a synthetic scene (report/harmonize.*).
    x-params: hybridscene.eval.harmonization_metrics:EvaluateHarmonizeParams
  dataset:
    description: >
      The synthetic training dataset (rules/dataset.smk, results/dataset/): procedural room configurations,
      their rendered views with ground truth, the report. Evaluation configurations use eval_rooms only.
    x-params: hybridscene.data.dataset:DatasetParams
  dataset_tiny:
    description: The same for CI, in seconds (results/dataset_tiny/).
    x-params: hybridscene.data.dataset:DatasetParams
  material_stats:
    description: Per-view multi-view statistics (min, median, max colour of the views that see each pixel).
    x-params: hybridscene.appearance.view_statistics:StatsParams
  merge_materials:
    description: >
      Texture-space merge of the per-view material maps (materials/views) into results/<scene>/atlas.exr: per
      texel the median of the views that see it, unseen texels filled from neighbours (coverage 0).
    x-params: hybridscene.geometry.material_merge:MergeParams
  predict_materials:
    description: Per-view material maps from the trained networks (materials/views/{view}.exr).
    x-params: hybridscene.materials.inference:PredictParams
  material_network:
    description: Architecture and input encoding of the two material U-Nets with a global track (rules/training.smk).
    x-params: hybridscene.materials.networks:NetworkParams
  material_loss:
    description: Training loss of the material networks (rendering loss under point and SG lights, map L1, MS-SSIM).
    x-params: hybridscene.materials.losses:LossParams
  train_materials:
    description: >
      The training run of the material networks (staged diffuse, specular, joint; resumable; results/models/materials/).
    x-params: hybridscene.materials.training:TrainParams
  evaluate_materials:
    description: >
      Evaluation of the material estimation against the truth (results/<dataset>/report/materials.json, the toy
      scene's report/materials.json): MSE of D, S, R per view and in the atlas, all and glossy pixels, with the
      baselines (No RP, Ours Im., Texture, constant), seconds per stage, re-rendering PSNR and DSSIM.
    x-params: hybridscene.eval.material_metrics:EvaluateMaterialsParams
    properties:
      models:
        x-param: hybridscene.eval.material_metrics:EvaluateMaterialsParams.models
        items: {enum: [ours, no_rp]}
        contains: {const: ours}
        uniqueItems: true
  pvm_mesh:
    description: Per-view meshes (ibr/pvm/{view}.ply) from the filtered depth maps, discontinuities cut.
    x-params: hybridscene.ibr.pvm:PvmMeshParams
  pvm_tiles:
    description: The two-level voxel grid slicing the per-view meshes into tiles (ibr/tiles/index.npz).
    x-params: hybridscene.ibr.pvm:TileParams
  render_novel_view:
    description: >
      Novel views by TM, ULR, PVM-H, PVM (clustered depth filtering) and the hybrid (ibr/{inputs}/{method}/{view}),
      the method's values as defaults.
    x-params: hybridscene.ibr.novel_view:IbrParams
  render_camera_path:
    description: The hybrid's camera path through the held-out views (ibr/{inputs}/path/, MP4 with imageio-ffmpeg).
    x-params: hybridscene.ibr.novel_view:PathParams
  evaluate_ibr:
    description: Held-out evaluation of the IBR renderers (report/ibr.{json,md,png}).
    x-params: hybridscene.eval.ibr_metrics:EvaluateIbrParams
  sweep_ibr:
    description: >
      Accuracy against time of PVM and the hybrid (report/ibr_sweep.{json,md,png}): each listed value of one
      render_novel_view parameter at a time, the others at render_novel_view's values.
    x-params: hybridscene.ibr.sweep:SweepIbrParams
  rerender:
    description: >
      Re-rendering of the recovered asset with the edits of config/edits/ (rerender/{edit}/{view}.exr|png|json, the
      path's MP4, the edited scene as Mitsuba XML) and the chosen settings against the full setting
      (report/rerender.{json,md}).
    x-params: hybridscene.render.simulate:RerenderParams
  neural:
    description: >
      Neural rendering for training data (rules/neural.smk): the variable scenes, frame and patch size, sampling,
      training of the neural renderer, the speed measurement, the budgeted training and active exploration squared.
    x-params: hybridscene.neural.settings:NeuralParams
  neural_generator:
    description: The per-pixel MLP of the neural renderer (after Diolatzis et al. 2022).
    x-params: hybridscene.neural.generator:GeneratorParams
  neural_exploration:
    description: Active exploration of the neural renderer's training (Markov chains, reuse, replay buffer).
    x-params: hybridscene.neural.exploration:ExplorationParams
