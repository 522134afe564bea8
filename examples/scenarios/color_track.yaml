description: color_track turns the robot until a still red ball is centred
world: ../worlds/ball_still.yaml
config: ../sim/color_track.yaml
duration_s: 12
backends: [emulator, simavr]
criteria:
  - {metric: target_offset_x, target: ball, stat: final, max: 0.10}
  - {metric: target_offset_x, target: ball, stat: max, after_s: 8, max: 0.10}
  - {metric: collisions, max: 0}
  - {metric: heading_change_deg, min: 15}
