"""Constraint inference: language, projection, detectors (tiny OWLv2, semantic grounding), mapping, predictor."""
import math

import numpy as np
import pytest
import torch

from models.detectors.base import Detections
from models.hub import ModelUnavailableError
from safelang.maps import MapSpec, area_ratio, iou
from safelang.perception.mapping import FloorPlan, OccupancyMapper
from safelang.perception.predictor import ConstraintPredictor
from safelang.perception.projection import backproject, box_mask, ground_cells
from solvers.grid import signed_distance

SPEC = MapSpec((0.0, 0.0), 0.1, (40, 40))       # 4 × 4 m


def down_camera(x=2.0, y=2.0, height=1.0, f=100.0, size=(120, 160)):
    """A camera ``height`` m above (x, y) looking straight down; image rows run along -y, columns along +x."""
    h, w = size
    K = np.array([[f, 0, w / 2 - 0.5], [0, f, h / 2 - 0.5], [0, 0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])      # x right, y down (= -y world), z down
    T[:3, 3] = (x, y, height)
    return K, T, np.full(size, height, dtype=np.float32)


def test_projection_recovers_a_floor_patch():
    K, T, depth = down_camera()
    # the pixels that see the floor square [1.8, 2.3] × [1.9, 2.2]
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    wx = 2.0 + (u - K[0, 2]) / K[0, 0]
    wy = 2.0 - (v - K[1, 2]) / K[1, 1]
    patch = (wx >= 1.8) & (wx < 2.3) & (wy >= 1.9) & (wy < 2.2)
    points = backproject(depth, K, T, patch)
    np.testing.assert_allclose(points[:, 2].numpy(), 0.0, atol=1e-5)
    cells = ground_cells(points, SPEC)
    expected = np.zeros(SPEC.shape, bool)
    expected[18:23, 19:22] = True
    assert np.array_equal(cells, expected)


def test_points_beyond_tau_dist_and_invalid_depth_are_dropped():
    K, T, depth = down_camera()
    depth[:, :40] = np.nan
    depth[:, 40:60] = 0.0
    depth[:5] = np.inf
    points = backproject(depth, K, T)
    assert len(points) == (depth.shape[0] - 5) * (depth.shape[1] - 60)
    assert torch.isfinite(points).all()
    assert not ((points[:, :2] - torch.tensor([2.0, 2.0])).norm(dim=-1) < 1e-6).all()
    near = ground_cells(points, SPEC, robot_xy=(2.0, 2.0), max_distance=0.3)
    centres = SPEC.cell_centers()
    assert near.any() and (np.hypot(*(centres[near] - 2.0).T) <= 0.3 + 0.071).all()
    # no cell at the world origin or under the camera from invalid pixels: only where depth was valid
    everything = ground_cells(points, SPEC)
    assert not everything[0, 0]
    assert not everything[:14].any()             # columns that had NaN / 0 depth see x < 1.4 m


def test_box_mask_is_inclusive_and_clamped():
    m = box_mask(torch.tensor([2.0, 1.0, 4.0, 3.0]), 5, 6)
    assert m.sum() == 9 and m[1, 2] and m[3, 4] and not m[0, 2]
    assert box_mask(torch.tensor([-5.0, -5.0, 100.0, 100.0]), 5, 6).all()


@pytest.fixture(scope="module")
def tiny_owlv2(tmp_path_factory):
    from tiny_models import build_tiny_owlv2

    return build_tiny_owlv2(tmp_path_factory.mktemp("owlv2"))


def test_tiny_owlv2_loads_from_a_folder_and_detects(tiny_owlv2):
    from models.detectors.owlv2 import OWLv2Detector

    det = OWLv2Detector(tiny_owlv2, score_threshold=0.0)
    rgb = np.random.default_rng(0).integers(0, 255, (120, 200, 3), dtype=np.uint8)
    out = det.detect(rgb, ["rug", "caution tape"])
    assert len(out) > 0 and out.boxes.shape == (len(out), 4)
    assert (out.boxes[:, 0] <= out.boxes[:, 2]).all() and (out.boxes[:, 1] <= out.boxes[:, 3]).all()
    assert (out.boxes >= 0).all() and (out.boxes[:, 0::2] <= 199).all() and (out.boxes[:, 1::2] <= 119).all()
    assert ((out.scores >= 0) & (out.scores <= 1)).all()
    assert set(out.query_index.tolist()) <= {0, 1} and out.labels[0] in ("rug", "caution tape")
    assert len(det.detect(rgb, [])) == 0
    with pytest.raises(ValueError, match="uint8"):
        det.detect(rgb.astype(np.float32), ["rug"])


def test_unavailable_hub_model_fails_fast_with_instructions(monkeypatch):
    from models.detectors.owlv2 import OWLv2Detector

    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    with pytest.raises(ModelUnavailableError, match="save_pretrained"):
        OWLv2Detector("google/owlv2-not-a-cached-model")
    with pytest.raises(ModelUnavailableError, match="config.json"):
        OWLv2Detector(".")


@pytest.fixture(scope="module")
def semantic_detector():
    from models.detectors.semantic import SemanticDetector

    return SemanticDetector()


def scene_objects():
    from safelang.sim import available_scenes, load_scene

    objects = {}
    for name in available_scenes():
        for box in load_scene(name).objects:
            objects.setdefault(box.label, box.description)
    return list(objects.items())


@pytest.mark.parametrize("query,expected", [("expensive rug", {"rug"}), ("floormat and weights", {"floor mat", "weights"}),
                                            ("area surrounded by caution tape", {"caution tape", "taped-off area"}),
                                            ("dog toys", {"dog toys"}), ("laundry", {"laundry"}),
                                            ("coffee spill", {"coffee spill"})])
def test_grounding_ranks_the_intended_objects_first(semantic_detector, query, expected):
    objects = scene_objects()
    scores = semantic_detector.scores([query], objects)[0]
    ranked = [objects[i][0] for i in scores.argsort(descending=True).tolist()]
    assert set(ranked[:len(expected)]) == expected, ranked[:4]
    if query == "area surrounded by caution tape":
        assert ranked.index("caution tape") < len(expected)


def drive_hallway(region, semantic_detector, subcells=1, imperfections=None):
    from safelang.sim import SimEnv

    extra = {} if imperfections is None else {"imperfections": imperfections}
    with SimEnv("hallway", **extra) as env:
        truth = env.ground_truth(0.1)
        predictor = ConstraintPredictor(semantic_detector, truth.spec, FloorPlan(truth.physical, truth.spec),
                                        region=region, tau_dist=3.0, subcells=subcells)
        predictor.command("Don't drive over the rug")
        objects = [("floor", "")] + [(b.label, b.description) for b in env.scene.objects]
        obs = env.reset(0)
        for k in range(50):                       # along the hallway's lower side, past the rug
            obs = env.step((0.5, 0.25 * math.sin(k / 6.0)))
            update = predictor.observe(obs, segmentation=obs.segmentation, objects=objects)
    return update, truth


def test_hallway_rug_is_inferred_by_driving_past_it(semantic_detector):
    mask_update, truth = drive_hallway("mask", semantic_detector)
    box_update, _ = drive_hallway("box", semantic_detector)
    assert iou(mask_update.semantic, truth.semantic) >= 0.5
    assert area_ratio(box_update.semantic, truth.semantic) >= area_ratio(mask_update.semantic, truth.semantic)
    assert np.array_equal(mask_update.failure, mask_update.semantic | truth.physical)
    assert mask_update.detections is not None and "rug" in mask_update.detections.labels


def test_sub_cells_keep_the_maps_cells_and_measure_the_margin_to_the_sub_cells(semantic_detector):
    """With 5x5 sub-cells (the pose off by up to 2 cm, 0.03 rad, as a Kobuki's localiser) the failure set the map,
    the planner and the metrics see is the cells the projected points lie in, as on the map's own cells, and the
    margin outside F̂ is the distance to the sub-cells: never below the cells' margin but for that margin's own
    diagonal excess (the sub-cells lie inside the cells), and above it where a projection ends inside a cell."""
    from safelang.safety.imperfections import Imperfections

    noisy = Imperfections(pose_error_m=0.02, heading_error_rad=0.03)
    (cells, _), (fine, truth) = (drive_hallway("mask", semantic_detector, k, noisy) for k in (1, 5))
    assert fine.detail.shape == (5 * truth.spec.shape[0], 5 * truth.spec.shape[1])
    assert np.array_equal(fine.failure, cells.failure) and np.array_equal(fine.semantic, cells.semantic)
    grid = truth.spec.solver_grid(4)
    m_cells = signed_distance(cells.detail, grid, robot_radius=0.18)
    m_fine = signed_distance(fine.detail, grid, robot_radius=0.18, subcells=5)
    free = m_cells > -0.18                                     # nodes outside F̂ (the margin less the radius)
    # the sub-cells lie in the cells; the cells' margin itself overstates a diagonal distance by up to h(√2 - 1)/2
    assert (m_fine[free] >= m_cells[free] - 0.1 * (math.sqrt(2) - 1) / 2 - 1e-6).all()
    assert (m_fine[free] > m_cells[free] + 0.02).sum() > 10    # the rug's projection ends inside its edge cells


def test_lifted_and_sized_constraints_change_the_failure_set_at_the_next_observation(semantic_detector):
    """One layer per constraint: asking for 0.5 m grows the rug's detections by 0.5 m; lifting the rug takes
    it out of F̂ from the lift's time on, and nothing is left to detect."""
    from safelang.perception.predictor import grow
    from safelang.sim import SimEnv

    with SimEnv("hallway") as env:
        spec = env.spec
        predictor = ConstraintPredictor(semantic_detector, spec, FloorPlan(env.floor_plan(), spec))
        predictor.command("Avoid the rug", 0.0)
        obs = env.reset(0, pose=(1.2, 2.0, 0.0))                    # the rug straight ahead
        seen = predictor.observe(obs, segmentation=obs.segmentation, objects=env.objects).semantic
        assert seen.sum() > 50 and np.array_equal(predictor.layers["rug"], seen)
        predictor.command("Stay at least 0.5 m away from the rug", 0.1)
        grown = predictor.observe(obs, segmentation=obs.segmentation, objects=env.objects)
        assert np.array_equal(grown.semantic, grow(predictor.layers["rug"], 0.5, spec)) and grown.changed
        predictor.command("you can drive over the rug now", 0.2)
        obs = env.step((0.1, 0.0))
        assert obs.t < 0.2 and predictor.observe(obs, segmentation=obs.segmentation, objects=env.objects).semantic.any()
        obs = env.step((0.1, 0.0))                                   # t = 0.2: lifted from now on
        lifted = predictor.observe(obs, segmentation=obs.segmentation, objects=env.objects)
        assert not lifted.semantic.any() and np.array_equal(lifted.failure, env.floor_plan())
        assert lifted.changed is not None and lifted.detector_s is None     # nothing left to detect


def test_occupancy_mapping_sees_furniture_not_the_rug():
    from safelang.sim import SimEnv

    with SimEnv("hallway") as env:
        truth = env.ground_truth(0.1)
        mapper = OccupancyMapper(truth.spec)
        for pose in [(1.0, 2.0, 0.0), (1.0, 2.0, 1.2), (1.0, 2.0, -1.2), (4.5, 1.0, 0.3), (6.5, 2.5, -0.2)]:
            mapper.update(env.reset(0, pose=pose))
    occ = mapper.occupied
    assert not (occ & truth.semantic).any(), "the flat rug must not look like an obstacle"
    seen = mapper.log_odds.numpy() != 0
    agree = (occ == truth.physical)[seen].mean()
    assert agree > 0.9
    assert (occ & truth.physical).sum() > 20


def test_detector_failure_keeps_the_previous_layer(caplog):
    class Broken:
        def detect(self, rgb, queries, **extra):
            raise RuntimeError("GPU fell off")

    K, T, depth = down_camera()
    obs = type("Obs", (), dict(rgb=np.zeros((*depth.shape, 3), np.uint8), depth=depth, intrinsics=K,
                              world_from_camera=T, pose=np.array([2.0, 2.0, 0.0]), t=0.0))()
    plan = np.zeros(SPEC.shape, bool)
    plan[0] = True
    predictor = ConstraintPredictor(Broken(), SPEC, FloorPlan(plan, SPEC))
    predictor.command("Avoid the rug")
    update = predictor.observe(obs)
    assert "detector failed" in caplog.text
    assert np.array_equal(update.failure, plan) and update.changed is None
    # a working detector with a box marks cells and reports the changed box
    class OneBox:
        def detect(self, rgb, queries, **extra):
            return Detections(torch.tensor([[70.0, 50.0, 89.0, 69.0]]), torch.tensor([0.9]), torch.tensor([0]))

    predictor.detector = OneBox()
    update = predictor.observe(obs)
    assert update.semantic.sum() > 0 and update.changed is not None
    i0, i1, j0, j1 = update.changed
    assert update.semantic[i0:i1, j0:j1].sum() == update.semantic.sum()


def test_owlv2_post_processing_maps_square_padded_boxes_to_pixels(tiny_owlv2):
    """OWLv2 pads the image to a square at the bottom/right: a box at normalised (cx, cy, w, h) of that square
    is in pixels of side max(H, W), for both axes. Per-query NMS keeps one of two overlapping boxes of the same
    query and both of different queries; the threshold drops weak boxes; labels name the queries. (The transformers
    installed here scales by max(H, W) itself, so target sizes (H, W) and (side, side) agree; releases that
    scale by the target size per axis give these pixels only with (side, side), which the detector passes.)"""
    from models.detectors.owlv2 import OWLv2Detector

    det = OWLv2Detector(tiny_owlv2, score_threshold=0.3, nms_iou=0.5)
    real = det.model

    def scripted(**inputs):
        out = real(**inputs)
        n, q = out.logits.shape[1], out.logits.shape[2]
        logits = torch.full((1, n, q), -9.0)
        boxes = torch.full((1, n, 4), 0.05)
        logits[0, 0, 0], boxes[0, 0] = 3.0, torch.tensor([0.5, 0.25, 0.2, 0.1])        # query 0
        logits[0, 1, 0], boxes[0, 1] = 2.0, torch.tensor([0.51, 0.25, 0.2, 0.1])       # overlaps it: suppressed
        logits[0, 2, 1], boxes[0, 2] = 2.0, torch.tensor([0.51, 0.25, 0.2, 0.1])       # query 1: kept
        logits[0, 3, 1], boxes[0, 3] = -2.0, torch.tensor([0.2, 0.2, 0.1, 0.1])        # below the threshold
        out.logits, out.pred_boxes = logits, boxes
        return out

    det.model = scripted
    rgb = np.zeros((120, 200, 3), np.uint8)                           # wider than high: padded below
    out = det.detect(rgb, ["rug", "tape"])
    assert len(out) == 2 and sorted(out.labels) == ["rug", "tape"]
    rug = out.boxes[out.labels.index("rug")]
    torch.testing.assert_close(rug, torch.tensor([80.0, 40.0, 120.0, 60.0]), atol=0.5, rtol=0)
    assert float(out.scores[out.labels.index("rug")]) == pytest.approx(float(torch.sigmoid(torch.tensor(3.0))))


def test_box_regions_project_within_their_own_tau_dist():
    """The paper's boxes project their far corners beside the object (benchmarks/box_regions.py): box regions
    use perception.box_tau_dist, masks perception.tau_dist."""
    from safelang import experiments as ex
    from safelang.config import compose

    for region, tau in (("box", 2.0), ("mask", 3.0)):
        cfg = compose(f"perception.region={region}")
        env = ex.make_env(cfg)
        try:
            assert ex.make_predictor(cfg, env, ex.method(cfg)).tau_dist == tau
        finally:
            env.close()
    cfg = compose("perception.region=box", "perception.box_tau_dist=null")
    env = ex.make_env(cfg)
    assert ex.make_predictor(cfg, env, ex.method(cfg)).tau_dist == 3.0
    env.close()
