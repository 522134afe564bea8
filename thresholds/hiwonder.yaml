# Hiwonder LAB thresholds (TurboPi / TonyPi lab_config.yaml), OpenCV 8-bit LAB:
# L 0-255, A and B 0-255 with 128 neutral. Tune them with locked exposure and white balance.
# Kept as the kit ships them, for its exercises; rovi's default is lab.yaml, whose blue does
# not take in grey floors (this blue, B <= 120 at any L, does).
space: lab
red:
  min: [0, 150, 130]
  max: [255, 255, 255]
green:
  min: [47, 0, 135]
  max: [255, 110, 255]
blue:
  min: [0, 0, 0]
  max: [255, 146, 120]
black:
  min: [0, 0, 0]
  max: [89, 255, 255]
white:
  min: [193, 0, 0]
  max: [255, 255, 255]
# Not in the Hiwonder set: traffic-light and circle seeds need a yellow. Sits between red
# (A >= 150) and green (A <= 110), with the strong B of yellow paint.
yellow:
  min: [100, 111, 160]
  max: [255, 149, 255]
