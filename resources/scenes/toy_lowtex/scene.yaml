# The toy room with faint, low-contrast textures (painted walls, a lightly grained floor) and a plain
# (untextured) glossy sphere: a hard case for feature detection. Measured at 640x480 (42 train views): SIFT's
# default peak threshold 0.0067 finds ~80 features per view and registers 3 views, 0.004 15, 0.002 all 42
# but sparsely, 0.001 all 42 densely (the feature ladder, sfm.adapt_* in config/schema.yaml, gets there by
# itself). Everything not set here
# (room size, light, camera rig, capture, render) comes from the toy description this file extends.
extends: ../toy/scene.yaml

room:
  materials:
    floor:
      diffuse: {texture: boards}
    walls:
      diffuse: {texture: paint}
    wall_back:
      diffuse: {texture: paint, tint: [1.0, 0.97, 0.92]}
    ceiling:
      diffuse: {texture: paint, tint: [0.95, 0.95, 0.95]}

# Faint textures: palettes spread by 0.1 at most (the toy's by 0.3 to 0.6), noise contrast 1.2 (toy 2 to
# 2.5), weak grain, a few blobs and lines in colours close to the palette (the toy: 14 to 150 per m^2).
textures:
  paint:
    palette: [[0.62, 0.60, 0.56], [0.72, 0.70, 0.66], [0.60, 0.60, 0.58]]
    scale_m: 0.4
    octaves: 5
    contrast: 1.2
    grain: 0.08
    grain_scale_m: 0.012
    blobs_per_m2: 3
    blob_radius_m: [0.01, 0.05]
    lines_per_m2: 0.5
    line_length_m: [0.05, 0.3]
    line_width_m: [0.003, 0.008]
    accents: [[0.60, 0.58, 0.55], [0.72, 0.70, 0.66]]
  boards:
    palette: [[0.40, 0.33, 0.25], [0.50, 0.41, 0.31], [0.44, 0.36, 0.27]]
    scale_m: 0.3
    octaves: 5
    contrast: 1.2
    grain: 0.08
    grain_scale_m: 0.01
    blobs_per_m2: 3
    blob_radius_m: [0.01, 0.04]
    lines_per_m2: 1.0
    line_length_m: [0.1, 0.5]
    line_width_m: [0.003, 0.006]
    accents: [[0.40, 0.32, 0.24], [0.52, 0.43, 0.33]]
  faint_crate:
    palette: [[0.52, 0.43, 0.32], [0.62, 0.52, 0.39], [0.56, 0.46, 0.34]]
    scale_m: 0.15
    octaves: 4
    contrast: 1.2
    grain: 0.08
    grain_scale_m: 0.006
    blobs_per_m2: 4
    blob_radius_m: [0.005, 0.02]
    lines_per_m2: 3
    line_length_m: [0.03, 0.15]
    line_width_m: [0.002, 0.005]
    accents: [[0.52, 0.42, 0.31], [0.64, 0.54, 0.41]]
  faint_stone:
    palette: [[0.44, 0.43, 0.40], [0.54, 0.53, 0.50], [0.48, 0.47, 0.44]]
    scale_m: 0.1
    octaves: 4
    contrast: 1.2
    grain: 0.08
    grain_scale_m: 0.004
    blobs_per_m2: 4
    blob_radius_m: [0.004, 0.015]
    lines_per_m2: 2
    line_length_m: [0.02, 0.08]
    line_width_m: [0.002, 0.004]
    accents: [[0.45, 0.44, 0.41], [0.56, 0.55, 0.52]]

# The toy's objects (a list replaces the base's list as a whole), with faint textures; the glossy sphere is
# plain: one diffuse colour, no texture.
objects:
  - name: box
    type: box
    center: [-0.55, 0.30, -0.20]
    size: [0.70, 0.60, 0.50]
    yaw_deg: 20
    material: {diffuse: {texture: faint_crate}, specular: 0.0, roughness: 1.0}
  - name: glossy_sphere          # plain glossy dielectric: no texture at all
    type: sphere
    center: [0.60, 0.30, -0.30]
    radius: 0.30
    material: {diffuse: [0.55, 0.12, 0.10], specular: 0.04, roughness: 0.1}
  - name: rough_cylinder
    type: cylinder
    center: [0.15, 0.35, 0.55]
    radius: 0.20
    height: 0.70
    material: {diffuse: {texture: faint_stone}, specular: 0.3, roughness: 0.5}
  - name: gold_sphere
    type: sphere
    center: [-0.55, 0.80, -0.20]
    radius: 0.20
    material: {diffuse: 0.02, specular: [1.0, 0.78, 0.34], roughness: 0.25}
