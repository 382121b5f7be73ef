"""World files (docs/sim.md): JSON and YAML, validated field by field; --world PATH end to end."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from hsr.cli import main
from hsr.sim import Box, Cylinder, World

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "worlds" / "corridor.json"


def _write(tmp_path: Path, data, suffix: str = ".json") -> Path:
    p = tmp_path / f"w{suffix}"
    p.write_text(json.dumps(data) if suffix == ".json" else data)
    return p


BASE = {"goals": [[1.0, 0.0], [-1.0, 0.0]], "start": [0.0, 0.0, 0.5]}


def _segment_distance(p, a, b) -> float:
    """Distance from point p to segment ab (closed form)."""
    p, a, b = map(np.asarray, (p, a, b))
    t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return float(np.hypot(*(p - (a + t * (b - a)))))


def test_example_file_builds_the_geometry_it_describes():
    w = World.from_file(EXAMPLE)
    data = json.loads(EXAMPLE.read_text())
    assert w.name == "corridor" and w.half_size == pytest.approx(data["arena"]["size"] / 2)
    assert len(w.goals) == len(data["goals"]) and w.start == tuple(data["start"])
    boxes = [o for o in w.obstacles if isinstance(o, Box)]
    assert len(boxes) == len(data["walls"]) + len(data["boxes"])
    walls = boxes[: len(data["walls"])]
    for wall, spec in zip(walls, data["walls"]):
        # A wall of thickness t from a to b: the rectangle of points within t/2 of its segment
        # along the normal, squared off at the ends (a box centred on the midpoint, along ab).
        a, b = np.array(spec["from"]), np.array(spec["to"])
        length, t = float(np.hypot(*(b - a))), spec["thickness"]
        u = (b - a) / length
        n = np.array([-u[1], u[0]])
        assert (wall.x, wall.y) == pytest.approx(tuple((a + b) / 2), abs=1e-12)
        assert (wall.half_x, wall.half_y, wall.height) == pytest.approx((length / 2, t / 2, 0.5), abs=1e-12)
        assert wall.yaw == pytest.approx(math.atan2(u[1], u[0]), abs=1e-12)
        # The wall alone in the arena: its clearance, or the arena's walls when nearer.
        one = World("one", (wall,), ((2.0, 2.0), (-2.0, 2.0)), start=(2.0, -2.0, 0.0))
        samples = []
        for off in (0.3, 0.6):  # along the normal at its midpoint: the segment's distance - t/2
            q = (a + b) / 2 + off * n
            samples.append((q, _segment_distance(q, a, b) - t / 2))
        for end, out in ((a, -u), (b, u)):  # beyond each end (inside the arena): the square end
            for d, side in ((0.1, 0.0), (0.3, 0.0), (0.2, 0.02), (0.2, 0.25), (0.4, -0.35)):
                q = end + d * out + side * n
                if max(abs(q[0]), abs(q[1])) < 2.4:
                    samples.append((q, math.hypot(d, max(abs(side) - t / 2, 0.0))))
        assert len(samples) >= 2 + 5  # the ends inside the arena were sampled
        for q, expect in samples:
            want = min(expect, 2.5 - abs(q[0]), 2.5 - abs(q[1]))
            assert one.clearance(*q) == pytest.approx(want, abs=1e-12), (spec, q)
    cyl = [o for o in w.obstacles if isinstance(o, Cylinder)]
    assert [(c.x, c.y, c.radius, c.height) for c in cyl] == [(-1.0, 0.0, 0.15, 0.5), (1.4, 0.3, 0.12, 0.4)]
    # Every box as the file gives it: centre, size = full extents (x, y, height), yaw (default 0).
    for box, spec in zip(boxes[len(data["walls"]) :], data["boxes"]):
        sx, sy, sz = spec["size"]
        want = (*spec["center"], sx / 2, sy / 2, spec.get("yaw", 0.0), sz)
        assert (box.x, box.y, box.half_x, box.half_y, box.yaw, box.height) == pytest.approx(want, abs=1e-12)
    assert boxes[-1].half_x != boxes[-1].half_y and boxes[-1].x != boxes[-1].y  # a swap would show


def test_yaml_and_json_give_the_same_world(tmp_path):
    yaml = pytest.importorskip("yaml")
    data = json.loads(EXAMPLE.read_text())
    p = _write(tmp_path, yaml.safe_dump(data), ".yaml")
    a, b = World.from_file(p), World.from_file(EXAMPLE)
    assert a.to_dict() == b.to_dict()
    assert World.load(str(p)).to_dict() == a.to_dict()
    assert World.load("stage") == World.stage()


@pytest.mark.parametrize(
    "patch,message",
    [
        (
            {"boxes": [{"center": [1, 1], "size": [1, 1, 1]}] * 2 + [{"center": [1, 1], "size": [1, 1]}]},
            "boxes[2].size: must be 3 positive numbers",
        ),
        ({"boxes": [{"center": [1, 1], "size": [1, -1, 1]}]}, "boxes[0].size: must be 3 positive numbers"),
        ({"boxes": [{"center": [1, 1], "size": [1, 1, 1], "colour": "red"}]}, "boxes[0].colour: unknown field"),
        ({"cylinders": [{"center": [1, "a"], "radius": 0.1}]}, "cylinders[0].center: must be 2 finite numbers"),
        ({"cylinders": [{"center": [1, 1]}]}, "cylinders[0].radius: missing"),
        ({"cylinders": [{"center": [1, 1], "radius": True}]}, "cylinders[0].radius: must be 1 positive number"),
        ({"walls": [{"from": [0, 1], "to": [0, 1]}]}, "walls[0]: from and to must differ"),
        ({"walls": {"from": [0, 1]}}, "walls: must be a list"),
        ({"arena": {"size": 0}}, "arena.size: must be 1 positive number"),
        ({"arena": {"radius": 3}}, "arena.radius: unknown field"),
        ({"goals": [[1, 0]]}, "goals: must be a list of at least two"),
        ({"goals": [[1, 0], [1, 2, 3]]}, "goals[1]: must be 2 finite numbers"),
        ({"start": [0, 0]}, "start: must be 3 finite numbers"),
        ({"obstacles": []}, "obstacles: unknown field"),
        # inside the cylinder: 0.1 m from its centre, radius 0.2
        ({"cylinders": [{"center": [1.0, 0.1], "radius": 0.2}]}, "goals[0] has clearance -0.100 m at (1, 0)"),
    ],
)
def test_bad_fields_are_named(tmp_path, patch, message):
    p = _write(tmp_path, {**BASE, **patch})
    with pytest.raises((ValueError, TypeError), match="^" + re.escape(f"world file {p}: ") + ".*" + re.escape(message)):
        World.from_file(p)


@pytest.mark.parametrize(
    "patch,message",
    [
        # far outside: the clearance to the walls' outer faces is positive again (10.6 m)
        ({"goals": [[10, 10], [-1.5, -1.5]]}, "goals[0] is outside the arena at (10, 10)"),
        ({"goals": [[1, 0], [-1.5, 2.6]]}, "goals[1] is outside the arena at (-1.5, 2.6)"),
        ({"goals": [[1, 0], [2.55, 0]]}, "goals[1] is outside the arena at (2.55, 0)"),  # in the wall
        ({"goals": [[1, 0], [-1, 0]], "start": [-10, 0, 0]}, "start is outside the arena at (-10, 0)"),
        ({"arena": {"size": 3}, "goals": [[1, 0], [-1, 1.6]]}, "goals[1] is outside the arena at (-1, 1.6)"),
        # inside an obstacle: minus the depth to the nearest face
        (
            {"boxes": [{"center": [-1.0, 0.5], "size": [0.4, 1.4, 0.5]}]},
            "goals[1] has clearance -0.200 m at (-1, 0), below goal_clearance = 0.3 m",
        ),
        (
            {"cylinders": [{"center": [0.1, 0.0], "radius": 0.25}]},
            "start has clearance -0.150 m at (0, 0), below start_clearance = 0.5 m",
        ),
    ],
)
def test_goal_or_start_outside_the_arena_or_in_an_obstacle_is_refused(tmp_path, patch, message):
    """The arena's interior is [-size/2, size/2]^2 (2.5 m by default): a goal or the start at
    or beyond it, or inside an obstacle, is refused naming the file, the field and the index."""
    p = _write(tmp_path, {**BASE, **patch})
    with pytest.raises(ValueError, match="^" + re.escape(f"world file {p}: {message}")):
        World.from_file(p)


def test_goals_inside_a_larger_arena_load(tmp_path):
    # the positions refused above are inside an arena 22 m wide
    p = _write(tmp_path, {"arena": {"size": 22}, "goals": [[10, 10], [-1.5, 2.6]], "start": [-10, 0, 0]})
    w = World.from_file(p)
    assert w.half_size == 11 and w.goals == ((10.0, 10.0), (-1.5, 2.6)) and w.start == (-10.0, 0.0, 0.0)


def test_world_file_and_reset_refuse_the_same_start(tmp_path):
    """One check serves the world file's start and reset's start_pose: the positions a world file
    refuses as its start are refused by reset(options={"start_pose": ...}), with the same rule
    (only the clearance threshold differs: start_clearance, collision_distance)."""
    from hsr.sim import NavEnv

    env = NavEnv("laser", world=World.empty())
    try:
        for x, y in [(10.0, 10.0), (-2.5, 0.0), (0.0, 2.6)]:
            with pytest.raises(ValueError, match=re.escape(f"start is outside the arena at ({x:g}, {y:g})")):
                World.from_file(_write(tmp_path, {**BASE, "start": [x, y, 0.0]}))
            with pytest.raises(
                ValueError, match=re.escape(f"options['start_pose'] is outside the arena at ({x:g}, {y:g})")
            ):
                env.reset(options={"start_pose": (x, y, 0.0)})
        # 0.1 m from the wall: below both thresholds (0.5 m for a world's start, 0.15 m for reset)
        with pytest.raises(ValueError, match=re.escape("start has clearance 0.100 m at (2.4, 0)")):
            World.from_file(_write(tmp_path, {**BASE, "start": [2.4, 0.0, 0.0]}))
        with pytest.raises(ValueError, match=re.escape("options['start_pose'] has clearance 0.100 m at (2.4, 0)")):
            env.reset(options={"start_pose": (2.4, 0.0, 0.0)})
        env.reset(options={"start_pose": (2.3, 0.0, 0.0)})  # 0.2 m: enough for reset
    finally:
        env.close()


def test_bad_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        World.from_file(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match=rf"world file {bad}: Expecting"):
        World.from_file(bad)
    txt = tmp_path / "w.txt"
    txt.write_text("{}")
    with pytest.raises(ValueError, match="ends in .json, .yaml or .yml"):
        World.from_file(txt)
    with pytest.raises(ValueError, match="world must be one of"):
        World.load("moon")
    with pytest.raises(ValueError, match="must hold a mapping"):
        World.from_file(_write(tmp_path, [1, 2]))


def test_cli_rejects_a_bad_world_file_naming_the_field(tmp_path, capsys):
    p = _write(tmp_path, {**BASE, "boxes": [{"center": [1, 1], "size": [1, 1]}]})
    with pytest.raises(SystemExit) as e:
        main(["train", "--world", str(p), "--steps", "10", "--out", str(tmp_path / "run")])
    assert e.value.code == 2
    assert "boxes[0].size: must be 3 positive numbers" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_train_and_eval_on_a_world_file_through_the_cli(tmp_path, capsys):
    """A few hundred steps of training and an evaluation in the example world, through the CLI;
    the environment really is the file's world (its goals are the file's goals)."""
    out = tmp_path / "run"
    assert (
        main(
            [
                "train",
                "--world",
                str(EXAMPLE),
                "--steps",
                "300",
                "--out",
                str(out),
                "--quiet",
                "--set",
                "learning_starts=100",
                "--checkpoint-every",
                "300",
            ]
        )
        == 0
    )
    assert (out / "policy.pt").is_file()
    rep = tmp_path / "eval.json"
    assert (
        main(
            [
                "eval",
                "--world",
                str(EXAMPLE),
                "--policy",
                str(out / "policy.pt"),
                "--minutes",
                "0.2",
                "--repeats",
                "1",
                "--json",
                str(rep),
            ]
        )
        == 0
    )
    report = json.loads(rep.read_text())
    assert report["world"] == str(EXAMPLE) and len(report["repeats"]) == 1
    from hsr.cli import _env_factory, build_parser

    env = _env_factory(build_parser().parse_args(["eval", "--world", str(EXAMPLE), "--policy", "x"]))()
    try:
        assert env.unwrapped.world.goals == World.from_file(EXAMPLE).goals
        assert math.isclose(env.unwrapped.world.half_size, 2.5)
    finally:
        env.close()


def test_reproduce_jobs_carry_the_file_world_and_key_on_its_content(tmp_path):
    from hsr.reproduce import Protocol, plan
    from hsr.reproduce.jobs import _make_env

    data = json.loads(EXAMPLE.read_text())
    a = plan(Protocol.quick(world=World.from_file(EXAMPLE).to_dict())).all()
    data["goals"][0] = [0.8, 0.0]
    edited = World.from_file(_write(tmp_path, data))
    b = plan(Protocol.quick(world=edited.to_dict())).all()
    assert a[0].key != b[0].key  # an edited file is a different job
    env = _make_env(b[0].params)
    try:
        assert env.world.goals == edited.goals
    finally:
        env.close()
