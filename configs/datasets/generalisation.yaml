# Paper Sec. IV-C: 3 novel objects x 6 tables x 10 yaws = 180 situations in an unseen arrangement.
name: generalisation
scenes: [generalisation]
objects: [t_panel, triangle, asymmetric_panel]
tables: all
yaws: 10
goal: nearest_room_across
