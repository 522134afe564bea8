# polygon with the world's noise off (no wheel noise, no slip): examples/scenarios/polygon_exact.yaml
# holds every vertex to 2 cm. The same robot and behaviour as examples/sim/polygon.yaml, but only the
# triangle and the square: the firmware in simavr is the slow backend, and the emulator drives all four.
camera:
  source: world
  width: 320
  height: 240
  fps: 15

world:
  file: ../worlds/polygon.yaml
  start: [0.0, 0.0, 0.0]
  camera: {x: 0.06, z: 0.12, tilt_deg: 40, hfov_deg: 62}
  wheel_noise: 0.0

behaviours:
  polygon:
    first_sides: 3
    last_sides: 4
    diameter_m: 1.0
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

pipeline:
  tick_hz: 50

logging:
  level: INFO
  target: stderr

stats:
  interval_s: 5
