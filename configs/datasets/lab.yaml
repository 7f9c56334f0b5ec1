# The physical lab's objects in the lab scene (paper Sec. IV-D).
name: lab
scenes: [lab]
objects: [lab_bar, lab_l_panel]
tables: all
yaws: 24
goal: nearest_room_across
