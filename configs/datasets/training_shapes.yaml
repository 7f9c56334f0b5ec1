# Not in the paper: the training arrangements with three more object shapes (a wide plate, an L-shaped plate, a
# trapezoid), none of the novel objects' (T-panel, triangle, asymmetric panel). Trains together with `training`
# (cograsp train CONFIG --data data/training_planner7 data/training_shapes) so that the model sees more than two
# outlines; Table IV's novel objects stay unseen. 2 arrangements x 3 objects x 6 tables x 24 yaws = 864 situations.
name: training_shapes
scenes: [training_a, training_b]
objects: [wide_plate, l_plate, trapezoid]
tables: all
yaws: 24
goal: nearest_room_across
