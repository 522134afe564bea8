# Sonar obstacle avoidance in the room of examples/worlds/avoid_room.yaml (examples/scenarios/avoid.yaml):
# forward at 0.4 of full speed, turn away below 30 cm. No detector: the camera only closes the world's loop.
camera:
  source: world
  width: 320
  height: 240
  fps: 15

world:
  file: ../worlds/avoid_room.yaml
  start: [0.0, 0.0, 0.0]
  camera: {x: 0.06, z: 0.12, tilt_deg: 25, hfov_deg: 62}
  footprint_radius_m: 0.1
  wheel_noise: 0.02
  sonar: {x: 0.08, cone_deg: 15, noise_mm: 10}

behaviours:
  avoid:
    turn_below_mm: 300
    speed: 0.4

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

pipeline:
  tick_hz: 50

logging:
  level: INFO
  target: stderr

stats:
  interval_s: 5
