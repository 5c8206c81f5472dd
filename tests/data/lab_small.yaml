name: lab_small
description: A small copy of the caution-tape lab for the ROS end-to-end tests (a shorter drive, a smaller value grid).
room: {size: [5.0, 4.0], wall_thickness: 0.1, wall_height: 1.2}
furniture: []
semantic:
  - {name: taped_area, label: taped-off area, description: the floor area enclosed by yellow caution tape, center: [2.6, 2.0], size: [1.0, 1.0], height: 0.002, rgba: [0.72, 0.72, 0.68, 1], aliases: [caution tape, tape, taped area, taped-off area, restricted area]}
visual:
  - {name: tape_south, label: caution tape, description: yellow and black caution tape on the floor, center: [2.6, 1.5], size: [1.06, 0.06], height: 0.006, rgba: [0.95, 0.85, 0.1, 1], pattern: stripes}
  - {name: tape_north, label: caution tape, description: yellow and black caution tape on the floor, center: [2.6, 2.5], size: [1.06, 0.06], height: 0.006, rgba: [0.95, 0.85, 0.1, 1], pattern: stripes}
  - {name: tape_west, label: caution tape, description: yellow and black caution tape on the floor, center: [2.1, 2.0], size: [0.06, 1.06], height: 0.006, rgba: [0.95, 0.85, 0.1, 1], pattern: stripes}
  - {name: tape_east, label: caution tape, description: yellow and black caution tape on the floor, center: [3.1, 2.0], size: [0.06, 1.06], height: 0.006, rgba: [0.95, 0.85, 0.1, 1], pattern: stripes}
start: [0.6, 2.0, 0.0]
goal: [4.4, 2.0]
