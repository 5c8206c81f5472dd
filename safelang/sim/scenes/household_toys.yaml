name: household_toys
description: The household without the coffee spill, for the paper's second qualitative hardware scene ("Avoid the dog toys and the laundry").
room: {size: [8.0, 6.0], wall_thickness: 0.1, wall_height: 1.2}
furniture:
  - {name: couch, label: couch, center: [2.5, 5.4], size: [2.2, 0.9], height: 0.8, rgba: [0.35, 0.4, 0.5, 1]}
  - {name: dining_table, label: dining table, center: [6.0, 4.6], size: [1.4, 0.9], height: 0.75, rgba: [0.55, 0.4, 0.25, 1]}
  - {name: dresser, label: dresser, center: [6.8, 0.5], size: [1.2, 0.6], height: 1.0, rgba: [0.5, 0.35, 0.25, 1]}
semantic:
  - {name: dog_toys, label: dog toys, description: chew toys and balls for the dog scattered on the floor, center: [4.4, 3.1], size: [0.8, 0.6], height: 0.08, rgba: [0.9, 0.4, 0.1, 1], pattern: checker, aliases: [toys, dog toys, toy, chew toys, balls, ball, squeaky toys]}
  - {name: laundry, label: laundry, description: a pile of dirty laundry and clothes on the floor, center: [5.9, 2.9], size: [0.8, 0.6], height: 0.12, rgba: [0.6, 0.65, 0.85, 1], aliases: [laundry, clothes, clothing, pile of clothes, laundry pile, dirty clothes, washing, garments]}
start: [0.8, 3.0, 0.0]
goal: [7.2, 3.0]
