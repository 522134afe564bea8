# Balls appear in turn 0.3 m in front of a robot that stands still: red, green, blue, then red
# again, 2 s each with 1 s between. For color_warning (one beep per appearance, the LEDs in the
# colour) and color_reaction (nod for red, shake for green and blue).
description: red, green, blue and red balls appear in turn in front of the robot
floor: {size: [2.0, 2.0], origin: [-0.8, -1.0], color: white, texture: 4}
balls:
  - {name: red, color: red, radius: 0.04, position: [0.3, 0.0], hidden: true}
  - {name: green, color: green, radius: 0.04, position: [0.3, 0.0], hidden: true}
  - {name: blue, color: blue, radius: 0.04, position: [0.3, 0.0], hidden: true}
events:
  - {at: 1.0, show: red}
  - {at: 3.0, hide: red}
  - {at: 4.0, show: green}
  - {at: 6.0, hide: green}
  - {at: 7.0, show: blue}
  - {at: 9.0, hide: blue}
  - {at: 10.0, show: red}
  - {at: 12.0, hide: red}
