# The physical lab's straight bar lying across the passage direction on table_1: to get through the 0.65 m
# passage the robots must turn it.
scene: lab
object: lab_bar
start: {table: table_1, yaw: 1.5708}
goal: {room: room_a}
