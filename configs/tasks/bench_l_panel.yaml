# Planner benchmark situation: the lab's L-shaped panel on table_3 of training arrangement A (m = 102
# candidates), to the nearest room across the passage. The training set's objects are the bar and the rectangle;
# this puts the non-convex L-panel into a training scene for the benchmark.
scene: training_a
object: lab_l_panel
start: {table: table_3, yaw: 0.0}
goal: {room: nearest_across}
