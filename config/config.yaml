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

sfm:
  camera_model: SIMPLE_RADIAL
  single_camera: true
  max_image_size: 1600
  max_num_features: 8192
  sift_peak_threshold: 0.006666666666666667
  exhaustive_max_images: 50
  sequential_overlap: 10
  num_threads: 2
  seed: 0
  max_unregistered_fraction: 0.1
  min_registered: 3
