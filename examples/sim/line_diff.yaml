# Line following on the 0.3 m-radius loop (examples/worlds/line_loop.yaml), differential drive.
# Used by examples/scenarios/line_loop.yaml; `rovi run -c examples/sim/line_diff.yaml` runs it for
# as long as you like.
camera:
  source: world
  width: 640
  height: 480
  fps: 30

world:
  file: ../worlds/line_loop.yaml
  start: [0.2, 0.0, 0.0]
  camera: {x: 0.06, z: 0.12, tilt_deg: 40, hfov_deg: 62}
  wheel_noise: 0.02

detectors:
  line:
    thresholds: lab.yaml
    color: black

behaviours:
  line_follow:
    speed_mps: 0.2

link:
  port: emulator

robot:
  kinematics: diff
  wheel_radius_m: 0.033
  track_width_m: 0.15
  ticks_per_rev: 1320
  max_wheel_speed_mps: 0.2356   # the backends' wheel: 1500 ticks/s at full PWM
  max_speed_mps: 0.2
  motor_map: [0, 1]

pid:
  motor_mode: ticks

logging:
  level: INFO
  target: stderr

stats:
  interval_s: 5
