# Manchester Robotics (Puzzlebot) HSV thresholds, OpenCV 8-bit HSV: H 0-180, S and V 0-255.
space: hsv
red:
  min: [0, 88, 179]
  max: [33, 255, 255]
green:
  min: [49, 39, 130]
  max: [98, 255, 255]
