# Extra training object (not in the paper): an L-shaped plate, 1.20 x 0.80 m, arms 0.35 m wide, 14 grasp points spaced evenly along its perimeter (4.00 m).
# Trains the CE model on more shapes than the paper's bar and rectangle; none of the novel objects' shapes.
name: l_plate
polygon: [[-0.55, -0.4], [0.65, -0.4], [0.65, -0.05], [-0.2, -0.05], [-0.2, 0.4], [-0.55, 0.4]]
grasp_points:
  - [-0.407, -0.400]
  - [-0.121, -0.400]
  - [0.164, -0.400]
  - [0.450, -0.400]
  - [0.650, -0.314]
  - [0.629, -0.050]
  - [0.343, -0.050]
  - [0.057, -0.050]
  - [-0.200, -0.021]
  - [-0.200, 0.264]
  - [-0.350, 0.400]
  - [-0.550, 0.314]
  - [-0.550, 0.029]
  - [-0.550, -0.257]
grasp_height: 0.45
thickness: 0.04
