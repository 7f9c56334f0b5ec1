# Physical lab object 2 (paper Sec. IV-D): an L-shaped panel, 0.85 x 0.60 m, arms 0.25 m wide.
# Object frame near the centroid.
name: lab_l_panel
polygon: [[-0.34, -0.21], [0.51, -0.21], [0.51, 0.04], [-0.09, 0.04], [-0.09, 0.39], [-0.34, 0.39]]
grasp_points:
  - [-0.195, -0.21]
  - [0.095, -0.21]
  - [0.385, -0.21]
  - [0.51, -0.045]
  - [0.305, 0.04]
  - [0.015, 0.04]
  - [-0.09, 0.225]
  - [-0.215, 0.39]
  - [-0.34, 0.225]
  - [-0.34, -0.065]
grasp_height: 0.45
thickness: 0.03
