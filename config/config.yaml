# Pipeline configuration. Every key is described, with its default, in config/schema.yaml.
# Change a value and rerun: Snakemake reruns only the jobs whose parameters changed and what depends on them.

scenes:
  # The embedded default scene: generated from a description and rendered with Mitsuba.
  toy:
    kind: toy
    description: resources/scenes/toy/scene.yaml
  # The small configuration CI runs end to end.
  toy_tiny:
    kind: toy
    description: resources/scenes/toy/scene.yaml
    overrides:
      camera_rig: {n_views: 16, width: 320, height: 240}
      render: {spp: 8}
  # The toy room with faint, low-contrast textures and a plain glossy sphere (extends the toy description):
  # SfM's default SIFT threshold registers too few views here, the adaptive ladder (sfm.adapt_*) saves it.
  toy_lowtex:
    kind: toy
    description: resources/scenes/toy_lowtex/scene.yaml
  # Its small configuration: toy_tiny's image size and spp, but the full 48-view ring, whose 42 train views
  # register at the ladder's last step (peak threshold 0.001; 6 of 42 at the default). With toy_tiny's 16 views
  # (22.5 degrees apart) 2 of 14 register at every threshold from 0.0067 down to 0.00025 (measured).
  toy_lowtex_tiny:
    kind: toy
    description: resources/scenes/toy_lowtex/scene.yaml
    overrides:
      camera_rig: {width: 320, height: 240}
      render: {spp: 8}
  # A Mitsuba XML scene rendered with a camera rig (resources/scenes/cbox/scene.yaml names the XML).
  cbox:
    kind: mitsuba
    description: resources/scenes/cbox/scene.yaml
  # Your own photos: a folder of JPEG/PNG files (uncomment and set the path).
  # my_room:
  #   kind: photos
  #   path: /data/my_room_photos
  #   metres_per_unit: 1.0

colour:
  transfer: srgb

photos:
  long_edge: 1024

ground_truth:
  texture_contrast_threshold: 0.1
  glossy_max_roughness: 0.5
  metal_min_specular: 0.5
  tessellation_max_error_m: 0.0002

sfm:
  camera_model: SIMPLE_RADIAL
  single_camera: true
  max_image_size: 1600
  max_num_features: 8192
  sift_peak_threshold: 0.006666666666666667
  exhaustive_max_images: 50
  sequential_overlap: 10
  seed: 0
  mapper_threads: 1
  max_unregistered_fraction: 0.1
  min_registered: 3
  adapt_min_registered_fraction: 0.9
  adapt_min_observations_per_mpx: 1500.0
  adapt_peak_thresholds: [0.004, 0.002, 0.001]
  adapt_max_num_features: [8192, 16384, 16384]

# Held-out views registered into the finished SfM model for evaluation (rules/dense.smk register_heldout; SIFT and
# matching as sfm's chosen feature-ladder step).
register_heldout:
  ransac_max_error: 4.0
  association_radius: 1.0
  min_inliers: 30
  min_inlier_ratio: 0.2
  max_reprojection_error: 2.0
  seed: 0

# Dense geometry and texturing (rules/dense.smk, rules/texture.smk).
select_views:
  num_neighbours: 8
  min_angle_deg: 5.0
  max_angle_deg: 40.0
  angle_sigma_deg: 5.0
  max_view_angle_deg: 80.0
  depth_percentiles:
  - 1.0
  - 99.0
  depth_margin: 0.25
  min_points: 20
estimate_depth:
  downscale: 2
  num_planes: 64
  window: 5
  top_k: 3
  max_neighbours: 8
  slant_deg: 0.0
  max_cost: 0.5
  min_rel_std: 0.01
  plane_chunk: 16
  coarse_factor: 2
  refine_steps: 4
  refine_range: 1.5
  edge_rel_depth: 0.02
  normal_radius: 2
  propagation_iterations: 3
  propagation_distances: [2, 8]
  propagation_delta: 0.02
  propagation_margin: 0.05
refine_depth:
  iterations: 2
  geom_weight: 0.3
  geom_max_px: 2.0
  downscale: 2
  window: 5
  top_k: 3
  max_neighbours: 8
  distances: [2, 8]
  delta: 0.01
  margin: 0.05
  max_cost: 0.5
  min_support: 2
  min_rel_std: 0.01
  plane_chunk: 16
  edge_rel_depth: 0.02
  normal_radius: 2
filter_depth:
  max_rel_depth: 0.01
  max_reproj_px: 1.0
  min_consistent: 3
  max_neighbours: 8
fuse_depth:
  min_num_pixels: 3
  max_reproj_error: 2.0
  max_depth_error: 0.01
  max_normal_error: 10.0
  check_num_images: 50
  overlap_samples: 300
  overlap_points_per_pair: 10
  seed: 0
  cache_gb: 0.5
mesh_points:
  depth: 9
  samples_per_node: 1.5
  point_weight: 4.0
  outlier_neighbors: 16
  outlier_std_ratio: 3.0
  trim_distance_factor: 4.0
  trim_spacing_neighbors: 4
  density_quantile: 0.0
  min_component_fraction: 0.01
  face_budget: 50000
  min_points: 100
evaluate_mvs:
  fscore_threshold_fraction: 0.01
  extra_threshold_fractions:
  - 0.0025
  - 0.005
  - 0.02
  - 0.05
  n_samples: 300000
  max_distance_fraction: 0.1
  seed: 0
  visibility_rel_tol: 0.02
  recall_visible_only: true
texture_mesh:
  resolution: 2048
  texels_per_unit: 0.0
  padding: 2
  max_chart_cost: 2.0
  depth_tolerance: 0.01
  edge_margin_px: 1
  min_cos: 0.1
  normal_agreement: 0.0
  angle_power: 1.0
  distance_power: 2.0
  max_samples: 16
  border_px: 1.0
  chunk_texels: 1048576
evaluate_texture:
  diff_gain: 4.0
# Harmonization (rules/harmonize.smk): variance mesh, per-view harmonization, baseline, vd texture, evaluation.
harmonize:
  images: ours
  passes: 2
variance_mesh:
  depth_tolerance: 0.01
  edge_margin_px: 1
  min_cos: 0.1
  normal_agreement: 0.0
  angle_power: 1.0
  distance_power: 2.0
  max_samples: 16
  border_px: 1.0
  chunk_texels: 1048576
harmonize_view:
  mode: local
  sigma_fraction: 0.03
  trim_fraction: 0.02
  saturation: 0.99
  variance_threshold: 0.1
  colour_range: 1.0
  prior_weight: 0.05
  min_gain: 0.25
  max_gain: 4.0
  vd_mask: true
  cut_lambda: 2.0
  spread_scale: 0.2
  difference_scale: 0.1
  contrast: 0.1
  pairwise_weight: 1.0
  border_fraction: 0.02
  cut_downscale: 1
  bright_ratio: 0.0
  grow_px: 2
  min_region_px: 16
harmonize_baseline:
  saturation: 0.99
  trim_fraction: 0.02
  min_value: 0.005
  min_exponent: 0.5
  max_exponent: 2.0
  outlier_mad: 3.0
vd_texture:
  depth_tolerance: 0.01
  edge_margin_px: 1
  min_cos: 0.1
  normal_agreement: 0.0
  angle_power: 1.0
  distance_power: 2.0
  max_samples: 16
  border_px: 1.0
  chunk_texels: 1048576
  luminance_floor: 0.02
evaluate_harmonization:
  stride: 2
  glossy_max_roughness: 0.5
  min_specular: 0.0
  min_value: 0.01
  saturation: 0.99
  depth_tolerance: 0.01
  highlight_ratio: 1.25
  highlight_min: 0.02
# Synthetic training dataset (rules/dataset.smk): results/dataset/ (what training uses, about 30 min on 2 cores)
# and results/dataset_tiny/ (CI, seconds). Evaluation configurations come from eval_rooms only.
dataset:
  count: 48
  eval_count: 8
  eval_rooms: [bedroom]
  train_rooms: [studio, living_l, loft, corridor, gallery]
  views: 40
  width: 320
  height: 192
  spp: 4
  max_depth: 5
  denoise_quality: balanced
  atlas_resolution: 1024
  objects: [4, 10]
  exposure_key: 0.18
  exposure_ev: 0.5
  white_balance: 0.04
  a_min: 0.001
  seed: 0
  contact_sheet: 6
dataset_tiny:
  count: 2
  eval_count: 1
  eval_rooms: [bedroom]
  train_rooms: [studio, living_l, loft, corridor, gallery]
  views: 3
  width: 64
  height: 40
  spp: 2
  max_depth: 4
  denoise_quality: fast
  atlas_resolution: 256
  objects: [2, 4]
  exposure_key: 0.18
  exposure_ev: 0.5
  white_balance: 0.04
  a_min: 0.001
  seed: 0
  contact_sheet: 3
# Materials (rules/materials.smk).
material_stats:
  mesh_source: global
  image_source: linear
  max_views: 12
  min_cos: 0.1
  depth_tolerance: 0.01
  border_px: 0.5
  chunk_pixels: 524288
  max_candidates: 48
merge_materials:
  geometry: mvs
  resolution: 1024
  max_samples: 16
  depth_tolerance: 0.01
  edge_margin_px: 1
  min_cos: 0.1
  normal_agreement: 0.0
  border_px: 1.0
  chunk_texels: 1048576
predict_materials:
  model: ours
  weights: shipped
  scale: 0.5
  precision: float32
material_network:
  width: 32
  levels: 4
  dropout: 0.5
  dropout_levels: 3
  inputs: stats
  log_epsilon: 0.01
  bilateral: true
  confidence_width: 16
  bilateral_roughness: [8.0, 2.0, 8.0, 300.0, 10]
  bilateral_specular: [8.0, 2.0, 7.0, 200.0, 12]
material_loss:
  point_renders: 3
  sg_renders: 3
  sg_lobes: 5
  sg_sharpness: [2.0, 200.0]
  distance: 2.5
  log_offset: 0.1
  render_weight: 1.0
  map_weight: 0.1
  ssim_weight: 0.1
  a_min: 0.001
train_materials:
  dataset: dataset
  seed: 0
  batch: 8
  crop: 128
  diffuse_steps: 2000
  specular_steps: 2000
  diffuse_refine_steps: 0
  joint_steps: 1000
  learning_rate: 0.0005
  final_lr_fraction: 0.05
  joint_lr_fraction: 0.1
  refine_lr_fraction: 0.5
  validate_every: 250
  checkpoint_every: 100
  log_every: 20
  validation_views: 32
  precision: auto
  compile_loss: true
  cache_mb: 6000
  warm_start: false
# Evaluation of the material estimation (rules/evaluate_materials.smk): results/<dataset>/report/materials.json
# over the held-out configurations below, results/<toy scene>/report/materials.json.
evaluate_materials:
  configurations: [eval_000, eval_001]
  models: [ours, no_rp]
  weights: shipped
  glossy_specular: 0.02
  glossy_roughness: 0.5
  view_counts: [1, 4, 12]
  rerender: true
  rerender_views: 4
  novel_views: 4
  novel_height: 0.3
  rerender_spp: 16
  rerender_width: 320
  added_light: [0.3, 0.85, 0.7]
  added_light_intensity: 2.0
  capture_light_scale: 0.5
  exposure_key: 0.18
  preview_texels: 256
# Hybrid IBR (rules/ibr.smk): per-view meshes, PVM tiles, novel views (TM, ULR, PVM-H, PVM, hybrid), camera
# path, held-out evaluation (results/<scene>/report/ibr.json).
pvm_mesh:
  depth_jump: 0.03
  min_island_faces: 100
  stride: 2
  vote_stride: 4
pvm_tiles:
  coarse_resolution: 32
  fine_factor: 4
  padding: 0.01
render_novel_view:
  cameras: ""
  ulr_candidates: 12
  ulr_blend: 4
  resolution_weight: 0.1
  visibility_tolerance: 0.01
  layers: 12
  sigma: 3.0
  alpha: 7.0
  gamma: 7.0
  filter_stride: 2
  kmeans_iterations: 8
  merge_distance: 0.01
  heuristic_tolerance: 0.02
  tau_depth: 0.83
  geometry_threshold: 0.03
  tau_var: 0.04
  vd_sigma: 4.0
  pvm_consistency: 5.0
  consistency_sigma: 2.0
  spread_floor: 0.02
  sigma_blur: 4.0
  min_weight: 0.01
  mask_downscale: 2
  near: 0.01
  occlusion_block: 16
  max_input_views: 64
render_camera_path:
  frames_between: 8
  fps: 12
evaluate_ibr:
  inputs: [raw, harmonized]
  specular_min: 0.04
  roughness_max: 0.5
  geometry_threshold: 0.03
  pvm_margin_db: 0.5
sweep_ibr:
  values:
    sigma: [1.5, 3.0, 4.5, 6.0]
    alpha: [0.0, 3.5, 7.0, 14.0]
    gamma: [1.0, 3.5, 7.0, 14.0]
    layers: [4, 8, 12, 16]
    tau_depth: [0.6, 0.7, 0.83, 0.9, 0.95]
    tau_var: [0.03, 0.04, 0.06, 0.08, 0.12]
    sigma_blur: [0.0, 2.0, 4.0, 8.0]
    pvm_consistency: [0.0, 1.5, 3.0, 5.0, 8.0, 16.0]
    min_weight: [0.001, 0.003, 0.01, 0.03, 0.1]
  parameters: []
  views: 3
  inputs: harmonized
rerender:
  asset: estimated
  edits: [relight, insert_objects, camera_path]
  a_min: 0.001
  depth_tolerance: 0.05
  dielectric_depth: 12
  pilot_spp: 2
  noise_psnr_db: 40.0
  min_spp: 4
  max_spp: 64
  caustic_spp_factor: 2.0
  enclosed_fraction: 0.75
  denoise_quality: high
  sampler: multijitter
  guide_grid: 4
  full_max_depth: 64
  full_rr_depth: 8
  full_spp: 256
  full_sampler: independent
  reference_spp: 1024
  compare_scale: 0.5
  seed: 0

# Neural rendering for training data (rules/neural.smk): results/<variable scene>/report/neural.json; the
# variable scenes are resources/variable_scenes/<name>.yaml. CPU scale (the method: 256x256, an 8x512 MLP).
neural:
  scenes: [cornell, dataset_room]
  width: 128
  height: 128
  patch: 32
  gbuffer_spp: 4
  target_spp: 64
  learning_rate: 0.001            # Diolatzis et al.: 1e-4 (GPU, hours); larger for the short CPU runs
  learning_rate_decay: constant   # or cosine (to 0 over the run; README "Neural rendering for training data")
  weight_average: 0.0             # EMA decay of the weights that are validated and saved (0: the last step's)
  steps: 100000                   # the time budget ends the run first
  time_budget_s: 1500.0           # CPU scale: a 25-minute run per mode (README "Neural rendering for training data")
  validation_patches: 16
  validate_every: 100
  checkpoint_every: 50
  log_every: 10
  seed: 0
  render_timeout_s: 120.0
  start_timeout_s: 600.0
  max_retries: 3
  reference_spp: 512
  measure_frames: 10
  measure_spp: [1, 2, 4, 8, 16, 32, 64, 128]
  measure_repeats: 3
  denoise_quality: high
  budget_s: 20.0                  # per arm, CPU seconds of the process (about 2-4 wall minutes here)
  budget_clock: cpu
  budget_pregenerate_fraction: 0.5
  budget_size: 64
  budget_spp: 16
  budget_batch: 4
  budget_validation: 6
  budget_width: 16
  guard_every: 10
  guard_threshold: 0.25
neural_generator:
  width: 32                       # README "Neural rendering for training data": 3x32 against 4x64 and 4x128
  depth: 3
  leaky_slope: 0.01
  position_embedding: 16
  inputs: [normal, position, view, diffuse, roughness, specular]
neural_exploration:
  chains: 16
  large_step: 0.3
  small_step: [0.04, 0.05]
  reuse_bias: 4.6
  ema_decay: 0.9
  buffer: 256
  warmup: 64
