# The physical lab's straight bar lying along x on table_1: the robots can carry it end-first through the passage.
scene: lab
object: lab_bar
start: {table: table_1, yaw: 0.0}
goal: {room: room_a}
