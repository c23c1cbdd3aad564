# A camera path through the toy room with the floor made glossy (specular 0.04, roughness 0.1): three key
# positions, 3 frames between each pair (9 frames, 256x192), an MP4 at 6 fps.
description: a camera path over a glossy floor
lights:
  capture: true
materials:
  - {box_min: [-2.6, -0.01, -2.1], box_max: [2.6, 0.01, 2.1], specular: [0.04, 0.04, 0.04], roughness: 0.1}
cameras:
  width: 256
  height: 192
  fov_x_deg: 70
  path:
    frames_between: 3
    fps: 6
    keys:
      - {position: [1.9, 1.3, 0.3], target: [0.0, 0.45, 0.0]}
      - {position: [0.3, 1.5, 1.6], target: [0.0, 0.45, 0.0]}
      - {position: [-1.6, 1.1, 0.9], target: [0.0, 0.5, -0.2]}
