name: lab_caution_tape_spill
description: The caution-tape lab with a coffee spill beyond the taped-off area (the paper's qualitative hardware scene with both constraints, Fig. 1).
room: {size: [8.0, 6.0], wall_thickness: 0.1, wall_height: 1.2}
furniture:
  - {name: workbench, label: workbench, center: [2.0, 5.45], size: [2.0, 0.8], height: 0.9, rgba: [0.5, 0.5, 0.5, 1]}
  - {name: cart, label: cart, center: [6.5, 0.7], size: [0.8, 0.6], height: 0.9, rgba: [0.3, 0.3, 0.35, 1]}
semantic:
  - {name: coffee_spill, label: coffee spill, description: a puddle of spilled brown coffee on the floor, center: [6.1, 2.6], size: [0.7, 0.5], height: 0.003, rgba: [0.35, 0.2, 0.08, 1], aliases: [spill, coffee, coffee spill, spilled coffee, puddle, liquid, mess, stain, wet floor, wet spot]}
  - {name: taped_area, label: taped-off area, description: the floor area enclosed by yellow caution tape, center: [4.0, 3.0], size: [2.0, 2.0], height: 0.002, rgba: [0.72, 0.72, 0.68, 1], aliases: [caution tape, tape, taped area, taped-off area, restricted area, cordoned area, cordoned-off area, no-go zone, no-go area, closed area, construction area]}
visual:
  - {name: tape_south, label: caution tape, description: yellow and black caution tape on the floor, center: [4.0, 2.0], size: [2.06, 0.06], height: 0.006, rgba: [0.95, 0.85, 0.1, 1], pattern: stripes}
  - {name: tape_north, label: caution tape, description: yellow and black caution tape on the floor, center: [4.0, 4.0], size: [2.06, 0.06], height: 0.006, rgba: [0.95, 0.85, 0.1, 1], pattern: stripes}
  - {name: tape_west, label: caution tape, description: yellow and black caution tape on the floor, center: [3.0, 3.0], size: [0.06, 2.06], height: 0.006, rgba: [0.95, 0.85, 0.1, 1], pattern: stripes}
  - {name: tape_east, label: caution tape, description: yellow and black caution tape on the floor, center: [5.0, 3.0], size: [0.06, 2.06], height: 0.006, rgba: [0.95, 0.85, 0.1, 1], pattern: stripes}
start: [0.8, 3.0, 0.0]
goal: [7.2, 3.0]
