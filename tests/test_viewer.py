"""The recording as a person sees it: the default blueprint (hsr.viz.blueprint) and the
screenshot tool (tools/viewer_screenshots.py) in the real Rerun viewer, headless.

The blueprint's structure is checked everywhere: every view looks at entities that a real
recording holds, one time series view per entity (one quantity scale per plot), no tabs,
collapsed panels. The viewer tests need a Vulkan adapter (software: Debian's
mesa-vulkan-drivers); where the viewer cannot start they are skipped, saying why."""

from __future__ import annotations

import importlib.util
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

rr = pytest.importorskip("rerun")
import rerun.blueprint as rrb  # noqa: E402
from hsr.sim import NavEnv  # noqa: E402
from hsr.viz import Recorder, default_blueprint  # noqa: E402
from PIL import Image  # noqa: E402
from rerun.chunk import RrdReader  # noqa: E402

TOOL = Path(__file__).resolve().parents[1] / "tools" / "viewer_screenshots.py"
_spec = importlib.util.spec_from_file_location("viewer_screenshots", TOOL)
vs = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = vs  # its dataclasses look their module up
_spec.loader.exec_module(vs)


def views_of(bp: rrb.Blueprint):
    """(views, containers) of a blueprint, depth first."""
    views, containers = [], []

    def walk(c):
        containers.append(c)
        for x in c.contents:
            (walk if hasattr(x, "kind") and not hasattr(x, "origin") else views.append)(x)

    walk(bp.root_container)
    return views, containers


def record(path, sensors=("laser", "camera90"), steps=12, seed=0):
    """The demo's shape: one run per sensor on one recording, random actions (seeded)."""
    rng = np.random.default_rng(seed)
    with Recorder(path) as rec:
        for sensor in sensors:
            # Short episodes, so that episode returns are logged too.
            env = rec.wrap(NavEnv(sensor, max_steps=max(steps // 2, 1)))
            env.reset(seed=seed)
            for i in range(steps):
                _, _, term, trunc, _ = env.step(int(rng.integers(5)))
                rec.on_eval_step(
                    {
                        "q_values": rng.normal(size=5).astype(np.float32),
                        "repeat": 0,
                        "goals": i // 4,
                        "collisions": i // 6,
                    }
                )
                if term or trunc:
                    env.reset()
        rec.log_eval_report(
            {
                "policy": "test",
                "minutes": 1,
                "repeats": [{"repeat": 0, "goals": 1, "collisions": 0, "success": 1.0}],
                "median_success": 1.0,
            }
        )
        return rec


def entity_paths(path) -> set[str]:
    return {str(c.entity_path) for c in RrdReader(path).store().stream()}


# ---------------------------------------------------------------- the blueprint, no viewer


@pytest.mark.parametrize("sensors", [("laser", "camera90"), ("camera360",)])
def test_every_view_shows_recorded_entities(tmp_path, sensors):
    rrd = tmp_path / "r.rrd"
    rec = record(rrd, sensors, steps=6)
    paths = entity_paths(rrd)
    views, containers = views_of(default_blueprint(rec))
    assert views
    for v in views:
        origin = "/" + str(v.origin).strip("/")
        # Every view's origin is an entity of the recording or has entities under it.
        assert any(p == origin or p.startswith(origin + "/") for p in paths), (v.name, origin)
        if v.class_identifier == "TimeSeries":
            # One quantity scale per plot: the view shows its origin entity only.
            assert v.contents == "$origin", (v.name, v.contents)
            assert origin in paths, (v.name, origin)
    names = [v.name for v in views]
    assert len(set(names)) == len(names), names
    kinds = {v.class_identifier for v in views}
    assert {"3D", "2D", "TimeSeries", "BarChart", "TextDocument"} <= kinds
    assert all("tabs" not in str(c.kind).lower() for c in containers)  # every view drawn at once
    if "camera360" in sensors:
        assert {"/sync/synced", "/sync/offset", "/sync/dropped"} <= {"/" + str(v.origin) for v in views}
        assert sum(v.name.startswith("depth cam") for v in views) == 4
    else:
        assert not [v for v in views if str(v.origin).startswith("sync")]


def test_blueprint_panels_collapsed_and_world_eye():
    bp = default_blueprint()
    for panel in (bp.blueprint_panel, bp.selection_panel, bp.time_panel):
        assert panel is not None and panel.state == "collapsed"
    assert bp.time_panel.timeline == "step"
    world = next(v for v in views_of(bp)[0] if v.class_identifier == "3D")
    assert world.properties.get("EyeControls3D") is not None


def test_blueprint_only_recorded_families():
    class Rec:
        stages = ("rl",)
        seen = {"envs": 1}

    views, _ = views_of(default_blueprint(Rec()))
    assert views and all(str(v.origin).startswith("rl") for v in views)
    training = {v.name for v in views_of(default_blueprint(Rec(), training=True))[0]}
    assert {"epsilon", "loss"} <= training


# ---------------------------------------------------------------- the tool's arguments


@pytest.mark.parametrize("size", ["1600", "axb", "10x10", "1600x99999"])
def test_bad_size(size):
    with pytest.raises(ValueError, match="--size"):
        vs.parse_size(size)


@pytest.mark.parametrize("steps", ["", "1,a", "1.5"])
def test_bad_steps(steps):
    with pytest.raises(ValueError, match="--steps"):
        vs.parse_steps(steps)


def test_missing_file_exits_2(tmp_path, capsys):
    assert vs.main([str(tmp_path / "none.rrd")]) == vs.EXIT_USAGE
    assert "no such file" in capsys.readouterr().err


# ---------------------------------------------------------------- in the real viewer


def run_tool(*args, timeout=600):
    p = subprocess.run([sys.executable, str(TOOL), *map(str, args)], capture_output=True, text=True, timeout=timeout)
    if p.returncode == vs.EXIT_VIEWER_FAILED:
        # The viewer stopped answering (its calls wait 15 s; a software rasterizer on an
        # overloaded machine can miss that three times): not a verdict on the blueprint.
        pytest.skip("the viewer stopped answering mid-run: " + p.stderr.strip()[-300:])
    return p


@pytest.fixture(scope="module")
def viewer():
    """Skip (with the tool's reason) where the headless viewer cannot start."""
    p = run_tool("--check", timeout=180)
    if p.returncode == vs.EXIT_NO_VIEWER:
        pytest.skip("the Rerun viewer cannot run headless here: " + p.stderr.strip().splitlines()[0])
    assert p.returncode == 0, p.stderr


def png_size(path: Path) -> tuple[int, int]:
    """Width and height from the PNG's IHDR chunk (the file format, not the tool)."""
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR"
    return struct.unpack(">II", head[16:24])


def pixels(path: Path) -> np.ndarray:
    """The PNG decoded by Pillow to (height, width, RGB) int."""
    with Image.open(path) as image:
        return np.asarray(image.convert("RGB")).astype(int)


def saturated(rgb: np.ndarray) -> float:
    """The fraction of strongly coloured pixels (the viewer's chrome is gray on black)."""
    return float(np.mean(rgb.max(axis=-1) - rgb.min(axis=-1) > 80))


def test_screenshots_of_a_demo_recording_have_no_view_errors(viewer, tmp_path):
    rrd = tmp_path / "demo.rrd"
    record(rrd, ("laser", "camera90"), steps=12)
    # Step 5: the laser run, before the camera's Pinhole exists (the world view's old error);
    # step 20: the camera run.
    p = run_tool(rrd, "--steps", "5,20", "--size", "1000x700", "--out", tmp_path / "shots")
    assert p.returncode == 0, p.stdout + p.stderr
    shots = {}
    for step in (5, 20):
        png = tmp_path / "shots" / f"demo_step{step}.png"
        w, h = png_size(png)
        # The viewer renders at the window size in logical points times its pixels per point.
        assert w / h == pytest.approx(1000 / 700, rel=0.02) and w >= 1000, (w, h)
        shots[step] = pixels(png)
        assert shots[step].shape == (h, w, 3)
        # A drawn viewer (plots, text, the 3D world), not a blank or one-colour frame.
        assert len(np.unique(shots[step].reshape(-1, 3) @ np.array([1 << 16, 1 << 8, 1]))) > 500, step
    # Each PNG is its own step: at step 5 only the laser run exists, so the camera's views
    # (depth image, X and Y beams) are empty; at step 20 they hold coloured data.
    assert np.any(shots[5] != shots[20], axis=-1).mean() > 0.01
    assert saturated(shots[20]) > saturated(shots[5]) + 0.003, (saturated(shots[5]), saturated(shots[20]))
    assert "0 view errors" in p.stderr
    # Nothing is overwritten unasked.
    again = run_tool(rrd, "--steps", "5", "--size", "1000x700", "--out", tmp_path / "shots")
    assert again.returncode == vs.EXIT_USAGE and "--force" in again.stderr


def test_a_view_error_fails_naming_the_view(viewer, tmp_path):
    # The defect, made on purpose: a depth image without a Pinhole in a 3D view.
    rrd = tmp_path / "broken.rrd"
    s = rr.RecordingStream("broken")
    s.save(str(rrd))
    for t in (1, 2, 3):
        s.set_time("step", sequence=t)
        s.log("world/cam/image", rr.DepthImage(np.ones((4, 6), np.float32)))
    s.send_blueprint(rrb.Blueprint(rrb.Spatial3DView(name="my world", origin="world")))
    s.flush()
    s.disconnect()
    p = run_tool(rrd, "--steps", "2", "--size", "800x600", "--out", tmp_path / "shots")
    assert p.returncode == vs.EXIT_VIEW_ERRORS, p.stdout + p.stderr
    assert "view 'my world'" in p.stderr and "pinhole" in p.stderr.lower()


def test_step_outside_the_timeline_exits_2(viewer, tmp_path):
    rrd = tmp_path / "r.rrd"
    record(rrd, ("laser",), steps=4)
    p = run_tool(rrd, "--steps", "99", "--size", "800x600", "--out", tmp_path / "shots")
    assert p.returncode == vs.EXIT_USAGE and "outside" in p.stderr
