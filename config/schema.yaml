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
          description: (toy, mitsuba) YAML scene description, relative to the repository root.
          type: string
          default: resources/scenes/toy/scene.yaml
        overrides:
          description: (toy, mitsuba) values merged (deeply) over the scene description.
          type: object
          default: {}
        path:
          description: (photos) folder holding the photos (JPEG/PNG, 8-bit sRGB).
          type: string
          default: ""
        heldout:
          description: (photos) photo stems kept out of SfM for evaluation.
          type: array
          items: {type: string}
          default: []
        metres_per_unit:
          description: >
            (photos) metres per SfM unit for the stages that need metric scale (synthetic scenes take it
            from the alignment to their true cameras).
          type: number
          exclusiveMinimum: 0
          default: 1.0
  colour:
    description: How 8-bit images are decoded to linear at the entrance of the pipeline.
    type: object
    additionalProperties: false
    default: {}
    properties:
      transfer:
        description: Transfer function of the input photos.
        type: string
        enum: [srgb, gamma2.2]
        default: srgb
  photos:
    description: Import of a folder of photos (kind photos).
    type: object
    additionalProperties: false
    default: {}
    properties:
      long_edge:
        description: Long edge in pixels of the dominant resolution every photo is resized to.
        type: integer
        minimum: 16
        default: 1024
  sfm:
    description: Structure from motion with pycolmap (CPU).
    type: object
    additionalProperties: false
    default: {}
    properties:
      camera_model:
        description: COLMAP camera model estimated before undistortion.
        type: string
        enum: [SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV]
        default: SIMPLE_RADIAL
      single_camera:
        description: All photos share one camera (intrinsics).
        type: boolean
        default: true
      max_image_size:
        description: Images are downscaled to this long edge for feature extraction.
        type: integer
        minimum: 64
        default: 1600
      max_num_features:
        description: Maximum SIFT features per image.
        type: integer
        minimum: 64
        default: 8192
      sift_peak_threshold:
        description: SIFT detector peak threshold (COLMAP default 0.02/3); lower finds more features in dim areas.
        type: number
        exclusiveMinimum: 0
        default: 0.006666666666666667
      exhaustive_max_images:
        description: Exhaustive matching up to this many images, sequential matching beyond.
        type: integer
        minimum: 2
        default: 50
      sequential_overlap:
        description: Neighbours matched per image by the sequential matcher.
        type: integer
        minimum: 1
        default: 10
      num_threads:
        description: Threads for extraction, matching and mapping.
        type: integer
        minimum: 1
        default: 2
      seed:
        description: Random seed of COLMAP (deterministic reconstructions).
        type: integer
        default: 0
      max_unregistered_fraction:
        description: Fail when more than this fraction of the images is not registered.
        type: number
        minimum: 0
        maximum: 1
        default: 0.1
      min_registered:
        description: Fail when fewer images than this are registered.
        type: integer
        minimum: 2
        default: 3
  select_views:
    description: Neighbour views and depth ranges for MVS.
    type: object
    additionalProperties: false
    default: {}
    properties:
      num_neighbours:
        description: source views kept per reference view
        type: integer
        default: 8
      min_angle_deg:
        description: triangulation angles (at shared points) below this are down-weighted
        type: number
        default: 5.0
      max_angle_deg:
        description: '... and above this'
        type: number
        default: 40.0
      angle_sigma_deg:
        description: width of the Gaussian fall-off outside [min_angle_deg, max_angle_deg]
        type: number
        default: 5.0
      max_view_angle_deg:
        description: pairs whose viewing directions differ by more are never neighbours
        type: number
        default: 80.0
      depth_percentiles:
        description: percentiles of sparse point depths -> depth range
        type: array
        items:
          type: number
        default:
        - 1.0
        - 99.0
      depth_margin:
        description: range widened to [p_lo / (1 + m), p_hi * (1 + m)]
        type: number
        default: 0.25
      min_points:
        description: 'fewer visible sparse points: range from all points in front of the camera'
        type: integer
        default: 20
  estimate_depth:
    description: Per-view depth estimation (plane sweep, ZNCC).
    type: object
    additionalProperties: false
    default: {}
    properties:
      downscale:
        description: the sweep runs at 1/downscale of the image size (1 = full resolution)
        type: integer
        default: 2
      num_planes:
        description: depth hypotheses per plane family, uniform in inverse depth (coarse sweep)
        type: integer
        default: 64
      window:
        description: ZNCC window side (pixels at the working resolution, odd; larger fattens depth edges)
        type: integer
        default: 5
      top_k:
        description: per pixel and plane, the mean of the best top_k neighbour costs is the cost
        type: integer
        default: 3
      max_neighbours:
        description: at most this many of the selected neighbours are used
        type: integer
        default: 8
      slant_deg:
        description: '> 0: also sweep 4 plane families tilted by this angle about camera x and y'
        type: number
        default: 0.0
      max_cost:
        description: valid only where the aggregated cost 1 - ZNCC is below this
        type: number
        default: 0.5
      min_rel_std:
        description: valid only where local std / local mean of the luminance exceeds this
        type: number
        default: 0.01
      plane_chunk:
        description: planes processed together (memory / speed trade-off)
        type: integer
        default: 16
      coarse_factor:
        description: the full sweep runs at 1/(downscale * coarse_factor); refinement at 1/downscale
        type: integer
        default: 2
      refine_steps:
        description: 'refinement: 2 * refine_steps + 1 per-pixel hypotheses (0 = off)'
        type: integer
        default: 4
      refine_range:
        description: '... spanning +-this many coarse plane steps in inverse depth'
        type: number
        default: 1.5
      edge_rel_depth:
        description: 'upsampling and normals: neighbours differing by more are a depth edge'
        type: number
        default: 0.02
      normal_radius:
        description: normals from depth differences over +-this many working pixels (box-smoothed)
        type: integer
        default: 2
  filter_depth:
    description: Multi-view geometric consistency filter of the depth maps.
    type: object
    additionalProperties: false
    default: {}
    properties:
      max_rel_depth:
        description: '|z_back - z| / z below this (forward-backward depth agreement)'
        type: number
        default: 0.01
      max_reproj_px:
        description: forward-backward reprojection error below this (pixels, reference image)
        type: number
        default: 1.0
      min_consistent:
        description: keep pixels consistent with at least this many neighbours
        type: integer
        default: 2
      max_neighbours:
        description: at most this many of the selected neighbours are checked
        type: integer
        default: 8
  fuse_depth:
    description: Fusion of the filtered depth maps into points (pycolmap stereo_fusion).
    type: object
    additionalProperties: false
    default: {}
    properties:
      min_num_pixels:
        description: a fused point needs this many agreeing pixels (over all views)
        type: integer
        default: 3
      max_reproj_error:
        description: 'pixels: reprojection tolerance when collecting pixels of one point'
        type: number
        default: 2.0
      max_depth_error:
        description: relative depth tolerance (also for the overlap graph)
        type: number
        default: 0.01
      max_normal_error:
        description: degrees between the normals of pixels of one point
        type: number
        default: 10.0
      overlap_samples:
        description: pixels sampled per view to tell fusion which views overlap
        type: integer
        default: 300
      num_threads:
        description: fusion threads
        type: integer
        default: 2
      seed:
        description: seed of the overlap sampling
        type: integer
        default: 0
  mesh_points:
    description: The global mesh from the fused points (screened Poisson, cleaning, decimation).
    type: object
    additionalProperties: false
    default: {}
    properties:
      depth:
        description: Poisson octree depth
        type: integer
        default: 9
      samples_per_node:
        description: Poisson samples per node
        type: number
        default: 1.5
      point_weight:
        description: Poisson point (screening) weight
        type: number
        default: 4.0
      outlier_neighbors:
        description: k of the point outlier filter, 0 = off
        type: integer
        default: 16
      outlier_std_ratio:
        description: outlier threshold in robust std
        type: number
        default: 3.0
      trim_distance_factor:
        description: trim distance in point spacings, 0 = off
        type: number
        default: 4.0
      trim_spacing_neighbors:
        description: neighbours of the local spacing
        type: integer
        default: 4
      density_quantile:
        description: Poisson density trim quantile, 0 = off
        type: number
        default: 0.0
      min_component_fraction:
        description: min component size / largest
        type: number
        default: 0.01
      face_budget:
        description: max faces after decimation, 0 = off
        type: integer
        default: 50000
      min_points:
        description: minimum number of input points
        type: integer
        default: 100
      poisson_threads:
        description: Poisson solver threads
        type: integer
        default: 1
  evaluate_mvs:
    description: Depth and mesh accuracy against the ground truth.
    type: object
    additionalProperties: false
    default: {}
    properties:
      fscore_threshold_fraction:
        description: F-score threshold / extent
        type: number
        default: 0.01
      extra_threshold_fractions:
        description: extra F-score thresholds / extent
        type: array
        items:
          type: number
        default:
        - 0.0025
        - 0.005
        - 0.02
        - 0.05
      n_samples:
        description: surface samples per mesh
        type: integer
        default: 300000
      max_distance_fraction:
        description: distance search bound / extent
        type: number
        default: 0.1
      seed:
        description: sampling seed
        type: integer
        default: 0
      visibility_rel_tol:
        description: visibility depth tolerance (relative)
        type: number
        default: 0.02
      recall_visible_only:
        description: recall over camera-visible GT only
        type: boolean
        default: true
  texture_mesh:
    description: UV unwrapping and texture baking of the global mesh.
    type: object
    additionalProperties: false
    default: {}
    properties:
      resolution:
        description: largest atlas side in texels; the atlas may come out smaller (or non-square)
        type: integer
        default: 2048
      texels_per_unit:
        description: texels per metre; 0 = the largest density that fits ``resolution``
        type: number
        default: 0.0
      padding:
        description: texels of gutter between charts (xatlas pack padding)
        type: integer
        default: 2
      max_chart_cost:
        description: 'xatlas ChartOptions.max_cost: higher = fewer, more distorted charts'
        type: number
        default: 2.0
      depth_tolerance:
        description: 'visibility: |z_texel - z_gbuffer| <= (this + 1.5 tan(angle) / f) * z_texel'
        type: number
        default: 0.01
      edge_margin_px:
        description: pixels rejected around depth discontinuities and the mesh silhouette
        type: integer
        default: 1
      min_cos:
        description: samples seen more grazing than this cosine (normal vs. view ray) are dropped
        type: number
        default: 0.1
      normal_agreement:
        description: visible only if dot(texel normal, G-buffer normal) > this (thin walls)
        type: number
        default: 0.0
      angle_power:
        description: sample weight cos^angle_power ...
        type: number
        default: 1.0
      distance_power:
        description: '... / depth^distance_power (cos / z^2 ~ texel footprint in pixels)'
        type: number
        default: 2.0
      max_samples:
        description: 'per texel, the highest-weight samples kept for the weighted median (toy: 3 / 8 / 16 / 32'
        type: integer
        default: 16
      border_px:
        description: samples whose projection is within this many pixels of the image border are dropped
        type: number
        default: 1.0
      chunk_texels:
        description: texels per ray-casting / projection chunk, samples per median chunk (peak memory)
        type: integer
        default: 1048576
  evaluate_texture:
    description: Held-out view rendering of the textured mesh.
    type: object
    additionalProperties: false
    default: {}
    properties:
      diff_gain:
        description: 'preview: the third panel shows |rendered (gain-compensated) - captured| * this'
        type: number
        default: 4.0
