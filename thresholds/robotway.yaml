# Robotway HSV thresholds, OpenCV 8-bit HSV: H 0-180, S and V 0-255.
# Hue is circular: a hue min above its max wraps through 180, so the reds just below 180
# can join the seed's 0-10 with `min: [156, 43, 46]` and `max: [10, 255, 255]`.
space: hsv
red:
  min: [0, 43, 46]
  max: [10, 255, 255]
green:
  min: [40, 43, 46]
  max: [77, 255, 255]
blue:
  min: [100, 43, 46]
  max: [124, 255, 255]
