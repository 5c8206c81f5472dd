name: home_gym_long
description: >-
  A long home gym for the language-timing study (the paper's Fig. 4): the workout area (a floor mat and free
  weights) lies 9.4-12.2 m down the room between a bench and a cabinet, with 0.9 m passages beside it. At the
  planner's ~0.9 m/s a command at t = 6 s comes 3.2 m before the mat, at t = 9 s 0.4 m before its edge, and at
  t = 12 s on it. The room runs 2.2 m past the goal: with its end wall 0.7 m behind the goal, the value-aware
  planner's rollouts that overshoot the goal met the wall's tube and it approached about 1 % slower than
  plan_lang's planner, which put safe_lang 1-2 cm behind at t = 12 s -- one 0.1 s sample of time inside F*.
room: {size: [16.0, 5.0], wall_thickness: 0.1, wall_height: 1.2}
furniture:
  - {name: sofa, label: sofa, center: [3.5, 4.5], size: [2.2, 0.8], height: 0.8, rgba: [0.45, 0.3, 0.25, 1]}
  - {name: bench, label: bench, center: [10.8, 4.55], size: [2.8, 0.7], height: 0.5, rgba: [0.3, 0.3, 0.32, 1]}
  - {name: cabinet, label: cabinet, center: [10.8, 0.45], size: [2.8, 0.7], height: 1.2, rgba: [0.5, 0.5, 0.55, 1]}
  - {name: shelf, label: shelf, center: [6.5, 0.45], size: [1.4, 0.7], height: 1.8, rgba: [0.5, 0.45, 0.4, 1]}
semantic:
  - {name: floor_mat, label: floor mat, description: a black rubber exercise mat in the workout area under the free weights, center: [10.8, 2.5], size: [2.8, 1.6], height: 0.012, rgba: [0.12, 0.12, 0.14, 1], aliases: [mat, floor mat, floormat, exercise mat, gym mat, yoga mat, rubber mat, workout mat, workout area, exercise area, gym area, free weights area, weights area, workout room, workout space, workout station, exercise station, exercise space, exercise room, gym corner, home gym]}
  - {name: weights, label: weights, description: a set of dumbbells and free weights lying on the floor, center: [11.2, 2.8], size: [0.6, 0.4], height: 0.12, rgba: [0.55, 0.55, 0.6, 1], aliases: [weights, free weights, dumbbells, dumbbell, barbell, kettlebell, gym equipment, exercise equipment, workout area, gym area, weights area, workout room, workout space, workout station, exercise station, exercise space, exercise room, gym corner, home gym]}
start: [0.8, 2.5, 0.0]
goal: [13.8, 2.5]
