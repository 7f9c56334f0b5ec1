# Not in the paper: a third training arrangement (configs/scenes/training_c.yaml) with the paper's training
# objects, so that the CE model sees more kinds of maps. Trains together with `training` (cograsp train CONFIG
# --data data/training_planner7 data/training_c). 1 arrangement x 2 objects x 6 tables x 24 yaws = 288 situations.
name: training_c
scenes: [training_c]
objects: [bar, rectangle]
tables: all
yaws: 24
goal: nearest_room_across
