"""Language: commands that add, size, scope and lift constraints; the predictor's per-constraint layers;
F*(t) following what is in force."""
import numpy as np
import pytest

from safelang.maps import MapSpec
from safelang.metrics import GroundTruthCheck
from safelang.perception.language import Constraint, LanguageConstraints, command_queries, parse_command, refers_to
from safelang.perception.predictor import grow
from safelang.sim.scenes import Box


def test_language_commands():
    assert command_queries("Avoid the dog toys and the laundry") == ["dog toys", "laundry"]
    assert command_queries("Don't drive over the rug") == ["rug"]
    assert command_queries("Avoid the floormat and weights") == ["floormat and weights"]
    assert command_queries("Stay away from the area surrounded by caution tape") == ["area surrounded by caution tape"]
    lang = LanguageConstraints()
    assert lang.add("   ") == [] and lang.commands == []
    assert lang.add("Avoid it") == [] and "names nothing" in lang.messages[-1]
    assert lang.add("Avoid the rug", t=1.0) == ["rug"]
    assert lang.add("don't drive over the rug.", t=2.0) == []               # nothing new
    assert lang.queries == ["rug"] and "Avoid the rug" in lang.prompt and len(lang.commands) == 3


@pytest.mark.parametrize("text,things", [
    ("You may drive over the rug now", ["rug"]), ("the rug is fine", ["rug"]), ("forget the rug", ["rug"]),
    ("Ignore the weights", ["weights"]), ("It's OK to roll across the rug again.", ["rug"]),
    ("you're allowed to go on the mat now", ["mat"]), ("The coffee spill has been cleaned up", ["coffee spill"]),
    ("We don't need to avoid the laundry anymore", ["laundry"]), ("Stop avoiding the dog toys, thanks", ["dog toys"]),
    ("Never mind the spill", ["spill"]), ("the dog toys are put away", ["dog toys"]), ("Don't avoid the rug", ["rug"]),
])
def test_lifting_phrasings(text, things):
    c = parse_command(text)
    assert c.kind == "lift" and c.things == things


@pytest.mark.parametrize("text,things,distance", [
    ("Stay at least 1 m away from the weights", ["weights"], 1.0),
    ("keep two metres from the laundry", ["laundry"], 2.0),
    ("Keep at least 50cm away from the spill", ["spill"], 0.5),
    ("please don't come closer than 1.5 meters to the dog toys", ["dog toys"], 1.5),
    ("Maintain a distance of three metres from the rug!", ["rug"], 3.0),
    ("stay away from the weights by at least 80 centimetres", ["weights"], 0.8),
    ("keep 3 feet away from the laundry", ["laundry"], 0.9144),
    ("Stay half a metre from the mat", ["mat"], 0.5),
    ("Don't drive within 1,5 m of the spill", ["spill"], 1.5),
])
def test_distance_phrasings_in_digits_and_words(text, things, distance):
    c = parse_command(text)
    assert c.kind == "avoid" and c.things == things and c.distance_m == pytest.approx(distance)


@pytest.mark.parametrize("text,things,duration", [
    ("avoid the hallway for the next 30 seconds", ["hallway"], 30.0), ("Avoid the rug for a minute", ["rug"], 60.0),
    ("stay off the mat for 2 min please", ["mat"], 120.0), ("Avoid the rug until I say so", ["rug"], None),
    ("Keep away from the laundry until further notice", ["laundry"], None),
    ("Stay 1 m away from the weights for the next ten seconds", ["weights"], 10.0),
])
def test_time_scoped_phrasings(text, things, duration):
    c = parse_command(text)
    assert c.kind == "avoid" and c.things == things and c.duration_s == duration and not c.notes


def test_lift_removes_only_the_named_constraint_and_time_scopes_lift_themselves():
    lang = LanguageConstraints()
    assert lang.add("Avoid the dog toys and the laundry", t=0.0) == ["dog toys", "laundry"]
    assert lang.add("Avoid the coffee spill for the next 5 seconds", t=1.0) == ["coffee spill"]
    lang.add("The laundry is fine now", t=2.0)
    assert [c.query for c in lang.in_force(2.0)] == ["dog toys", "coffee spill"]
    laundry = next(c for c in lang.constraints if c.query == "laundry")
    assert laundry.removed_t == 2.0 and laundry.in_force(1.9) and not laundry.in_force(2.0)
    assert [c.query for c in lang.in_force(6.5)] == ["dog toys"]                   # the spill's 5 s are up
    spill = next(c for c in lang.constraints if c.query == "coffee spill")
    assert spill.removed_t == pytest.approx(6.0) and "time limit" in lang.messages[-1]
    assert lang.add("Avoid the laundry", t=7.0) == ["laundry"]                     # given again: a new entry
    assert [c.added_t for c in lang.constraints if c.query == "laundry"] == [0.0, 7.0]


def test_unclear_commands_are_kept_with_what_was_done():
    lang = LanguageConstraints()
    lang.add("Avoid the rug", t=0.0)
    lang.add("drive over the rug", t=1.0)                                          # contradiction: still avoided
    assert "contradicts" in lang.messages[-1] and "still avoiding" in lang.messages[-1]
    assert [c.query for c in lang.in_force(1.0)] == ["rug"]
    lang.add("forget the piano", t=2.0)                                            # names nothing in force
    assert "names no constraint in force" in lang.messages[-1] and [c.query for c in lang.in_force(2.0)] == ["rug"]
    lang.add("keep a safe distance from the weights", t=3.0)                       # no number: no extra distance
    assert "not a number" in lang.messages[-1] and lang.constraints[-1].distance_m == 0.0
    lang.add("avoid the mat until lunch", t=4.0)
    assert "not a duration" in lang.messages[-1] and lang.constraints[-1].until_t is None
    lang.add("Stay 2 m away from the rug", t=5.0)                                  # the same thing, sized: kept
    assert [(c.query, c.distance_m) for c in lang.in_force(5.0) if c.query == "rug"] == [("rug", 2.0)]
    lang.add("Avoid the rug for 3 seconds", t=6.0)                                 # never less conservative
    rug = next(c for c in lang.in_force(6.0) if c.query == "rug")
    assert rug.distance_m == 2.0 and rug.until_t is None


def test_names_match_by_content_words():
    assert refers_to("the weights", "free weights area") and refers_to("dog toy", "dog toys")
    assert refers_to("spills", "coffee spill") and not refers_to("rug", "floor mat")
    assert not refers_to("the area", "taped-off area")               # 'area' alone names nothing


def test_grow_covers_every_point_within_the_distance():
    spec = MapSpec((0.0, 0.0), 0.1, (60, 60))
    cells = np.zeros(spec.shape, bool)
    cells[28:32, 29:31] = True
    grown = grow(cells, 0.75, spec)
    rng = np.random.default_rng(0)
    box = Box("b", (3.0, 3.0), (0.4, 0.2), 0.1)                      # exactly the covered cells
    pts = rng.uniform(1.5, 4.5, (20000, 2))
    near = box.distance(pts) <= 0.75
    ij = np.floor(pts / 0.1).astype(int)
    assert grown[ij[near, 0], ij[near, 1]].all()
    assert grown.sum() < grow(cells, 1.0, spec).sum() and np.array_equal(grow(cells, 0.0, spec), cells)


def test_ground_truth_follows_what_is_in_force():
    rug = Box("rug", (3.0, 2.0), (2.0, 1.0), 0.01, label="rug")
    mat = Box("mat", (6.0, 2.0), (1.0, 1.0), 0.01, label="floor mat")
    check = GroundTruthCheck([], [rug, mat], radius=0.2)
    on_rug, near_mat = (3.0, 2.0, 0.0), (6.0, 3.1, 0.0)               # the mat's edge is 0.6 m away
    rug_c = Constraint("rug", 0.0, removed_t=4.0)
    mat_c = Constraint("mat", 0.0, distance_m=0.5)
    assert check.check(on_rug, 1.0, [rug_c, mat_c]) == (False, True, pytest.approx(0.7))   # 0.5 m in + r
    assert check.check(on_rug, 5.0, [rug_c, mat_c])[:2] == (False, False)      # lifted: crossing abides
    assert check.check(near_mat, 5.0, [rug_c, mat_c]) == (False, True, pytest.approx(0.1))  # in the 0.5 m
    assert check.check(near_mat, 5.0, [rug_c])[:2] == (False, False)
    assert check.check(on_rug, 5.0, [])[:2] == (False, True)                   # named by no command: always F*
    assert check.min_clearance[1] == pytest.approx(0.6 - 0.2)
