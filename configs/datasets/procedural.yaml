# Not in the paper: a procedural family of lab-like situations (runtime/procedural, docs/procedural.md). Every
# scene, object, start table and yaw is drawn from the seed: 48 scenes x 2 objects x 2 tables x 3 yaws = 576
# situations, as many as the paper's training set.
name: procedural
family: procedural
seed: 20261222
scenes: 48                  # scenes drawn: outer bounds 6-12 x 4-8 m, one dividing wall with one or two passages
objects_per_scene: 2        # rigid panels drawn for each scene (bars, plates, L, T, bent, stars, n-gons)
tables: 2                   # start tables per scene, drawn among its 2-6 tables
yaws: 3                     # start yaws per table, evenly spaced from a drawn phase
goal: nearest_room_across   # the nearest unoccupied room on the goal side
scene:
  passage_width: [0.9, 1.6] # [m]
  second_passage: 0.25      # probability of a second passage
object:
  shapes: [bar, plate, l, t, bent, star, ngon]
