# Line following with its gates: a traffic light and a box on the track (examples/worlds/line_gates.yaml).
# The camera looks less steeply down (30 deg) to see the low light, so the heading gain is lower.
# Used by examples/scenarios/line_gates.yaml.
camera:
  source: world
  width: 640
  height: 480
  fps: 30

world:
  file: ../worlds/line_gates.yaml
  start: [0.2, 0.0, 0.0]
  camera: {x: 0.06, z: 0.12, tilt_deg: 30, hfov_deg: 62}
  wheel_noise: 0.02
  sonar: {x: 0.08, cone_deg: 15}

detectors:
  traffic_light: {}
  line:
    thresholds: lab.yaml
    color: black

behaviours:
  line_follow:
    speed_mps: 0.2
    heading: {kp: 0.7, kd: 0.05}
    obstacle_stop_mm: 200
    obstacle_clear_mm: 250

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
