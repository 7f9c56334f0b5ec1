# Training object 1 (paper Fig. 5b): a long bar with ten cylindrical grasp elements.
name: bar
polygon: [[-0.80, -0.05], [0.80, -0.05], [0.80, 0.05], [-0.80, 0.05]]
grasp_points:
  - [-0.60, -0.05]
  - [-0.20, -0.05]
  - [0.20, -0.05]
  - [0.60, -0.05]
  - [0.80, 0.00]
  - [0.60, 0.05]
  - [0.20, 0.05]
  - [-0.20, 0.05]
  - [-0.60, 0.05]
  - [-0.80, 0.00]
grasp_height: 0.45
thickness: 0.04
