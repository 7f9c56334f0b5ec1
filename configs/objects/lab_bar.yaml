# Physical lab object 1 (paper Sec. IV-D): a straight bar, 0.63 m long.
name: lab_bar
polygon: [[-0.315, -0.03], [0.315, -0.03], [0.315, 0.03], [-0.315, 0.03]]
grasp_points:
  - [-0.20, -0.03]
  - [0.00, -0.03]
  - [0.20, -0.03]
  - [0.315, 0.00]
  - [0.20, 0.03]
  - [0.00, 0.03]
  - [-0.20, 0.03]
  - [-0.315, 0.00]
grasp_height: 0.45
thickness: 0.03
