# The lab with its passage walled off (wall_3): no pair can reach room_a (mission fault tests).
# The map is the motion-capture volume; there are no outer walls.
name: lab_blocked
bounds: [[0.0, 0.0], [8.0, 5.0]]   # [m] min corner, max corner
resolution: 0.05                    # [m] raster cell
robots: dingo_gen3lite
obstacles:                          # boxes; kind is wall or table
  - {name: wall_1, kind: wall, center: [4.15, 1.0], size: [0.5, 2.0], yaw: 0.0, height: 2.0}
  - {name: wall_2, kind: wall, center: [4.15, 3.825], size: [0.5, 2.35], yaw: 0.0, height: 2.0}
  - {name: wall_3, kind: wall, center: [4.15, 2.325], size: [0.5, 0.65], yaw: 0.0, height: 2.0}
  - {name: table_1, kind: table, center: [1.5, 1.2], size: [0.6, 0.5], yaw: 0.0, height: 0.40}
  - {name: table_2, kind: table, center: [1.6, 3.8], size: [0.6, 0.5], yaw: 0.0, height: 0.40}
rooms:                              # goal places
  - {name: room_a, center: [6.5, 1.2]}
  - {name: room_b, center: [6.5, 3.8]}
