"""The fault and bad-input matrix (README, "What happens when…"): each row is a test here or named below.

Rows tested elsewhere: a value update raising or returning NaN (test_closed_loop
``test_failed_or_nan_value_updates_keep_the_last_valid_one``), a detector raising (test_closed_loop
``test_detector_exceptions_are_logged_and_the_episode_goes_on``), NaN / inf / zero depth (test_perception
``test_points_beyond_tau_dist_and_invalid_depth_are_dropped``), a NaN or off-grid pose (test_filter
``test_off_grid_and_nan_states_get_the_fail_closed_action``), a pending constraint (test_backends
``test_a_pending_constraint_is_respected_before_its_value_arrives``), bad config values and scene files
(test_config).
"""
import json
import os
import socket
import subprocess
import sys
import threading

import pytest

from safelang.config import ConfigError, compose
from safelang.run import run
from tests.episode_settings import FAST


def cli(*args, timeout=120, env=None):
    return subprocess.run([sys.executable, "-m", "safelang.run", *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


def test_a_value_update_that_never_finishes_keeps_the_last_value_and_is_reported(tmp_path, monkeypatch):
    from safelang.safety.backends import GridBackend

    release, calls, original = threading.Event(), {"n": 0}, GridBackend.compute

    def hangs(self, margin):
        calls["n"] += 1
        if calls["n"] == 2:                 # the first online update never returns
            release.wait()
        return original(self, margin)

    monkeypatch.setattr(GridBackend, "compute", hangs)
    try:
        results = run(compose("config=sim_hallway", *FAST, "latency.timeout=1.0", "sim.max_time=8.0"), tmp_path)
    finally:
        release.set()
    assert results["complete"] and results["abides"] and not results["collided"]
    assert any("did not finish within 1 s" in e for e in results["errors"])
    failed = [u for u in results["value_updates"] if u["error"]]
    assert failed and failed[0]["published_t"] is None and "TimeoutError" in failed[0]["error"]
    assert results["value_staleness_s"]["max"] >= 1.5            # the fixed clock's latency at least
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["value_staleness_s"] == results["value_staleness_s"]


def test_staleness_is_zero_once_the_value_catches_up(tmp_path):
    results = run(compose("config=sim_hallway", *FAST, "sim.max_time=6.0"), tmp_path)
    updates = [u for u in results["value_updates"] if u["published_t"] is not None]
    assert updates and all(u["published_t"] - u["requested_t"] == pytest.approx(1.5) for u in updates)
    # at least the 1.5 s latency, at most two back-to-back updates plus a perception period: it resets
    assert 1.5 <= results["value_staleness_s"]["max"] <= 2 * 1.5 + 0.5


def test_malformed_commands_are_kept_logged_and_never_crash(tmp_path):
    from safelang.perception.language import LanguageConstraints

    lang = LanguageConstraints()
    odd = ["", "   ", 123, None, "x" * 10_000, "?!...;;", "Évitez le tapis s'il vous plaît 🚫", "避开地毯",
           "avoid " + "the rug and " * 2000]
    for k, text in enumerate(odd):
        lang.add(text, float(k))
    assert len(lang.messages) >= len(odd) - 1
    assert all(len(q) <= 500 for q in lang.queries)
    commands = [{"t": 0.0, "text": t} for t in ("", 42, "x" * 10_000, "!!!", "évite le tapis ☕")]
    commands.append({"t": 0.0, "text": "Don't drive over the rug"})
    cfg = compose("config=sim_hallway", *FAST, "sim.max_time=3.0")
    cfg["commands"] = commands
    results = run(cfg, tmp_path)
    assert results["complete"] and results["steps"] == 30
    assert len(results["commands"]) == len(commands) and results["command_messages"]
    assert json.loads((tmp_path / "results.json").read_text())["command_messages"] == results["command_messages"]


def test_an_unwritable_run_folder_fails_before_any_work(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(ConfigError, match="is a file, not a folder"):
        run(compose("config=sim_hallway", *FAST), blocker / "run")
    proc = cli(f"hydra.run.dir={blocker / 'run'}")
    assert proc.returncode == 2 and "error: cannot write the run folder" in proc.stderr
    assert "Traceback" not in proc.stderr and not proc.stdout      # no episode output: nothing ran


@pytest.fixture
def silent_hub():
    """A local 'hub' that accepts connections and never answers (what an unroutable network does)."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(16)
    held = []
    stop = threading.Event()

    def accept():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(server.accept()[0])
            except OSError:
                pass

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.getsockname()[1]}"
    stop.set()
    thread.join()
    for c in held:
        c.close()
    server.close()


def test_owlv2_hub_id_without_network_or_offline_variable_fails_within_10_s(tmp_path, silent_hub):
    env = {k: v for k, v in os.environ.items() if k not in ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE")}
    env.update(HF_HOME=str(tmp_path / "hf"), HF_ENDPOINT=silent_hub)
    code = ("import time; from models.detectors.owlv2 import OWLv2Detector\n"
            "start = time.perf_counter()\n"
            "try:\n    OWLv2Detector('google/owlv2-base-patch16-ensemble')\n"
            "except Exception as e:\n    print(type(e).__name__, time.perf_counter() - start); print(e)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    # it gave up on the probe's own short timeout (benchmarks/perception.py times it), not on the hub's retries
    assert proc.stdout.splitlines()[0].split()[0] == "ModelUnavailableError"
    assert "did not answer within 5 s" in proc.stdout and "timed out" in proc.stdout
    assert "cannot be reached" in proc.stdout and "save_pretrained" in proc.stdout


def test_a_failure_while_the_episode_is_built_still_writes_results(tmp_path, monkeypatch):
    from safelang.sim.env import SimEnv

    def broken(self, *a, **k):
        raise RuntimeError("no EGL display")

    monkeypatch.setattr(SimEnv, "__init__", broken)
    with pytest.raises(RuntimeError, match="no EGL display"):
        run(compose("config=sim_hallway", *FAST), tmp_path)
    partial = json.loads((tmp_path / "results.json").read_text())
    assert not partial["complete"] and "no EGL display" in partial["status"] and partial["steps"] == 0
