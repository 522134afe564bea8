# QR moves on a mecanum robot: cards "1".."4" move it forward, backward, right, left for 2 s at
# 0.6 of full speed; anything else is logged and ignored. Used by examples/scenarios/qr_moves.yaml.
camera:
  source: world
  width: 640
  height: 480
  fps: 30

world:
  file: ../worlds/qr_cards.yaml
  start: [0.0, 0.0, 0.0]
  camera: {x: 0.06, z: 0.12, tilt_deg: 0, hfov_deg: 62}
  wheel_noise: 0.02

detectors:
  qr: {}

behaviours:
  qr_moves: {}

link:
  port: emulator

robot:
  kinematics: mecanum
  wheel_radius_m: 0.033
  track_width_m: 0.15
  wheel_base_m: 0.15
  ticks_per_rev: 1320
  max_wheel_speed_mps: 0.2356   # the backends' wheel: 1500 ticks/s at full PWM
  max_speed_mps: 0.2            # "full speed": the moves run at 0.12 m/s
  motor_map: [0, 1, 2, 3]

pid:
  motor_mode: ticks

logging:
  level: INFO
  target: stderr

stats:
  interval_s: 5
