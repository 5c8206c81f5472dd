"""The value backends behind one protocol: what the loop and the filter call, fail-closed publishing,
pending constraints; the disk cache of first solves (a hit publishes exactly what a solve publishes; anything
else solves)."""
import math

import pytest
import torch

from safelang.maps import rasterize
from safelang import experiments as ex
from safelang.config import compose
from safelang.maps import MapSpec
from safelang.safety.backends import GridBackend, NeuralBackend, ValueBackend, ValueUpdate
from safelang.safety.backends.cache import ValueCache
from safelang.safety.filter import SafetyFilter
from safelang.sim.scenes import Box
from solvers.dynamics import Unicycle3D
from solvers.grid import Grid, signed_distance


def test_a_pending_constraint_is_respected_before_its_value_arrives(walled_room):
    """expect(g_new): V = min(V_old, g_new) inside the new box; a removal keeps the old constraint until the
    removal's value is published; publishing the expected margin clears it."""
    cfg, spec, backend, walls = walled_room
    old = backend.result
    filt = SafetyFilter(backend, backend.dynamics, level=0.1, dt=0.1, margin_error=0.04)
    inside = torch.tensor([2.0, 1.5, 0.0])
    before = filt(torch.tensor([1.5, 1.5, 0.0]), torch.tensor([1.0, 0.0]))
    assert not before.active
    box = Box("new", (2.0, 1.5), (0.4, 0.4), 0.1)
    new_margin = signed_distance(rasterize(walls + [box], spec), backend.grid, robot_radius=0.18)
    backend.expect(new_margin)
    assert float(backend.value(inside)) < 0 and float(backend.margin(inside)) < 0
    after = filt(torch.tensor([1.5, 1.5, 0.0]), torch.tensor([1.0, 0.0]))   # heading straight at it
    assert after.active
    backend.update(new_margin)
    assert backend._expected is None and float(backend.value(inside)) < 0
    # a removal: until its value is published the removed box is still avoided
    backend.expect(old.margin[..., 0])
    assert float(backend.value(inside)) < 0
    backend.update(old.margin[..., 0])
    assert float(backend.value(inside)) > 0.1 and backend._expected is None


@pytest.mark.parametrize("kind", ["grid", "neural"])
def test_both_backends_are_the_protocol_and_fail_closed(kind):
    grid = Grid([0.05, 0.05, -math.pi], [2.95, 2.95, math.pi], (30, 30, 8))
    occ = torch.zeros(30, 30, dtype=torch.bool)
    occ[:, :2] = occ[:, -2:] = occ[:2] = occ[-2:] = True
    margin = signed_distance(occ.numpy(), grid, robot_radius=0.18)
    dyn = Unicycle3D(0.0, 0.5, 1.0, 0.1)
    backend = GridBackend(dyn, grid) if kind == "grid" else NeuralBackend(
        dyn, grid, dict(hidden=16, tau_max=1.0), dict(steps=40, pretrain_steps=10, batch=256),
        dict(steps=5, seconds=None), dict(samples=64, horizon=0.5, false_safe_bound=0.5))
    assert isinstance(backend, ValueBackend)
    s = torch.tensor([[1.5, 1.5, 0.0], [9.0, 1.5, 0.0], [float("nan"), 1.5, 0.0]])
    assert not backend.ready and torch.isneginf(backend.value(s)).all() and torch.isneginf(backend.margin(s)).all()
    assert torch.isnan(backend.gradient(s)).all() and backend.unsafe_slice(0.0) is None
    update = backend.compute(margin)
    assert isinstance(update, ValueUpdate) and not backend.ready           # compute does not publish
    backend.publish(update)
    v = backend.value(s)
    assert v[0] > 0 and torch.isneginf(v[1:]).all()                          # off the grid and NaN: unsafe
    assert backend.safe_control(s[:1]).shape == (1, 2) and backend.worst_disturbance(s[:1]).shape == (1, 2)
    assert backend.unsafe_slice(0.0).shape == (30, 30) and backend.unsafe_slice(0.0)[0, 0]
    assert backend.diagnostics()["backend"] == kind
    kept = backend.values.clone()
    bad = backend.compute(margin)
    bad.values = torch.full_like(bad.values, float("nan"))
    with pytest.raises(ValueError, match="NaN"):
        backend.publish(bad)
    assert torch.equal(backend.values, kept)                                 # the last valid value stays
    report = backend.update(torch.full((30, 30), float("nan")))
    assert report.ok is False and report.error and torch.equal(backend.values, kept)
    assert backend.value(s.double()).dtype == torch.float32                  # answers in the backend's dtype
    k = 5                                                                     # θ node 5 of 8: −π + 5 · 2π/8
    assert torch.equal(backend.unsafe_slice(-math.pi + k * 2 * math.pi / 8 + 0.1), backend.values[..., k] <= 0)


def test_a_removal_update_is_the_cold_solve_of_the_smaller_set(walled_room):
    """A lifted constraint shrinks the failure set: the update re-solves cold (a warm start from the larger
    set's value would stay too conservative), so it equals a fresh backend's solve of the smaller set."""
    cfg, spec, backend, walls = walled_room

    small = signed_distance(rasterize(walls, spec), backend.grid, robot_radius=0.18)
    large = signed_distance(rasterize(walls + [Box("rug", (2.0, 1.5), (0.6, 0.6), 0.01)], spec), backend.grid,
                            robot_radius=0.18)
    assert backend.update(large).strategy == "local"
    report = backend.update(small)
    fresh = ex.make_backend(cfg, spec)
    fresh.update(small)
    assert report.ok and report.strategy == "cold"
    assert torch.equal(backend.values, fresh.values)


def test_an_unverified_value_is_not_published(walled_room, monkeypatch):
    """The held-action sweeps must reach a fixed point; one sweep does not, and the update fails closed."""
    import functools

    import safelang.safety.backends.base as base

    cfg, spec, backend, walls = walled_room
    kept = backend.values.clone()
    box = Box("new", (2.0, 1.5), (0.4, 0.4), 0.1)
    new_margin = signed_distance(rasterize(walls + [box], spec), backend.grid, robot_radius=0.18)
    monkeypatch.setattr(base, "sampled_data_value", functools.partial(base.sampled_data_value, max_sweeps=1))
    report = backend.update(new_margin)
    assert not report.ok and "fixed point" in report.error and torch.equal(backend.values, kept)
    monkeypatch.undo()
    assert backend.update(new_margin).ok


def test_a_free_grid_edge_gets_a_finite_verified_value():
    """Nodes whose every hold leaves the grid are failure with a finite value (an open edge, as in a recorded
    map): -inf there used to turn their neighbours' interpolation into NaN and every update was rejected."""
    grid = Grid([0.0, 0.0, -math.pi], [2.0, 1.5, math.pi], (21, 16, 12))
    margin = torch.full((21, 16), 0.5)
    margin[:3] = -0.1
    from safelang.safety.filter import HoldCheck

    dyn = Unicycle3D(0.0, 0.5, 1.0, 0.1)
    backend = GridBackend(dyn, grid, hold=HoldCheck(dyn, 0.1, 8, 0.04), level=0.1)
    report = backend.update(margin)
    assert report.ok, report.error
    assert torch.isfinite(backend.values).all() and float(backend.value(torch.tensor([1.0, 0.75, 0.0]))) > 0.1


# --- the value cache ------------------------------------------------------------------------------------
WALLS = [Box("w", (1.5, 0.05), (3.0, 0.1), 1.0), Box("e", (1.5, 1.95), (3.0, 0.1), 1.0),
         Box("s", (0.05, 1.0), (0.1, 2.0), 1.0), Box("n", (2.95, 1.0), (0.1, 2.0), 1.0)]


def _setup(tmp_path, *overrides):
    cfg = compose("config=sim_hallway", "brt.theta_cells=12", f"brt.cache={tmp_path}", *overrides)
    spec = MapSpec.covering((0.0, 0.0), (3.0, 2.0), 0.2)      # what a key holds, not the value, matters
    backend = ex.make_backend(cfg, spec)
    return cfg, spec, backend, signed_distance(rasterize(WALLS, spec), backend.grid, robot_radius=0.18)


def test_a_second_backend_reads_the_first_solve_and_publishes_the_same_value(tmp_path):
    from dataclasses import asdict

    cfg, spec, first, margin = _setup(tmp_path / "nested" / "dir")                # parents are created
    solved = first.compute(margin)
    first.publish(solved)
    assert solved.strategy == "cold" and len(list((tmp_path / "nested" / "dir").glob("*.pt"))) == 1
    second = ex.make_backend(cfg, spec)
    read = second.compute(margin)
    second.publish(read)
    assert read.strategy == "cold" and read.result.note.startswith("read from the value cache (solved in")
    assert read.result.iterations == solved.result.iterations
    assert torch.equal(second.values, first.values) and torch.equal(second.result.values, first.result.values)
    drop = lambda c: {k: v for k, v in asdict(c).items() if k not in ("values", "seconds")}
    assert drop(read.correction) == drop(solved.correction) and torch.equal(read.correction.values, solved.values)
    # what follows the first solve is unaffected: the same local update from either
    box = signed_distance(rasterize(WALLS + [Box("rug", (1.5, 1.0), (0.4, 0.4), 0.01)], spec), first.grid,
                          robot_radius=0.18)
    a, b = first.update(box), second.update(box)
    assert a.strategy == b.strategy == "local" and torch.equal(first.values, second.values)
    # without the sampled-data correction the cache works the same
    _, _, plain, _ = _setup(tmp_path, "brt.sampled_data.enabled=false")
    assert plain.update(margin).ok and plain.hold is None
    _, _, again, _ = _setup(tmp_path, "brt.sampled_data.enabled=false")
    assert again.update(margin).ok and again.result.note.startswith("read from the value cache")
    assert torch.equal(again.values, plain.values)


def test_another_map_or_setting_is_another_entry(tmp_path):
    cfg, spec, backend, margin = _setup(tmp_path)
    backend.update(margin)
    others = [_setup(tmp_path, o)[2] for o in ("filter.level=0.15", "robot.d_max=0.05", "filter.substeps=4")]
    for other in others:
        other.update(margin)
    moved = ex.make_backend(cfg, spec)
    moved.update(margin.roll(1, 0))
    assert len(list(tmp_path.glob("*.pt"))) == 5
    assert not any("value cache" in b.result.note for b in [*others, moved])


class _Foreign:
    """Not a tensor, number or string: a file holding one is refused by ``torch.load(weights_only=True)``."""


def test_a_corrupt_foreign_or_mismatched_entry_is_ignored_and_rewritten(tmp_path, caplog):
    cfg, spec, backend, margin = _setup(tmp_path)
    backend.update(margin)
    (entry,) = tmp_path.glob("*.pt")
    entry.write_bytes(b"not a torch file")
    again = ex.make_backend(cfg, spec)
    assert again.update(margin).ok and "value cache" not in again.result.note
    assert torch.equal(again.values, backend.values)
    assert any(r.getMessage().startswith(f"value cache entry {entry} is unreadable (") for r in caplog.records)
    saved = torch.load(entry, weights_only=True)                       # rewritten by that solve
    torch.save({**saved, "extra": _Foreign()}, entry)                  # a pickle: never executed
    assert "value cache" not in ex.make_backend(cfg, spec).compute(margin).result.note
    saved["values"] = torch.full_like(saved["values"], float("nan"))
    torch.save(saved, entry)
    third = ex.make_backend(cfg, spec)
    assert third.update(margin).ok and "value cache" not in third.result.note and torch.isfinite(third.values).all()
    assert any(r.getMessage() == f"value cache entry {entry} does not match its key; solving instead"
               for r in caplog.records)


def test_a_cache_that_cannot_be_written_is_skipped_and_leaves_no_partial_file(tmp_path, monkeypatch, caplog):
    cfg, spec, backend, margin = _setup(tmp_path)

    def full_disk(*a, **k):
        raise OSError("no space left on device")

    monkeypatch.setattr(torch, "save", full_disk)
    assert backend.update(margin).ok                                   # the solve is published anyway
    assert not list(tmp_path.iterdir())
    assert any(r.getMessage() == f"could not write the value cache under {tmp_path} (OSError: no space left on device)"
               for r in caplog.records)


def test_the_key_covers_the_margin_and_every_part():
    cache = ValueCache("/nonexistent")
    g = torch.zeros(3, 4)
    assert cache.key(g, a=1) == cache.key(g.clone(), a=1)
    assert len({cache.key(g, a=1), cache.key(g, a=2), cache.key(g, b=1), cache.key(g + 1e-7, a=1),
                cache.key(g.double(), a=1), cache.key(g.reshape(4, 3), a=1)}) == 6


def test_null_disables_the_cache(tmp_path):
    _, _, backend, margin = _setup(tmp_path, "brt.cache=null")
    assert backend.cache is None and backend.update(margin).ok and not list(tmp_path.glob("*.pt"))


# --- the neural backend's own logic (tiny network: seconds) ---------------------------------------------------
def _tiny_neural(shift="auto", hold=None, checkpoint=None, bound=0.0):
    grid = Grid([0.05, 0.05, -math.pi], [1.95, 1.95, math.pi], (20, 20, 6))
    occ = torch.zeros(20, 20, dtype=torch.bool)
    occ[:, :2] = occ[:, -2:] = occ[:2] = occ[-2:] = True
    occ[8:12, 8:12] = True
    margin = signed_distance(occ.numpy(), grid, robot_radius=0.18)
    dyn = Unicycle3D(0.0, 0.5, 1.0, 0.1)
    backend = NeuralBackend(dyn, grid, dict(hidden=16, tau_max=1.0), dict(steps=30, pretrain_steps=5, batch=256),
                            dict(steps=5, seconds=None),
                            dict(samples=128, horizon=0.5, false_safe_bound=bound,
                                 **({} if shift is None else {"shift": shift})),
                            checkpoint=checkpoint, hold=hold, level=0.1)
    return backend, margin


def test_the_neural_shift_is_applied_as_configured_and_the_published_value_is_min_of_network_and_margin():
    from safelang.safety.filter import HoldCheck

    for shift in ("auto", True, False, None):                         # None: not given, which means auto
        for hold in (None, HoldCheck(Unicycle3D(0.0, 0.5, 1.0, 0.1), 0.1, 8, 0.04)):
            backend, margin = _tiny_neural(shift, hold)
            update = backend.compute(margin)
            backend.publish(update)
            c = update.calibration
            assert c.delta > 0                                        # an untrained network needs a shift
            applied = shift is True or (shift in ("auto", None) and hold is None)
            assert update.delta == backend.delta == (c.delta if applied else 0.0)
            assert backend.diagnostics() == {"backend": "neural", "verified": hold is not None, "neural_calibration": {
                "delta": update.delta, "calibrated_delta": c.delta, "false_safe_rate": c.false_safe_rate,
                "unsafe_rate": c.unsafe_rate}}
            assert update.strategy == "train" and update.iterations == 30
            assert (update.correction is not None) == (hold is not None)
            if hold is None:                                          # min(V_θ − δ, g) on the nodes
                nodes = backend.grid.states.reshape(-1, 3)
                with torch.no_grad():
                    net = update.model(torch.full((len(nodes),), update.model.tau_max), nodes).reshape(backend.grid.shape)
                g = margin[..., None].expand(backend.grid.shape)
                torch.testing.assert_close(update.values, torch.minimum(net - update.delta, g))
                torch.testing.assert_close(backend.value(nodes[:50]), update.values.reshape(-1)[:50], atol=1e-5, rtol=0)
            else:                                                     # the verified values answer the queries
                assert backend._verified is not None and float(backend.value(torch.tensor([1.0, 1.0, 0.0]))) <= 0
    with pytest.raises(ValueError, match="^brt.calibration.shift must be auto, true or false, got 'maybe'$"):
        _tiny_neural("maybe")


def test_the_neural_backend_fine_tunes_its_last_weights_and_starts_from_a_checkpoint(tmp_path):
    backend, margin = _tiny_neural()
    assert backend.update(margin).strategy == "train"
    first = {k: v.clone() for k, v in backend.result.model.state_dict().items()}
    second = backend.compute(margin)
    assert second.strategy == "fine-tune" and second.iterations == 5
    moved = max(float((second.model.state_dict()[k] - v).abs().max()) for k, v in first.items())
    assert 0 < moved < 1.0                                           # a few steps from the last weights
    path = tmp_path / "neural_value.pt"
    torch.save(backend.result.model.state_dict(), path)
    warm, _ = _tiny_neural(checkpoint=str(path))
    assert warm.pretrained and all(torch.equal(warm.model.state_dict()[k], v) for k, v in first.items())
    assert warm.update(margin).strategy == "fine-tune" and warm.result.iterations == 5


def test_grid_diagnostics_and_an_unchanged_margin_keep_the_warm_start(walled_room):
    cfg, spec, backend, walls = walled_room
    r = backend.result
    assert backend.diagnostics() == {"backend": "grid", "sampled_data": True, "tau_s": float(r.tau),
                                     "converged": bool(r.converged)}
    fresh = GridBackend(backend.dynamics, backend.grid)
    assert fresh.diagnostics() == {"backend": "grid", "sampled_data": False, "tau_s": None, "converged": None}
    margin = r.margin[..., 0]
    assert backend.update(margin).strategy == "unchanged" and backend.result is not None
    grown = signed_distance(rasterize(walls + [Box("new", (2.0, 1.5), (0.4, 0.4), 0.1)], spec), backend.grid,
                            robot_radius=0.18)
    assert backend.update(grown).strategy == "local"                        # still warm after "unchanged"


def test_without_the_hold_the_dynamics_alone_keys_the_cache(tmp_path):
    _, _, a, margin = _setup(tmp_path, "brt.sampled_data.enabled=false")
    a.update(margin)
    _, _, b, _ = _setup(tmp_path, "brt.sampled_data.enabled=false", "robot.d_max=0.05")
    b.update(margin)
    assert len(list(tmp_path.glob("*.pt"))) == 2 and "value cache" not in b.result.note


def test_the_source_digest_covers_every_file_of_the_solver(tmp_path, monkeypatch):
    import safelang.safety.backends.cache as cache

    for name in cache.SOURCES:
        path = tmp_path / name
        if name.endswith(".py"):
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text("x = 1\n")
        else:
            (path / "sub").mkdir(parents=True)
            (path / "a.py").write_text("a = 1\n")
            (path / "sub" / "b.py").write_text("b = 1\n")
    monkeypatch.setattr(cache, "_ROOT", tmp_path)
    before = cache.source_digest()
    (tmp_path / "solvers" / "hji" / "sub" / "b.py").write_text("b = 2\n")
    assert cache.source_digest() != before
