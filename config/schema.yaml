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
