# The default task: the physical lab's straight bar, from table_1 through the passage to room_a.
scene: lab
object: lab_bar
start: {table: table_1, yaw: 0.5}   # object centred on the table
goal: {room: room_a}                # any yaw at the goal
