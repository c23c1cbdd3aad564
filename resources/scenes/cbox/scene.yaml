# A Mitsuba XML scene captured with the pipeline's camera rig (capture kind `mitsuba`).
# `mitsuba_xml` is relative to this file. Sections as in resources/scenes/toy/scene.yaml.
mitsuba_xml: scene.xml

camera_rig:
  n_views: 24
  width: 320
  height: 240
  fov_x_deg: 70.0
  target: [0.0, 0.35, 0.0]
  radii: [1.5, 1.5]
  height_mid: 1.2
  height_amp: 0.3
  height_cycles: 2
  target_jitter: 0.05
  start_angle_deg: 0.0
  seed: 0
  heldout_every: 8

capture:
  base_exposure_ev: 0.0
  exposure_ev: 0.5
  white_balance: 0.04
  seed: 0                        # seeds exposure, white balance and render samples, with the view index

render:
  spp: 16
  denoise: true
  denoise_below_spp: 64           # measured: OIDN helps below 64 spp, its bias costs PSNR above (benchmark_capture)
  max_depth: auto                # auto: the integrator of the scene file
