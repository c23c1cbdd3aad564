# A procedural room of the dataset generator (hybridscene.data.dataset: configuration train_000 of seed 0, the
# "studio" base room with 4 objects, an area light, two point lights and a sky seen through the openings) as a
# variable scene (hybridscene.neural.variable_scene) with P = 6 parameters. Units: metres, +Y up; linear RGB.
name: dataset_room
dataset_room: {configuration: train_000, seed: 0, atlas_resolution: 512, width: 128, height: 128}
textures:                      # the floor's texture_index choices (data.textures specs, as the toy scene's)
  parquet:
    palette: [[0.30, 0.18, 0.09], [0.48, 0.31, 0.16], [0.62, 0.44, 0.25], [0.38, 0.24, 0.12]]
    scale_m: 0.25
    octaves: 5
    contrast: 2.2
    grain: 0.3
    grain_scale_m: 0.01
  tiles:
    palette: [[0.75, 0.74, 0.70], [0.55, 0.56, 0.58], [0.85, 0.84, 0.80]]
    scale_m: 0.4
    octaves: 4
    contrast: 1.5
    grain: 0.1
    grain_scale_m: 0.02
camera: {eye: [1.0, 1.45, 0.35], target: [-0.12, 0.7, -0.3], fov_x_deg: 70}
render: {max_depth: 5, a_min: 0.001, texture_seed: 0}
parameters:
  - {name: cylinder_xz, kind: object_position, target: object_0, min: [-0.6, 0.4934, -0.5], max: [0.3, 0.4934, -0.1]}
  - {name: area_intensity, kind: light_intensity, target: 0, min: 0.3, max: 2.0}
  - {name: point_colour, kind: light_colour, target: 1, min: [1.0, 0.7, 0.45], max: [0.6, 0.8, 1.3]}
  - name: floor_texture
    kind: texture_index
    target: floor
    choices: [{texture: parquet}, {texture: tiles}, [0.12, 0.12, 0.14]]
  - {name: cylinder_specular, kind: specular_albedo, target: object_0, min: 0.02, max: 0.5}
  - {name: camera_move, kind: camera_position, target: null, min: [0.8, 1.3, 0.5], max: [1.2, 1.6, 0.1]}
