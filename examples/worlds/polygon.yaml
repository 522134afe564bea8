# The polygon course: an empty floor with the 1 m circle every figure is inscribed in drawn as tape
# (for the eye and the plot; nothing detects it). The robot starts at [0, 0, 0], the bottom of the
# circle, whose centre is (0, 0.5).
description: a 1 m circle on an empty floor, centre (0, 0.5), the start at its bottom
floor: {size: [3.0, 3.0], origin: [-1.5, -1.0], color: grey, texture: 4}
tape:
  - {name: circle, arc: {center: [0.0, 0.5], radius: 0.5, start_deg: 0, end_deg: 360}, width: 0.01, color: white}
events:
  - {at: 9, push: [0.04, 0.0, 10]}    # a shove mid-edge: 4 cm on and 10 degrees left; the wheels roll with it
