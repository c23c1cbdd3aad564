# A Cornell-box-like variable scene (hybridscene.neural.variable_scene): a closed 2 m room with a red left and a
# green right wall, a box and a glossy ball, one area light under the ceiling; P = 8 parameters.
# Units: metres, +Y up; colours linear RGB. The frame size comes from config section `neural`.
name: cornell
scene:
  room:
    size: [2.0, 2.0, 2.0]          # x in [-1, 1], y in [0, 2], z in [-1, 1]
    materials:
      floor: {diffuse: [0.72, 0.70, 0.66], specular: 0.0, roughness: 1.0}
      ceiling: {diffuse: [0.72, 0.70, 0.66], specular: 0.0, roughness: 1.0}
      walls: {diffuse: [0.72, 0.70, 0.66], specular: 0.0, roughness: 1.0}
      wall_left: {diffuse: [0.63, 0.065, 0.05], specular: 0.0, roughness: 1.0}
      wall_right: {diffuse: [0.14, 0.45, 0.09], specular: 0.0, roughness: 1.0}
  objects:
    - {name: box, type: box, center: [0.3, 0.4005, -0.35], size: [0.5, 0.8, 0.5], yaw_deg: 20,
       material: {diffuse: [0.72, 0.70, 0.66], specular: 0.0, roughness: 1.0}}
    - {name: ball, type: sphere, center: [-0.5, 0.2205, 0.0], radius: 0.22, n_lon: 48, n_lat: 24,
       material: {diffuse: [0.15, 0.25, 0.6], specular: 0.5, roughness: 0.2}}
  light: {center: [0.0, 1.995, 0.0], size: [0.5, 0.5], radiance: [17.0, 12.0, 4.0]}
  atlas: {resolution: 256, padding_px: 2, object_density: 2.0}
camera: {eye: [0.0, 1.0, 0.95], target: [0.0, 0.9, -1.0], fov_x_deg: 62}
render: {max_depth: 6, a_min: 0.001, texture_seed: 0}
parameters:
  - {name: box_x, kind: object_position, target: box, min: [0.0, 0.4005, -0.35], max: [0.55, 0.4005, -0.35]}
  - {name: ball_z, kind: object_position, target: ball, min: [-0.5, 0.2205, -0.6], max: [-0.5, 0.2205, 0.1]}
  - {name: light_x, kind: light_position, target: 0, min: [-0.5, 1.995, 0.0], max: [0.5, 1.995, 0.0]}
  - {name: light_intensity, kind: light_intensity, target: 0, min: 0.3, max: 1.5}
  - {name: light_colour, kind: light_colour, target: 0, min: [1.0, 0.8, 0.55], max: [0.6, 0.9, 1.5]}
  - {name: left_wall_diffuse, kind: diffuse_multiplier, target: wall_left, min: 0.3, max: 1.4}
  - {name: ball_roughness, kind: roughness, target: ball, min: 0.05, max: 0.8}
  - {name: camera_x, kind: camera_position, target: null, min: [-0.3, 1.0, 0.95], max: [0.3, 1.0, 0.95]}
