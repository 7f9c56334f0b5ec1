# Extra training object (not in the paper): a wide rectangular plate, 1.20 x 0.80 m (the novel objects' size), 12 grasp points spaced evenly along its 4.00 m perimeter (4.00 m).
# Trains the CE model on more shapes than the paper's bar and rectangle; none of the novel objects' shapes.
name: wide_plate
polygon: [[-0.6, -0.4], [0.6, -0.4], [0.6, 0.4], [-0.6, 0.4]]
grasp_points:
  - [-0.433, -0.400]
  - [-0.100, -0.400]
  - [0.233, -0.400]
  - [0.567, -0.400]
  - [0.600, -0.100]
  - [0.600, 0.233]
  - [0.433, 0.400]
  - [0.100, 0.400]
  - [-0.233, 0.400]
  - [-0.567, 0.400]
  - [-0.600, 0.100]
  - [-0.600, -0.233]
grasp_height: 0.45
thickness: 0.04
