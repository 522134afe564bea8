# A 3 m x 3 m room with a red ball standing still ahead and to the left of the start.
description: a red ball at rest in a walled room
floor: {size: [3.0, 3.0], origin: [-1.0, -1.5], color: grey, texture: 6}
balls:
  - {name: ball, color: red, radius: 0.04, position: [1.0, 0.5]}
walls:
  - {start: [-1.0, -1.5], end: [2.0, -1.5]}
  - {start: [2.0, -1.5], end: [2.0, 1.5]}
  - {start: [2.0, 1.5], end: [-1.0, 1.5]}
  - {start: [-1.0, 1.5], end: [-1.0, -1.5]}
