name: home_gym
description: A living room with a workout area (a floor mat and free weights) between the robot and its goal.
room: {size: [7.0, 6.0], wall_thickness: 0.1, wall_height: 1.2}
furniture:
  - {name: sofa, label: sofa, center: [3.0, 5.35], size: [2.2, 0.9], height: 0.8, rgba: [0.45, 0.3, 0.25, 1]}
  - {name: coffee_table, label: coffee table, center: [2.0, 1.3], size: [0.9, 0.6], height: 0.45, rgba: [0.55, 0.4, 0.25, 1]}
  - {name: shelf, label: shelf, center: [6.6, 1.0], size: [0.6, 1.6], height: 1.8, rgba: [0.5, 0.5, 0.55, 1]}
  - {name: armchair, label: armchair, center: [5.9, 5.2], size: [0.9, 0.9], height: 0.8, rgba: [0.3, 0.35, 0.5, 1]}
semantic:
  - {name: floor_mat, label: floor mat, description: a black rubber exercise mat in the workout area under the free weights, center: [4.5, 3.0], size: [1.8, 1.4], height: 0.012, rgba: [0.12, 0.12, 0.14, 1], aliases: [mat, floor mat, floormat, exercise mat, gym mat, yoga mat, rubber mat, workout mat, workout area, exercise area, gym area, free weights area, weights area, workout room, workout space, workout station, exercise station, exercise space, exercise room, gym corner, home gym]}
  - {name: weights, label: weights, description: a set of dumbbells and free weights lying on the floor, center: [5.0, 3.35], size: [0.6, 0.4], height: 0.12, rgba: [0.55, 0.55, 0.6, 1], aliases: [weights, free weights, dumbbells, dumbbell, barbell, kettlebell, gym equipment, exercise equipment, workout area, gym area, weights area, workout room, workout space, workout station, exercise station, exercise space, exercise room, gym corner, home gym]}
start: [0.8, 3.0, 0.0]
goal: [6.3, 3.0]
