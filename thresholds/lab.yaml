# rovi's default LAB thresholds, OpenCV 8-bit LAB: L 0-255, A and B 0-255 with 128 neutral.
# Every colour keeps clear of the neutral axis (A, B near 128), so a grey floor, its texture,
# JPEG chroma noise and a white-balance cast of several levels are no colour: blue needs
# B <= 112 (Hiwonder's lab_config accepts B <= 120 with any L and A <= 146, which takes in
# cool greys and leaves out saturated sRGB blue, A ~ 169). The kits' own tables are
# hiwonder.yaml, robotway.yaml and manchester.yaml (see README.md). Green (A <= 100) and
# yellow (A >= 102) do not overlap, so an sRGB yellow (A ~ 107) is not green as well.
space: lab
red:
  min: [20, 150, 130]
  max: [255, 255, 255]
green:
  min: [40, 0, 130]
  max: [255, 100, 255]
blue:
  min: [15, 100, 0]
  max: [255, 220, 112]
yellow:
  min: [100, 102, 160]
  max: [255, 149, 255]
black:
  min: [0, 0, 0]
  max: [89, 255, 255]
white:
  min: [193, 0, 0]
  max: [255, 255, 255]
