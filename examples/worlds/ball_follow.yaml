# A red ball rolls away from the robot, across and back, in a large room: for chassis following.
description: a red ball rolling away and across a 5 m room
floor: {size: [5.0, 4.0], origin: [-1.0, -2.0], color: grey, texture: 6}
balls:
  - name: ball
    color: red
    radius: 0.04
    position: [0.6, 0.0]
    path: [[2, 0.6, 0.0], [6, 1.1, 0.2], [10, 1.6, -0.2], [14, 2.0, 0.1], [18, 1.5, 0.3]]
walls:
  - {start: [-1.0, -2.0], end: [4.0, -2.0]}
  - {start: [4.0, -2.0], end: [4.0, 2.0]}
  - {start: [4.0, 2.0], end: [-1.0, 2.0]}
  - {start: [-1.0, 2.0], end: [-1.0, -2.0]}
