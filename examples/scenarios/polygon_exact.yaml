description: polygon with the noise off holds every vertex of the triangle and the square within 2 cm, path inside the circle + 3 cm
world: ../worlds/polygon.yaml
config: ../sim/polygon_exact.yaml
duration_s: 40
backends: [simavr]   # the suite runs the noisy course (polygon) on the emulator
criteria:
  # every vertex (polygon.py: vertex k of the n-gon at (0.5 sin(2 pi k/n), 0.5 - 0.5 cos(2 pi k/n))), within 2 cm
  - {metric: closest_approach_m, stat: max, max: 0.02, args: {points: [
      [0.433, 0.75], [-0.433, 0.75], [0.0, 0.0],
      [0.5, 0.5], [0.0, 1.0], [-0.5, 0.5]]}}
  - {metric: radius_m, stat: max, max: 0.53, args: {center: [0.0, 0.5]}}   # inside the circle + 3 cm
  - {metric: collisions, max: 0}
