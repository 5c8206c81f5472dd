"""The disk cache of first solves: a hit publishes exactly what a solve publishes; anything else solves."""
import torch

from safelang import experiments as ex
from safelang.config import compose
from safelang.maps import MapSpec, rasterize
from safelang.safety.backends.cache import ValueCache
from safelang.sim.scenes import Box
from solvers.grid import signed_distance

WALLS = [Box("w", (1.5, 0.05), (3.0, 0.1), 1.0), Box("e", (1.5, 1.95), (3.0, 0.1), 1.0),
         Box("s", (0.05, 1.0), (0.1, 2.0), 1.0), Box("n", (2.95, 1.0), (0.1, 2.0), 1.0)]


def _setup(tmp_path, *overrides):
    cfg = compose("config=sim_hallway", "brt.theta_cells=12", f"brt.cache={tmp_path}", *overrides)
    spec = MapSpec.covering((0.0, 0.0), (3.0, 2.0), 0.1)
    backend = ex.make_backend(cfg, spec)
    return cfg, spec, backend, signed_distance(rasterize(WALLS, spec), backend.grid, robot_radius=0.18)


def test_a_second_backend_reads_the_first_solve_and_publishes_the_same_value(tmp_path):
    cfg, spec, first, margin = _setup(tmp_path)
    solved = first.update(margin)
    assert solved.ok and solved.strategy == "cold" and len(list(tmp_path.glob("*.pt"))) == 1
    second = ex.make_backend(cfg, spec)
    read = second.update(margin)
    assert read.ok and read.strategy == "cold" and "value cache" in second.result.note
    assert torch.equal(second.values, first.values) and torch.equal(second.result.values, first.result.values)
    # what follows the first solve is unaffected: the same local update from either
    box = signed_distance(rasterize(WALLS + [Box("rug", (1.5, 1.0), (0.4, 0.4), 0.01)], spec), first.grid,
                          robot_radius=0.18)
    a, b = first.update(box), second.update(box)
    assert a.strategy == b.strategy == "local" and torch.equal(first.values, second.values)


def test_another_map_or_setting_is_another_entry(tmp_path):
    cfg, spec, backend, margin = _setup(tmp_path)
    backend.update(margin)
    _, _, other, _ = _setup(tmp_path, "filter.level=0.15")
    other.update(margin)
    moved = ex.make_backend(cfg, spec)
    moved.update(margin.roll(1, 0))
    assert len(list(tmp_path.glob("*.pt"))) == 3
    assert "value cache" not in other.result.note and "value cache" not in moved.result.note


def test_a_corrupt_or_mismatched_entry_is_ignored_and_rewritten(tmp_path, caplog):
    cfg, spec, backend, margin = _setup(tmp_path)
    backend.update(margin)
    (entry,) = tmp_path.glob("*.pt")
    entry.write_bytes(b"not a torch file")
    again = ex.make_backend(cfg, spec)
    assert again.update(margin).ok and "value cache" not in again.result.note
    assert "unreadable" in caplog.text and torch.equal(again.values, backend.values)
    saved = torch.load(entry, weights_only=True)                       # rewritten by that solve
    saved["values"] = torch.full_like(saved["values"], float("nan"))
    torch.save(saved, entry)
    third = ex.make_backend(cfg, spec)
    assert third.update(margin).ok and "value cache" not in third.result.note
    assert torch.isfinite(third.values).all() and "does not match" in caplog.text


def test_the_key_covers_the_margin_and_every_part():
    cache = ValueCache("/nonexistent")
    g = torch.zeros(3, 4)
    assert cache.key(g, a=1) == cache.key(g.clone(), a=1)
    assert len({cache.key(g, a=1), cache.key(g, a=2), cache.key(g, b=1), cache.key(g + 1e-7, a=1),
                cache.key(g.double(), a=1), cache.key(g.reshape(4, 3), a=1)}) == 6


def test_null_disables_the_cache(tmp_path):
    _, _, backend, margin = _setup(tmp_path, "brt.cache=null")
    assert backend.cache is None and backend.update(margin).ok and not list(tmp_path.glob("*.pt"))
