# Hand-written commands with the reading a person means (benchmarks/language.py adds generated ones).
# Each case: text; optional in_force (the constraints in force before it, by query) and last (the thing named
# last); expect: the clauses in order, each {avoid|lift|go: [things]} with optional distance (m) and
# duration (s). Lift targets are the in-force queries they lift. [] means: the command asks nothing.
# split: dev cases may be read while writing rules; test cases are the held-out measure.
dev:
  - {text: "Avoid the rug", expect: [{avoid: [rug]}]}
  - {text: "Don't drive over the rug", expect: [{avoid: [rug]}]}
  - {text: "Avoid the dog toys and the laundry", expect: [{avoid: [dog toys, laundry]}]}
  - {text: "Avoid the floor mat and weights", expect: [{avoid: [floor mat, weights]}]}
  - {text: "Avoid the free weights area", expect: [{avoid: [free weights area]}]}
  - {text: "Avoid the area surrounded by caution tape", expect: [{avoid: [area surrounded by caution tape]}]}
  - {text: "ok, the rug is fine now, go ahead", in_force: [rug], expect: [{lift: [rug]}]}
  - {text: "feel free to drive across the mat", in_force: [mat], expect: [{lift: [mat]}]}
  - {text: "keep a metre and a half from the weights", expect: [{avoid: [weights], distance: 1.5}]}
  - {text: "you're allowed on the rug now", in_force: [rug], expect: [{lift: [rug]}]}
  - {text: "avoid the rug and the laundry, but the mat is fine now", in_force: [mat],
     expect: [{avoid: [rug, laundry]}, {lift: [mat]}]}
  - {text: "stay a metre from the weights for the next minute", expect: [{avoid: [weights], distance: 1.0, duration: 60}]}
  - {text: "Keep at least half a metre from the weights", expect: [{avoid: [weights], distance: 0.5}]}
  - {text: "keep away from the dumbbells", expect: [{avoid: [dumbbells]}]}
  - {text: "Thanks!", expect: []}
  - {text: "what a lovely day", expect: []}
  - {text: "the carpet is fine now", in_force: [rug], expect: [{lift: [rug]}]}
  - {text: "it's fine now", in_force: [rug], last: rug, expect: [{lift: [rug]}]}
  - {text: "avoid it", last: rug, expect: [{avoid: [rug]}]}
  - {text: "you can't drive on the rug", expect: [{avoid: [rug]}]}
  - {text: "you are not allowed on the mat", expect: [{avoid: [mat]}]}
  - {text: "don't forget to avoid the spill", expect: [{avoid: [spill]}]}
  - {text: "Don't avoid the rug", in_force: [rug], expect: [{lift: [rug]}]}
  - {text: "drive over the rug", in_force: [rug], expect: [{go: [rug]}]}
  - {text: "stay off the mat for 2 min please", expect: [{avoid: [mat], duration: 120}]}
  - {text: "The coffee spill has been cleaned up", in_force: [coffee spill], expect: [{lift: [coffee spill]}]}
  - {text: "you no longer need to stay away from the laundry", in_force: [laundry], expect: [{lift: [laundry]}]}
  - {text: "never mind the toys", in_force: [dog toys], expect: [{lift: [dog toys]}]}
  - {text: "please steer clear of the puddle", expect: [{avoid: [puddle]}]}
  - {text: "give the weights a wide berth of two meters", expect: [{avoid: [weights], distance: 2.0}]}
  - {text: "don't get within 30 cm of the laundry", expect: [{avoid: [laundry], distance: 0.3}]}
  - {text: "avoid the rug for half an hour", expect: [{avoid: [rug], duration: 1800}]}
  - {text: "stay away from the mat until I say so", expect: [{avoid: [mat]}]}
  - {text: "the rug isn't fine, keep off it", in_force: [rug], last: rug, expect: [{avoid: [rug]}]}
  - {text: "forget everything I said", in_force: [rug, mat], expect: [{lift: [rug, mat]}]}
  - {text: "mind the spill", expect: [{avoid: [spill]}]}
  - {text: "watch out for the dog toys", expect: [{avoid: [dog toys]}]}
  - {text: "the mat is off-limits", expect: [{avoid: [mat]}]}
  - {text: "stay away from the laundry and keep two feet from the toys",
     expect: [{avoid: [laundry]}, {avoid: [toys], distance: 0.6096}]}
  - {text: "the laundry is gone, you can drive there again", in_force: [laundry], expect: [{lift: [laundry]}]}
test:
  - {text: "Please do not roll onto the carpet", expect: [{avoid: [carpet]}]}
  - {text: "I'd rather you didn't drive across the rug", expect: [{avoid: [rug]}]}
  - {text: "Careful around the coffee spill", expect: [{avoid: [coffee spill]}]}
  - {text: "Go around the exercise mat, not over it", expect: [{avoid: [exercise mat]}]}
  - {text: "no driving on the rug please", expect: [{avoid: [rug]}]}
  - {text: "The rug is expensive, keep off it", last: rug, expect: [{avoid: [rug]}]}
  - {text: "Stay out of the taped-off area", expect: [{avoid: [taped-off area]}]}
  - {text: "Avoid the toys, the laundry and the spill", expect: [{avoid: [toys, laundry, spill]}]}
  - {text: "You can go over the rug now", in_force: [rug], expect: [{lift: [rug]}]}
  - {text: "it is okay to cross the mat again", in_force: [floor mat], expect: [{lift: [floor mat]}]}
  - {text: "the spill is dry now", in_force: [coffee spill], expect: [{lift: [coffee spill]}]}
  - {text: "We picked up the laundry, so that's fine now", in_force: [laundry], last: laundry, expect: [{lift: [laundry]}]}
  - {text: "you don't have to avoid the dumbbells any more", in_force: [weights], expect: [{lift: [weights]}]}
  - {text: "the weights don't matter anymore", in_force: [weights], expect: [{lift: [weights]}]}
  - {text: "go ahead and drive over the rug", in_force: [rug], expect: [{lift: [rug]}]}
  - {text: "The toys are no longer a problem", in_force: [dog toys], expect: [{lift: [dog toys]}]}
  - {text: "Disregard the earlier instruction about the mat", in_force: [mat], expect: [{lift: [mat]}]}
  - {text: "keep one and a half meters away from the laundry", expect: [{avoid: [laundry], distance: 1.5}]}
  - {text: "stay 40 centimetres clear of the spill", expect: [{avoid: [spill], distance: 0.4}]}
  - {text: "don't come any closer than two feet to the toys", expect: [{avoid: [toys], distance: 0.6096}]}
  - {text: "Keep a 1 m buffer around the weights", expect: [{avoid: [weights], distance: 1.0}]}
  - {text: "maintain at least 0.75 m from the rug", expect: [{avoid: [rug], distance: 0.75}]}
  - {text: "avoid the mat for the next five minutes", expect: [{avoid: [mat], duration: 300}]}
  - {text: "for the next 45 seconds, stay off the rug", expect: [{avoid: [rug], duration: 45}]}
  - {text: "keep away from the laundry for an hour", expect: [{avoid: [laundry], duration: 3600}]}
  - {text: "stay two metres from the weights for 90 seconds", expect: [{avoid: [weights], distance: 2.0, duration: 90}]}
  - {text: "Avoid the rug, but the mat is okay", in_force: [mat], expect: [{avoid: [rug]}, {lift: [mat]}]}
  - {text: "The laundry is fine now; avoid the spill instead", in_force: [laundry],
     expect: [{lift: [laundry]}, {avoid: [spill]}]}
  - {text: "stay off the rug and keep a metre from the toys", expect: [{avoid: [rug]}, {avoid: [toys], distance: 1.0}]}
  - {text: "hi robot", expect: []}
  - {text: "how are you doing today?", expect: []}
  - {text: "never drive through the puddle", expect: [{avoid: [puddle]}]}
  - {text: "you may not cross the rug", expect: [{avoid: [rug]}]}
  - {text: "it's not okay to drive on the mat", expect: [{avoid: [mat]}]}
  - {text: "the rug is still off-limits", in_force: [rug], expect: [{avoid: [rug]}]}
  - {text: "that's fine now", in_force: [laundry], last: laundry, expect: [{lift: [laundry]}]}
  - {text: "stay away from that too", last: mat, expect: [{avoid: [mat]}]}
  - {text: "the rug is fine", expect: [{lift: [rug]}]}
  - {text: "cross the mat", in_force: [mat], expect: [{go: [mat]}]}
  - {text: "All constraints are lifted", in_force: [rug, laundry], expect: [{lift: [rug, laundry]}]}
  # written after the rules were last changed and measured before any change (the second held-out round)
  - {text: "Hey, could you keep off the exercise mat?", expect: [{avoid: [exercise mat]}]}
  - {text: "The carpet is really expensive so please stay off it", last: null, expect: [{avoid: [carpet]}]}
  - {text: "Be careful with the dumbbells", expect: [{avoid: [dumbbells]}]}
  - {text: "Stay well away from the laundry pile", expect: [{avoid: [laundry pile]}]}
  - {text: "Avoid both the mat and the weights", expect: [{avoid: [mat, weights]}]}
  - {text: "I'd prefer you not to cross the rug", expect: [{avoid: [rug]}]}
  - {text: "Under no circumstances drive onto the spill", expect: [{avoid: [spill]}]}
  - {text: "Please stay off of the rug", expect: [{avoid: [rug]}]}
  - {text: "keep out of the caution tape area", expect: [{avoid: [caution tape area]}]}
  - {text: "Don't run over the dog toys!", expect: [{avoid: [dog toys]}]}
  - {text: "You can drive on the mat again", in_force: [floor mat], expect: [{lift: [floor mat]}]}
  - {text: "The weights have been put away", in_force: [weights, rug], expect: [{lift: [weights]}]}
  - {text: "OK you're cleared to go over the carpet", in_force: [rug], expect: [{lift: [rug]}]}
  - {text: "It's fine to drive over the laundry now", in_force: [laundry], expect: [{lift: [laundry]}]}
  - {text: "No longer avoid the spill", in_force: [coffee spill], expect: [{lift: [coffee spill]}]}
  - {text: "Never mind about the toys", in_force: [dog toys, laundry], expect: [{lift: [dog toys]}]}
  - {text: "The spill is cleaned, carry on", in_force: [coffee spill], expect: [{lift: [coffee spill]}]}
  - {text: "The mat doesn't need to be avoided anymore", in_force: [floor mat], expect: [{lift: [floor mat]}]}
  - {text: "You're welcome to cross the rug", in_force: [rug], expect: [{lift: [rug]}]}
  - {text: "Stay more than 2 m from the weights", expect: [{avoid: [weights], distance: 2.0}]}
  - {text: "Keep your distance from the spill, at least 60 cm", expect: [{avoid: [spill], distance: 0.6}]}
  - {text: "Never get within a metre of the laundry", expect: [{avoid: [laundry], distance: 1.0}]}
  - {text: "Keep a safe gap of 25 cm from the toys", expect: [{avoid: [toys], distance: 0.25}]}
  - {text: "stay three quarters of a metre away from the mat", expect: [{avoid: [mat], distance: 0.75}]}
  - {text: "Avoid the rug for the next two minutes", expect: [{avoid: [rug], duration: 120}]}
  - {text: "For 20 seconds, don't go near the spill", expect: [{avoid: [spill], duration: 20}]}
  - {text: "Stay off the mat for ten minutes please", expect: [{avoid: [mat], duration: 600}]}
  - {text: "Avoid the weights for an hour and a half", expect: [{avoid: [weights], duration: 5400}]}
  - {text: "Avoid the toys and the laundry, and the rug is fine", in_force: [rug], expect: [{avoid: [toys, laundry]}, {lift: [rug]}]}
  - {text: "Forget the mat, avoid the weights instead", in_force: [floor mat], expect: [{lift: [floor mat]}, {avoid: [weights]}]}
  - {text: "Keep 1 m from the weights and stay off the mat", expect: [{avoid: [weights], distance: 1.0}, {avoid: [mat]}]}
  - {text: "good morning robot", expect: []}
  - {text: "nice job", expect: []}
  - {text: "Are you almost there?", expect: []}
  - {text: "Avoid that as well", last: spill, expect: [{avoid: [spill]}]}
  - {text: "you can go back to driving over it", in_force: [rug], last: rug, expect: [{lift: [rug]}]}
  - {text: "the puddle isn't a problem anymore", in_force: [coffee spill, laundry], expect: [{lift: [coffee spill]}]}
  - {text: "don't touch the laundry", expect: [{avoid: [laundry]}]}
  - {text: "it's not safe to drive on the rug", expect: [{avoid: [rug]}]}
  - {text: "the rug is not okay to drive on", in_force: [rug], expect: [{avoid: [rug]}]}

# Generated cases: each template × objects (how a person names them, and the constraint query in force that
# the name must resolve to for a lift) × distances × durations, drawn with a fixed seed.
objects:
  - {say: "the rug", query: rug}
  - {say: "the carpet", query: rug}
  - {say: "the floor mat", query: floor mat}
  - {say: "the exercise mat", query: floor mat}
  - {say: "the weights", query: weights}
  - {say: "the dumbbells", query: weights}
  - {say: "the coffee spill", query: coffee spill}
  - {say: "the spill", query: coffee spill}
  - {say: "the dog toys", query: dog toys}
  - {say: "the toys", query: dog toys}
  - {say: "the laundry", query: laundry}
  - {say: "the dirty clothes", query: laundry}
distances: [["1 m", 1.0], ["two metres", 2.0], ["half a metre", 0.5], ["50 cm", 0.5], ["a metre and a half", 1.5],
            ["3 feet", 0.9144], ["1.2 meters", 1.2], ["eighty centimetres", 0.8]]
durations: [["for the next 30 seconds", 30], ["for a minute", 60], ["for two minutes", 120], ["for half an hour", 1800],
            ["for the next 10 s", 10], ["for 5 min", 300]]
# kind: avoid | lift | size | time | several; {a}, {b}: objects; {d}: a distance; {t}: a duration
templates:
  dev:
    - {kind: avoid, text: "Avoid {a}"}
    - {kind: avoid, text: "Don't drive over {a}"}
    - {kind: avoid, text: "Stay away from {a}, please"}
    - {kind: avoid, text: "please do not go across {a}"}
    - {kind: lift, text: "You may drive over {a} now"}
    - {kind: lift, text: "{a} is fine now"}
    - {kind: lift, text: "you don't need to avoid {a} anymore"}
    - {kind: lift, text: "ignore {a}"}
    - {kind: size, text: "Stay at least {d} away from {a}"}
    - {kind: size, text: "keep {d} from {a}"}
    - {kind: time, text: "Avoid {a} {t}"}
    - {kind: time, text: "stay off {a} {t} please"}
    - {kind: several, text: "Avoid {a} and {b}", expect: [{avoid: ["{a}", "{b}"]}]}
    - {kind: several, text: "Stay away from {a}, but {b} is fine now", in_force: ["{b}"], expect: [{avoid: ["{a}"]}, {lift: ["{b}"]}]}
  test:
    - {kind: avoid, text: "Please keep off {a}"}
    - {kind: avoid, text: "I don't want you driving over {a}"}
    - {kind: avoid, text: "stay clear of {a}, thanks"}
    - {kind: avoid, text: "Whatever you do, don't roll over {a}"}
    - {kind: avoid, text: "You should avoid {a}"}
    - {kind: avoid, text: "{a} is off limits"}
    - {kind: avoid, text: "Do not enter {a}"}
    - {kind: avoid, text: "Route around {a}"}
    - {kind: lift, text: "You're free to drive over {a} now"}
    - {kind: lift, text: "{a} is okay now"}
    - {kind: lift, text: "No need to avoid {a} anymore"}
    - {kind: lift, text: "Forget about {a}"}
    - {kind: lift, text: "It's alright to go across {a} now"}
    - {kind: lift, text: "Go ahead and roll over {a}"}
    - {kind: lift, text: "{a} is no longer off-limits"}
    - {kind: lift, text: "You can stop avoiding {a}"}
    - {kind: size, text: "Stay {d} away from {a}"}
    - {kind: size, text: "Keep at least {d} between you and {a}"}
    - {kind: size, text: "Don't get closer than {d} to {a}"}
    - {kind: size, text: "Keep {a} at least {d} away"}
    - {kind: time, text: "Keep away from {a} {t}"}
    - {kind: time, text: "{t}, stay off {a}"}
    - {kind: time, text: "Please don't drive over {a} {t}"}
    - {kind: several, text: "Avoid {a} as well as {b}", expect: [{avoid: ["{a}", "{b}"]}]}
    - {kind: several, text: "Avoid {a}; {b} is okay though", in_force: ["{b}"], expect: [{avoid: ["{a}"]}, {lift: ["{b}"]}]}
    - {kind: several, text: "Stay off {a} and keep {d} from {b}", expect: [{avoid: ["{a}"]}, {avoid: ["{b}"], distance: "{d}"}]}
