# The demo's room: a red ball waits ahead-left of the robot, then rolls away to the far wall.
description: a red ball that rolls to the far wall of a walled room
floor: {size: [3.4, 3.0], origin: [-0.8, -1.5], color: grey, texture: 6, gradient: 0.15}
balls:
  - name: ball
    color: red
    radius: 0.05
    position: [0.7, 0.35]
    path: [[3.0, 0.7, 0.35], [9.0, 1.6, -0.25], [15.0, 2.5, 0.1]]   # waits 3 s, rolls, stops at the wall
walls:
  - {start: [-0.8, -1.5], end: [2.6, -1.5]}
  - {start: [2.6, -1.5], end: [2.6, 1.5], color: white}
  - {start: [2.6, 1.5], end: [-0.8, 1.5]}
  - {start: [-0.8, 1.5], end: [-0.8, -1.5]}
boxes:
  - {name: crate, position: [1.2, 1.1], size: [0.3, 0.3], color: blue}
