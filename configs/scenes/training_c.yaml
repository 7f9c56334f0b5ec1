# Training table arrangement C (not in the paper): six tables at new places and five turns, one in mid-room.
# Same walls and rooms as A. More kinds of maps for the CE model (docs/model.md, "A third arrangement").
name: training_c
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
  - {name: table_1, kind: table, center: [1.5, 2.0], size: [1.0, 0.6], yaw: 1.0472, height: 0.40}
  - {name: table_2, kind: table, center: [3.8, 4.2], size: [1.0, 0.6], height: 0.40}
  - {name: table_3, kind: table, center: [2.2, 5.0], size: [1.0, 0.6], yaw: 0.3491, height: 0.40}
  - {name: table_4, kind: table, center: [1.0, 3.9], size: [1.0, 0.6], yaw: 1.5708, height: 0.40}
  - {name: table_5, kind: table, center: [3.3, 1.0], size: [1.0, 0.6], yaw: -0.5236, height: 0.40}
  - {name: table_6, kind: table, center: [2.7, 3.2], size: [1.0, 0.6], yaw: 0.7854, height: 0.40}
rooms:
  - {name: room_1, center: [8.6, 1.05]}
  - {name: room_2, center: [8.6, 3.0]}
  - {name: room_3, center: [8.6, 4.95]}
