# The physical lab's L-shaped panel, from table_1 through the passage to room_a.
scene: lab
object: lab_l_panel
start: {table: table_1, yaw: 0.0}
goal: {room: room_a}
