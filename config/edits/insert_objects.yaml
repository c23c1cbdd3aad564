# Insert a glass goblet and a gold statuette (resources/objects/, lathe meshes of unit height) on the floor of the
# toy room, under the capture light. Mitsuba's own BSDFs: a smooth dielectric (glass, IOR 1.5) and a rough
# conductor (gold, Mitsuba's measured Au).
description: a glass goblet and a gold statuette on the floor
lights:
  capture: true
objects:
  - name: goblet
    file: ../../resources/objects/goblet.ply
    translate: [0.62, 0.0, 0.5]
    scale: 0.35
    bsdf: {type: dielectric, int_ior: 1.5, ext_ior: 1.0}
  - name: statuette
    file: ../../resources/objects/statuette.ply
    translate: [-0.55, 0.0, 0.55]
    scale: 0.4
    bsdf: {type: roughconductor, material: Au, alpha: 0.15}
cameras:
  width: 320
  height: 240
  views:
    - {name: front, from_view: view_012}
    - {name: close, position: [0.1, 0.8, 1.7], target: [0.1, 0.2, 0.6]}
