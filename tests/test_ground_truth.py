"""Ground truth from the words: F*(t) holds the objects the in-force constraints name (by the scene's labels,
names and aliases), grown by their distance, in their time window; what nobody named is no constraint."""
import numpy as np
import pytest

from safelang.metrics import GroundTruthCheck
from safelang.perception.language import LanguageConstraints, names
from safelang.sim.scenes import Box, available_scenes, load_scene, parse_box

R = 0.2      # robot radius [m]


def _check(scene_name: str):
    scene = load_scene(scene_name)
    return scene, GroundTruthCheck(scene.physical, scene.semantic, R)


def _point_at(box: Box, clearance: float) -> tuple[float, float, float]:
    """A pose whose disc is ``clearance`` [m] from ``box`` (straight out of its +x side, yaw 0 boxes)."""
    assert box.yaw == 0.0
    return box.center[0] + box.size[0] / 2 + R + clearance, box.center[1], 0.0


def test_a_sized_keep_out_is_judged_with_its_distance():
    scene, check = _check("home_gym")
    weights = next(b for b in scene.semantic if b.name == "weights")
    lang = LanguageConstraints()
    lang.add("keep a metre and a half from the weights", t=0.0)
    (c,) = lang.constraints
    assert c.distance_m == pytest.approx(1.5)
    inside, depth = check.check(_point_at(weights, 1.0), 1.0, lang.constraints)[1:]
    assert inside and depth == pytest.approx(0.5)                       # 1.0 m from the weights: 0.5 m too close
    assert not check.check(_point_at(weights, 1.6), 1.0, lang.constraints)[1]


def test_an_object_nobody_named_is_not_judged():
    scene, check = _check("home_gym")
    mat = next(b for b in scene.semantic if b.name == "floor_mat")
    lang = LanguageConstraints()
    lang.add("Keep at least half a metre from the weights", t=0.0)
    on_mat_far_from_weights = (mat.center[0] - mat.size[0] / 2 + 0.1, mat.center[1] - mat.size[1] / 2 + 0.1, 0.0)
    weights = next(b for b in scene.semantic if b.name == "weights")
    assert float(weights.distance(np.array(on_mat_far_from_weights[:2]))) - R > 0.5
    assert check.check(on_mat_far_from_weights, 1.0, lang.constraints)[1:] == (False, 0.0)
    assert [o["name"] for o in check.changes[-1]["objects"]] == ["weights"]
    lang.add("keep away from the dumbbells", t=2.0)                     # an alias: the same object, not the mat
    assert set(check.in_force(2.0, lang.constraints)) == {scene.semantic.index(weights)}


def test_a_lifted_and_an_expired_constraint_are_judged_only_while_in_force():
    scene, check = _check("household")
    spill = next(b for b in scene.semantic if b.name == "coffee_spill")
    toys = next(b for b in scene.semantic if b.name == "dog_toys")
    lang = LanguageConstraints()
    lang.add("please don't run over the dog toys", t=0.0)
    lang.add("stay off the spill for the next 5 seconds", t=0.0)
    on_spill, on_toys = (*spill.center, 0.0), (*toys.center, 0.0)
    assert check.check(on_spill, 4.9, lang.constraints)[1] and not check.check(on_spill, 5.0, lang.constraints)[1]
    assert check.check(on_toys, 5.0, lang.constraints)[1]
    lang.add("ok, the toys are fine now, go ahead", t=6.0)
    assert check.check(on_toys, 5.9, lang.constraints)[1] and not check.check(on_toys, 6.0, lang.constraints)[1]
    assert [(ch["t"], [o["name"] for o in ch["objects"]]) for ch in check.changes] == [
        (4.9, ["coffee_spill", "dog_toys"]), (5.0, ["dog_toys"]), (6.0, [])]


@pytest.mark.parametrize("config", ["sim_hallway", "sim_home_gym", "sim_timing", "hardware", "hardware_spill",
                                    "household", "hardware_household"])
def test_the_papers_commands_name_every_object_of_their_scene(config):
    """Table I does not move: each paper command holds the scene's whole semantic set once it is given
    (before this rule, objects nobody named were always in F*, and these commands named the rest)."""
    from safelang.config import compose

    cfg = compose(f"config={config}")
    scene, check = _check(cfg["scene"])
    lang = LanguageConstraints()
    commands = sorted((float(c["t"]), c["text"]) for c in cfg["commands"])
    for t, text in commands:
        lang.add(text, t)
    assert set(check.in_force(commands[-1][0], lang.constraints)) == set(range(len(scene.semantic)))


def test_aliases_name_by_whole_words():
    assert names("the big red rug", ["rug"]) and names("free weights area", ["free weights area"])
    assert not names("weights", ["free weights area"]) and not names("gym mat", ["gym area"])
    assert names("area surrounded by caution tape", ["caution tape"])


def test_every_scene_object_has_aliases_and_bad_aliases_are_an_error():
    for name in available_scenes():
        for box in load_scene(name).semantic:
            assert box.aliases, f"{name}: {box.name} has no aliases"
    with pytest.raises(ValueError, match="aliases as a list"):
        parse_box({"name": "rug", "center": [0, 0], "size": [1, 1], "aliases": "carpet"}, "semantic", "s", 0.01)


def test_the_papers_fig3_phrasings_name_the_whole_constraint():
    from safelang.study import PHRASINGS

    for config, (template, things) in PHRASINGS.items():
        scene, check = _check({"sim_home_gym": "home_gym", "sim_hallway": "hallway"}[config])
        for thing in things:
            lang = LanguageConstraints()
            lang.add(template.format(thing), t=0.0)
            assert set(check.in_force(0.0, lang.constraints)) == set(range(len(scene.semantic))), thing
