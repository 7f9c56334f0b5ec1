# Extra training object (not in the paper): an isosceles trapezoid, 1.30 m base, 0.60 m top, 0.70 m high, 12 grasp points spaced evenly along its perimeter (3.47 m).
# Trains the CE model on more shapes than the paper's bar and rectangle; none of the novel objects' shapes.
name: trapezoid
polygon: [[-0.65, -0.3], [0.65, -0.3], [0.3, 0.4], [-0.3, 0.4]]
grasp_points:
  - [-0.506, -0.300]
  - [-0.217, -0.300]
  - [0.072, -0.300]
  - [0.361, -0.300]
  - [0.649, -0.300]
  - [0.521, -0.042]
  - [0.392, 0.216]
  - [0.217, 0.400]
  - [-0.072, 0.400]
  - [-0.327, 0.346]
  - [-0.456, 0.087]
  - [-0.585, -0.171]
grasp_height: 0.45
thickness: 0.04
