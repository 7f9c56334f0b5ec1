# A training-set situation: the long bar on table_3 of arrangement A, to the nearest room across the passage.
scene: training_a
object: bar
start: {table: table_3, yaw: 0.0}
goal: {room: nearest_across}
