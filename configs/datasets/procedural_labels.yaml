# Not in the paper: the procedural family's situations for complete labels (docs/procedural.md): 400 situations,
# each its own scene and object (one start table, one yaw), so that a split by situation is a split by scene and
# the test scenes are never seen in training. Its own seed: none of its scenes is one of configs/datasets/procedural.yaml.
name: procedural_labels
family: procedural
seed: 20261223
scenes: 400
objects_per_scene: 1
tables: 1
yaws: 1
goal: nearest_room_across
