# The default toy scene: a closed room with four objects, lit by one rectangular area light.
# Read by hybridscene.data.toy_scene (geometry, atlas), hybridscene.data.camera_rig (camera_rig: cameras, views)
# and hybridscene.data.capture (capture, render: exposure, white balance, seeds, sampling).
# Units: metres, +Y up, right-handed. Colours: linear RGB in [0, 1] (radiance: linear RGB, W/(m^2 sr)-like).
# Config overrides (config/config.yaml, scenes.<name>.overrides) are merged over this file.

room:
  size: [5.0, 2.8, 4.0]          # [X, Y, Z]: x in [-2.5, 2.5], y in [0, 2.8] (floor at 0), z in [-2, 2]
  materials:                     # per surface: floor, ceiling, walls (or wall_back/front/left/right)
    floor:
      diffuse: {texture: parquet}
      specular: 0.0
      roughness: 1.0
    walls:
      diffuse: {texture: plaster}
      specular: 0.0
      roughness: 1.0
    wall_back:                   # one wall with a different, colourful texture (helps place views)
      diffuse: {texture: poster}
      specular: 0.0
      roughness: 1.0
    ceiling:
      diffuse: {texture: plaster, tint: [0.95, 0.95, 0.95]}
      specular: 0.0
      roughness: 1.0

# Procedural textures (hybridscene.data.textures.texture_image): 3D fractal value noise (feature size scale_m, octaves)
# through a palette, fine grain, then random blobs and line segments (sizes in metres, counts per m^2).
textures:
  plaster:
    palette: [[0.55, 0.50, 0.42], [0.70, 0.66, 0.58], [0.42, 0.45, 0.50], [0.75, 0.72, 0.66]]
    scale_m: 0.35
    octaves: 6
    contrast: 2.0
    grain: 0.25
    grain_scale_m: 0.012
    blobs_per_m2: 40
    blob_radius_m: [0.008, 0.07]
    lines_per_m2: 14
    line_length_m: [0.04, 0.35]
    line_width_m: [0.003, 0.012]
    accents: [[0.60, 0.15, 0.10], [0.10, 0.30, 0.55], [0.15, 0.45, 0.15], [0.80, 0.70, 0.20], [0.08, 0.08, 0.08]]
  parquet:
    palette: [[0.30, 0.18, 0.09], [0.48, 0.31, 0.16], [0.62, 0.44, 0.25], [0.38, 0.24, 0.12]]
    scale_m: 0.25
    octaves: 6
    contrast: 2.2
    grain: 0.3
    grain_scale_m: 0.01
    blobs_per_m2: 25
    blob_radius_m: [0.01, 0.05]
    lines_per_m2: 20
    line_length_m: [0.1, 0.5]
    line_width_m: [0.003, 0.008]
    accents: [[0.12, 0.07, 0.04], [0.70, 0.55, 0.35], [0.20, 0.20, 0.22]]
  poster:
    palette: [[0.70, 0.20, 0.15], [0.85, 0.75, 0.30], [0.20, 0.45, 0.65], [0.25, 0.55, 0.30], [0.75, 0.72, 0.68]]
    scale_m: 0.3
    octaves: 6
    contrast: 2.5
    grain: 0.2
    grain_scale_m: 0.01
    blobs_per_m2: 60
    blob_radius_m: [0.01, 0.1]
    lines_per_m2: 25
    line_length_m: [0.05, 0.4]
    line_width_m: [0.004, 0.015]
    accents: [[0.05, 0.05, 0.05], [0.85, 0.85, 0.80], [0.60, 0.10, 0.40], [0.10, 0.50, 0.50]]
  crate:
    palette: [[0.55, 0.38, 0.20], [0.72, 0.55, 0.32], [0.40, 0.26, 0.13]]
    scale_m: 0.12
    octaves: 5
    contrast: 2.0
    grain: 0.3
    grain_scale_m: 0.006
    blobs_per_m2: 150
    blob_radius_m: [0.005, 0.03]
    lines_per_m2: 120
    line_length_m: [0.03, 0.2]
    line_width_m: [0.002, 0.006]
    accents: [[0.10, 0.06, 0.03], [0.80, 0.78, 0.70], [0.15, 0.30, 0.60]]
  ceramic:
    palette: [[0.10, 0.22, 0.45], [0.20, 0.40, 0.70], [0.75, 0.78, 0.80]]
    scale_m: 0.1
    octaves: 4
    contrast: 2.0
    grain: 0.1
    grain_scale_m: 0.005
    blobs_per_m2: 120
    blob_radius_m: [0.005, 0.025]
    lines_per_m2: 40
    line_length_m: [0.03, 0.12]
    line_width_m: [0.002, 0.005]
    accents: [[0.85, 0.85, 0.80], [0.05, 0.08, 0.20]]
  stone:
    palette: [[0.25, 0.25, 0.24], [0.45, 0.44, 0.40], [0.60, 0.58, 0.52]]
    scale_m: 0.08
    octaves: 5
    contrast: 2.0
    grain: 0.3
    grain_scale_m: 0.004
    blobs_per_m2: 150
    blob_radius_m: [0.004, 0.02]
    lines_per_m2: 60
    line_length_m: [0.02, 0.1]
    line_width_m: [0.002, 0.004]
    accents: [[0.70, 0.30, 0.20], [0.10, 0.10, 0.10]]

# Objects: type box (center, size, yaw_deg), sphere (center, radius, n_lon, n_lat),
# cylinder (center = middle of the axis, radius, height, n_seg). Material: diffuse (RGB or texture),
# specular F0 (number or RGB), roughness in [0, 1] (Beckmann a = max(roughness^2, a_min)).
objects:
  - name: box                    # textured diffuse crate
    type: box
    center: [-0.55, 0.30, -0.20]
    size: [0.70, 0.60, 0.50]
    yaw_deg: 20
    material: {diffuse: {texture: crate}, specular: 0.0, roughness: 1.0}
  - name: glossy_sphere          # glossy dielectric, low roughness
    type: sphere
    center: [0.60, 0.30, -0.30]
    radius: 0.30
    material: {diffuse: {texture: ceramic}, specular: 0.04, roughness: 0.15}
  - name: rough_cylinder         # rough specular
    type: cylinder
    center: [0.15, 0.35, 0.55]
    radius: 0.20
    height: 0.70
    material: {diffuse: {texture: stone}, specular: 0.3, roughness: 0.5}
  - name: gold_sphere            # metal-like coloured specular, resting on the box
    type: sphere
    center: [-0.55, 0.80, -0.20]
    radius: 0.20
    material: {diffuse: 0.02, specular: [1.0, 0.78, 0.34], roughness: 0.25}

# One rectangular area light just below the ceiling, facing down (a separate emitter shape, not in the mesh).
light:
  center: [0.0, 2.795, 0.0]
  size: [1.2, 0.8]               # [sx, sz] metres
  radiance: [15.0, 14.5, 13.5]      # linear RGB
# ambient: [0.0, 0.0, 0.0]       # optional constant environment radiance (no effect in a closed room)

atlas:
  resolution: 2048               # square atlas, texels per side
  padding_px: 8                  # edge-replicated border around every chart
  object_density: 2.5            # objects get this many times the room's texels per metre

camera_rig:
  n_views: 48
  width: 640
  height: 480
  fov_x_deg: 70.0
  target: [0.0, 0.45, 0.0]       # every camera looks at this point (plus jitter)
  radii: [1.9, 1.5]              # ellipse radii along x and z around the target, metres
  height_mid: 1.35               # camera heights height_mid + height_amp * sin(height_cycles * angle)
  height_amp: 0.4
  height_cycles: 2
  target_jitter: 0.10            # metres, uniform per axis, seeded
  start_angle_deg: 0.0
  seed: 0
  heldout_every: 8               # views 7, 15, ... are held out (0: none)

capture:                         # what the simulated camera does to each rendered view
  base_exposure_ev: 0.0          # exposure every view gets
  exposure_ev: 0.5               # plus a seeded uniform offset in [-0.5, +0.5] EV per view
  white_balance: 0.04            # per-channel gain 1 + uniform(-0.04, +0.04), seeded per view
  seed: 0                        # seeds exposure, white balance and render samples, with the view index

render:
  spp: 16                        # samples per pixel (denoised: see benchmarks/capture_sfm.py)
  denoise: true                  # OIDN (albedo + normal guided) when spp < denoise_below_spp
  denoise_below_spp: 64           # measured: OIDN helps below 64 spp, its bias costs PSNR above (benchmark_capture)
  max_depth: auto                # "auto": from albedo and light (render_view.py logs why), or an integer
  a_min: 0.001                   # minimum Beckmann a (docs/conventions.md)
