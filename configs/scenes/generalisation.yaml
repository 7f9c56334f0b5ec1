# Generalisation arrangement (paper Fig. 7b): six tables; table_2 is boxed in by the divider wall and
# table_3, like the paper's hardest table. Sizes are ours (docs/scenes.md).
name: generalisation
bounds: [[0.0, 0.0], [10.0, 6.0]]   # [m]
resolution: 0.05                     # [m]
robots: dingo_gen3lite
obstacles:
  # outer walls
  - {name: wall_south, kind: wall, center: [5.0, 0.05], size: [10.0, 0.1], height: 2.0}
  - {name: wall_north, kind: wall, center: [5.0, 5.95], size: [10.0, 0.1], height: 2.0}
  - {name: wall_west, kind: wall, center: [0.05, 3.0], size: [0.1, 5.8], height: 2.0}
  - {name: wall_east, kind: wall, center: [9.95, 3.0], size: [0.1, 5.8], height: 2.0}
  # divider with the narrow passage: y in [2.5, 3.5] (1.00 m wide, 0.30 m long)
  - {name: divider_south, kind: wall, center: [5.0, 1.300], size: [0.3, 2.400], height: 2.0}
  - {name: divider_north, kind: wall, center: [5.0, 4.700], size: [0.3, 2.400], height: 2.0}
  # partitions between the rooms across the passage
  - {name: partition_1, kind: wall, center: [8.95, 2.0], size: [1.9, 0.15], height: 2.0}
  - {name: partition_2, kind: wall, center: [8.95, 4.0], size: [1.9, 0.15], height: 2.0}
  # tables: 1.00 x 0.60 m, 0.40 m high
  - {name: table_1, kind: table, center: [1.2, 1.4], size: [1.0, 0.6], height: 0.40}
  - {name: table_2, kind: table, center: [4.0, 4.4], size: [1.0, 0.6], yaw: 1.5708, height: 0.40}
  - {name: table_3, kind: table, center: [3.0, 5.0], size: [1.0, 0.6], height: 0.40}
  - {name: table_4, kind: table, center: [2.6, 2.4], size: [1.0, 0.6], yaw: 0.5236, height: 0.40}
  - {name: table_5, kind: table, center: [1.3, 4.0], size: [1.0, 0.6], yaw: 1.5708, height: 0.40}
  - {name: table_6, kind: table, center: [3.4, 1.0], size: [1.0, 0.6], height: 0.40}
rooms:
  - {name: room_1, center: [8.6, 1.05]}
  - {name: room_2, center: [8.6, 3.0]}
  - {name: room_3, center: [8.6, 4.95]}
