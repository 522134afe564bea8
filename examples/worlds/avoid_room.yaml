# A 3 m x 3 m room with six boxes, some turned, for sonar obstacle avoidance (examples/scenarios/avoid.yaml).
description: a walled 3 m x 3 m room with six boxes; the robot starts in the middle facing one
floor: {size: [3.0, 3.0], origin: [-1.5, -1.5], color: grey, texture: 4}
walls:
  - {start: [-1.5, -1.5], end: [1.5, -1.5]}
  - {start: [1.5, -1.5], end: [1.5, 1.5]}
  - {start: [1.5, 1.5], end: [-1.5, 1.5]}
  - {start: [-1.5, 1.5], end: [-1.5, -1.5]}
boxes:
  - {position: [0.9, 0.1], size: [0.3, 0.3], color: yellow}
  - {position: [0.5, -0.9], size: [0.4, 0.2], color: blue}
  - {position: [-0.6, 0.7], size: [0.25, 0.35], yaw_deg: 30, color: red}
  - {position: [-0.9, -0.6], size: [0.3, 0.3], yaw_deg: 45, color: green}
  - {position: [0.4, 0.9], size: [0.2, 0.4], color: white}
  - {position: [-0.2, -0.55], size: [0.2, 0.2], yaw_deg: 20, color: black}
