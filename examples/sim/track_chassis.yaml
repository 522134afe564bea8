# track in chassis mode: the robot turns to a rolling ball and drives to hold 0.6 m from it
# (target_radius 0.06 of the frame width). Used by examples/scenarios/track_chassis.yaml.
camera:
  source: world
  width: 640
  height: 480
  fps: 30

world:
  file: ../worlds/ball_follow.yaml
  start: [0.0, 0.0, 0.0]
  camera: {x: 0.06, z: 0.12, tilt_deg: 12, hfov_deg: 62}

detectors:
  color:
    thresholds: lab.yaml
    colors: [red]

behaviours:
  sonar_stop: {stop_mm: 150}
  track: {color: red, mode: chassis, target_radius: 0.06}

link:
  port: emulator

robot:
  kinematics: diff
  wheel_radius_m: 0.033
  track_width_m: 0.15
  ticks_per_rev: 1320
  max_wheel_speed_mps: 0.2356   # the backends' wheel: 1500 ticks/s at full PWM
  motor_map: [0, 1]
  max_speed_mps: 0.2

pid:
  motor_mode: ticks

logging:
  level: INFO
  target: stderr

stats:
  interval_s: 5
