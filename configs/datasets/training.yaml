# Paper Sec. IV-A training set: 2 table arrangements x 2 objects x 6 tables x 24 yaws = 576 situations.
name: training
scenes: [training_a, training_b]
objects: [bar, rectangle]
tables: all                         # or a list of table names
yaws: 24                            # uniform over [-pi, pi)
goal: nearest_room_across           # centre of the nearest unoccupied room across the passage
