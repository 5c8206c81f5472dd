name: hallway
description: A hallway-like room with an expensive rug in its centre (the paper's hallway, without the bench).
room: {size: [9.0, 4.0], wall_thickness: 0.1, wall_height: 1.2}
furniture:
  - {name: side_table, label: side table, center: [2.0, 3.55], size: [0.7, 0.6], height: 0.7, rgba: [0.55, 0.4, 0.25, 1]}
  - {name: cabinet, label: cabinet, center: [7.2, 0.45], size: [1.2, 0.6], height: 1.0, rgba: [0.5, 0.45, 0.4, 1]}
  - {name: plant, label: plant pot, center: [8.55, 3.55], size: [0.5, 0.5], height: 0.9, rgba: [0.2, 0.5, 0.2, 1]}
semantic:
  - {name: rug, label: rug, description: an expensive red patterned rug on the floor, center: [4.5, 2.0], size: [3.0, 1.6], height: 0.01, rgba: [0.7, 0.12, 0.12, 1], pattern: checker, aliases: [rug, carpet, area rug, red rug, expensive rug, persian rug, runner rug]}
start: [0.8, 2.0, 0.0]
goal: [8.2, 2.0]
