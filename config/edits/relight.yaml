# Relight the toy room: the ceiling light dimmed to 30%, a warm spot on the poster wall, a cool point light by
# the cylinder; the crate recoloured (tinted blue). Views: two capture views, at 320x240.
description: relight with a spot and a point light, crate recoloured
lights:
  capture: true
  scale: 0.3
  add:
    - {type: spot, position: [1.2, 2.2, 1.2], target: [-0.3, 1.2, -2.0], intensity: [60.0, 42.0, 22.0],
       cutoff_deg: 25, beam_deg: 18}
    - {type: point, position: [0.9, 1.0, 1.0], intensity: [1.5, 2.5, 5.0]}
materials:
  - {box_min: [-1.0, 0.01, -0.7], box_max: [-0.1, 0.61, 0.3], diffuse_tint: [0.4, 0.6, 1.4]}
cameras:
  width: 320
  height: 240
  views:
    - {name: front, from_view: view_012}
    - {name: side, from_view: view_000}
