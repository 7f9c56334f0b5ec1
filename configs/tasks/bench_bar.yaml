# Planner benchmark situation: the training bar on table_4 of arrangement B (m = 81 candidates), to the
# nearest room across the passage. A training-set situation: dataset training, scene training_b, yaw index 0.
scene: training_b
object: bar
start: {table: table_4, yaw: -3.141592653589793}
goal: {room: nearest_across}
