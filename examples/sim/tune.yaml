# The robot for `rovi world tune`: the body of the simulated examples on an empty floor.
camera:
  source: world
  width: 640
  height: 480
  fps: 30

world:
  file: ../worlds/empty.yaml
  start: [0.0, 0.0, 0.0]
  camera: {x: 0.06, z: 0.12, tilt_deg: 20, hfov_deg: 62}

detectors:
  color:
    thresholds: lab.yaml
    colors: [red]

behaviours:
  sonar_stop:
    stop_mm: 150
  color_track:
    color: red
    forward_mps: 0.0

link:
  port: emulator

robot:
  kinematics: diff
  wheel_radius_m: 0.033
  track_width_m: 0.15
  ticks_per_rev: 1320
  max_wheel_speed_mps: 0.2356   # the backends' wheel: 1500 ticks/s at full PWM
  motor_map: [0, 1]

pid:
  motor_mode: ticks
  heading: {kp: 1.5, ki: 0.0, kd: 0.05}

logging:
  level: INFO
  target: stderr

stats:
  interval_s: 5
