# Every vision detector with its parameters at their defaults (the seeds' values where a seed
# had one). Copy the ones you need into your robot's config; leave out a parameter to keep its
# default. Try them on pictures with `rovi detect --config examples/detectors.yaml IMAGE...`.
#
# Pixel sizes and areas are full-frame pixels, whatever the processing size. Colour names
# refer to a thresholds file: a name is looked up next to this config, then in the working
# directory, then among rovi's shipped sets (thresholds/lab.yaml: rovi's LAB red, green, blue,
# yellow, black and white, kept off grey; hiwonder.yaml: the Hiwonder kits' LAB table;
# manchester.yaml and robotway.yaml: HSV sets; see thresholds/README.md).

detectors:
  color:                       # colour blobs, tracked, with a majority vote
    thresholds: lab.yaml
    colors: [red, green, blue]
    # space: lab               # optional check: must match the thresholds file's space
    size: [320, 240]           # processing size ([] = full frame)
    blur: 3                    # Gaussian kernel (sigma 3), 0 = off
    open: 3                    # erode then dilate, removes specks; 0 = off
    close: 0                   # dilate then erode, fills pinholes; 0 = off
    min_area: 200              # blobs must be larger (the seed's 50 at 320x240)
    max_blobs: 8               # per colour, largest first; 0 = all
    track_gate: 100            # px: a blob continues the nearest track within this distance
    track_forget: 10           # frames a track survives unseen
    vote_frames: 3             # majority vote of the dominant colour over N frames, 0 = off
    vote_min_area: 800         # px^2 a blob needs to count as dominant

  line:                        # line following over weighted strips
    thresholds: lab.yaml
    color: black
    # pick: [320, 440]         # instead of color: take the colour under this pixel of the first frame
    pick_scale: 0.5            # picked LAB +- (100, 50, 50) * pick_scale
    pick_radius: 3
    strips:                    # [top, bottom, weight], fractions of the frame height
      - [0.90, 0.92, 0.7]
      - [0.78, 0.80, 0.2]
      - [0.66, 0.68, 0.1]
    blur: 3
    open: 3
    min_area: 30

  circles:                     # Hough circles on colour masks
    thresholds: lab.yaml
    colors: [red, green, yellow]
    size: [320, 240]
    blur: 3
    open: 3
    min_radius: 8
    max_radius: 0              # 0 = no limit
    min_dist: 20
    method: alt                # alt (HOUGH_GRADIENT_ALT) or gradient
    param1: 300
    param2: 0.85
    max_circles: 8
    min_fill: 0.9              # share of each circle the colour must cover
    max_deviation: 0.02        # RMS radial deviation of the outline / radius (+ 0.25 px): no hexagons

  shapes:                      # triangle / quadrilateral / pentagon / hexagon / circle
    thresholds: lab.yaml
    colors: [red, green, blue, yellow]
    grey: auto                 # greyscale shapes too: auto (polarity from the border), dark, light, off
    grey_threshold: 0          # 0 = Otsu; the course's fixed threshold is 127
    grey_contrast: 40          # Otsu: grey levels between the two sides, else no greyscale shapes
    size: []                   # full frame keeps corners sharp
    blur: 3
    open: 3
    min_area: 400
    epsilon: 0.03              # approxPolyDP tolerance, fraction of the hull perimeter
    circle_fill: 0.88          # area / enclosing-circle area that makes a circle
    min_fill: 0.1              # below: a sliver, not a shape
    min_solidity: 0.8          # area / convex hull area below which a contour is ragged

  traffic_light:               # red / yellow / green lamp, or off
    size: [320, 240]
    blur: 3
    s_min: 100
    v_min: 60
    v_ratio: 0.6               # lamps must reach this share of the brightest saturated pixel
    min_area: 80
    min_circularity: 0.6
    dark_ring: 0.5             # a lamp's surroundings must be darker than this share of it; 0 = off
    hues: {red: [160, 10], yellow: [15, 35], green: [40, 95]}

  angle:                       # direction from the first colour to the second, 0-360 deg
    thresholds: lab.yaml
    colors: [red, green]
    size: [320, 240]
    blur: 3
    open: 3
    min_area: 200

  trail:                       # recent path of one colour
    thresholds: lab.yaml
    color: red
    seconds: 2.0
    max_points: 64
    size: [320, 240]
    blur: 3
    open: 3
    min_area: 200

  corners:                     # Harris corners
    max_corners: 50
    quality: 0.01
    min_distance: 10
    block_size: 3
    k: 0.04
    size: [320, 240]
    subpixel: true

  watershed:                   # touching blobs of one colour, split and counted
    thresholds: lab.yaml
    color: red
    size: [320, 240]
    blur: 3
    open: 3
    min_area: 200
    min_distance: 10
    min_depth: 3

  # qr: {}                     # QR codes: see daemon/rovi/vision/qr.py for its parameters
  # apriltag: {tag_size: 0.05} # AprilTag 36h11 with pose: see daemon/rovi/vision/apriltag.py
