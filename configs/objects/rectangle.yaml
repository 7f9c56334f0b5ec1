# Training object 2 (paper Fig. 5b): a rectangular panel with ten grasp elements around its perimeter.
name: rectangle
polygon: [[-0.50, -0.30], [0.50, -0.30], [0.50, 0.30], [-0.50, 0.30]]
grasp_points:
  - [-0.30, -0.30]
  - [0.00, -0.30]
  - [0.30, -0.30]
  - [0.50, -0.15]
  - [0.50, 0.15]
  - [0.30, 0.30]
  - [0.00, 0.30]
  - [-0.30, 0.30]
  - [-0.50, 0.15]
  - [-0.50, -0.15]
grasp_height: 0.45
thickness: 0.04
