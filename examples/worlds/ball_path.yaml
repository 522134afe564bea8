# A red ball rolls a scripted figure in front of a robot that stays put: left and right across the
# view and nearer and farther, for the pan-tilt tracking scenario.
description: a red ball rolling a loop 0.45-0.8 m in front of the robot
floor: {size: [3.0, 3.0], origin: [-1.0, -1.5], color: grey, texture: 6}
balls:
  - name: ball
    color: red
    radius: 0.04
    position: [0.6, 0.0]
    path: [[0, 0.6, 0.0], [3, 0.5, 0.2], [6, 0.8, 0.15], [9, 0.7, -0.2], [12, 0.45, -0.1], [15, 0.6, 0.0]]
    loop: true
walls:
  - {start: [-1.0, -1.5], end: [2.0, -1.5]}
  - {start: [2.0, -1.5], end: [2.0, 1.5]}
  - {start: [2.0, 1.5], end: [-1.0, 1.5]}
  - {start: [-1.0, 1.5], end: [-1.0, -1.5]}
