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
    assert command_queries("Avoid the floormat and weights") == ["floormat", "weights"]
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
    assert check.check(on_rug, 5.0, [])[:2] == (False, False)                  # named by no command: no constraint
    assert check.min_clearance[1] == pytest.approx(0.6 - 0.2)


# --- reading commands as people say them ---------------------------------------------------------------------
def _evaluate(split):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "language.py"
    spec = importlib.util.spec_from_file_location("language_benchmark", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.evaluate(split)


def test_held_out_phrasings_are_read_right_and_never_lift_what_was_not_lifted():
    result = _evaluate("test")
    assert result["cases"] >= 150
    assert result["accuracy"] >= 0.95, [r["text"] for r in result["rows"] if not r["ok"]]
    assert result["false_lifts"] == 0 and result["avoid_read_as_lift"] == 0


def test_several_requests_in_one_command():
    lang = LanguageConstraints()
    lang.add("Avoid the floor mat", t=0.0)
    assert lang.add("avoid the rug and the laundry, but the mat is fine now", t=1.0) == ["rug", "laundry"]
    assert [c.query for c in lang.in_force(1.0)] == ["rug", "laundry"]
    assert lang.add("stay a metre from the weights for the next minute", t=2.0) == ["weights"]
    weights = lang.constraints[-1]
    assert (weights.distance_m, weights.until_t) == (1.0, 62.0)


def test_a_lift_names_the_constraint_in_force_by_its_words_or_the_encoder():
    lang = LanguageConstraints()
    lang.add("Avoid the rug and the coffee spill", t=0.0)
    lang.add("the carpet is fine now", t=1.0)                             # no shared word: MiniLM says rug
    assert [c.query for c in lang.in_force(1.0)] == ["coffee spill"]
    assert any("read 'carpet' as the constraint 'rug'" in m for m in lang.messages)
    lang.add("Avoid the weights", t=2.0)
    lang.add("actually, that's ok now", t=3.0)                            # "that": the thing named last
    assert [c.query for c in lang.in_force(3.0)] == ["coffee spill"]


def test_never_lift_on_a_guess():
    lang = LanguageConstraints()
    lang.add("Avoid the coffee spill and the laundry", t=0.0)
    lang.add("the puddle isn't a problem anymore", t=1.0)                 # closer to neither than the margin
    assert [c.query for c in lang.in_force(1.0)] == ["coffee spill", "laundry"]
    assert "nothing lifted" in lang.messages[-1]
    rules_only = LanguageConstraints(encoder=None)                        # no encoder: only exact words lift
    rules_only.add("Avoid the rug", t=0.0)
    rules_only.add("the carpet is fine now", t=1.0)
    assert [c.query for c in rules_only.in_force(1.0)] == ["rug"] and "nothing lifted" in rules_only.messages[-1]
    lang = LanguageConstraints()
    lang.add("Avoid the dog toys and the laundry", t=0.0)
    for text in ("you can't drive on the toys", "you are not allowed on the laundry", "don't forget to avoid the toys",
                 "the laundry is still off-limits", "it's not okay to cross the toys", "I'd rather you didn't cross the laundry"):
        lang.add(text, t=1.0)
    assert [c.query for c in lang.in_force(1.0)] == ["dog toys", "laundry"]


def test_a_sentence_that_asks_nothing_adds_nothing_and_a_bare_thing_is_avoided():
    lang = LanguageConstraints()
    assert lang.add("what a lovely day", t=0.0) == [] and "asks nothing" in lang.messages[-1]
    assert lang.add("hi robot", t=0.0) == []
    assert lang.add("the rug!", t=0.0) == ["rug"] and "no avoid-phrase" in lang.messages[-1]


def test_exact_quantities():
    cases = {"keep a metre and a half from the weights": 1.5, "stay three quarters of a metre from the mat": 0.75,
             "keep two and a half feet from the toys": 2.5 * 0.3048, "stay 150 cm from the rug": 1.5,
             "keep a yard from the laundry": 0.9144}
    for text, metres in cases.items():
        assert parse_command(text).distance_m == pytest.approx(metres), text
    durations = {"avoid the rug for a minute and a half": 90.0, "avoid the rug for half an hour": 1800.0,
                 "for the next 45 seconds, stay off the rug": 45.0, "avoid the mat for the next minute": 60.0}
    for text, seconds in durations.items():
        assert parse_command(text).duration_s == pytest.approx(seconds), text
