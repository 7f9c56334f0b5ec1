# The default task in the walled-off lab: every pair is infeasible.
scene: lab_blocked
object: lab_bar
start: {table: table_1, yaw: 0.5}
goal: {room: room_a}
