"""World: data validation, exact clearance and ray casting against hand-computed cases,
serialization, and the pybullet build against the numpy geometry."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pybullet as p
import pytest
from hsr.sim.world import Box, Cylinder, World

GOALS = ((1.0, 0.0), (-1.0, 0.0))


def test_factories_have_16_valid_goals_at_varied_distances():
    for world in (World.stage(), World.empty(), World.dense()):
        assert len(world.goals) == 16
        g = world.goal_array
        assert np.all(world.clearance(g[:, 0], g[:, 1]) >= 0.3)
        assert np.all(np.abs(g) < world.half_size)
        d = world.goal_distances()
        assert len(np.unique(np.round(d, 2))) >= 12, "distances should be varied"
        assert d.min() >= 0.5 and d.max() >= 2.5
        assert world.clearance(0.0, 0.0) >= 0.5


def test_named_worlds_are_the_factories():
    for name, factory in (("stage", World.stage), ("empty", World.empty), ("dense", World.dense)):
        assert World.named(name).to_dict() == factory().to_dict()
    with pytest.raises(ValueError, match="world"):
        World.named("maze")


def test_clearance_hand_cases():
    world = World("t", (Cylinder(1.0, 1.0, 0.2), Box(-1.0, -1.0, 0.3, 0.1, math.pi / 2)), GOALS)
    # Walls: inner faces at +-2.5.
    # From the origin the box's nearest point is its corner (-0.9, -0.7).
    want = min(2.5, math.hypot(1, 1) - 0.2, math.hypot(0.9, 0.7))
    assert world.clearance(0.0, 0.0) == pytest.approx(want)
    assert world.clearance(2.4, 0.0) == pytest.approx(0.1)
    assert world.clearance(0.0, -2.45) == pytest.approx(0.05)
    # Inside the 0.15 m wall (2.5 to 2.65): minus the distance to the nearer face, the outer one.
    assert world.clearance(2.6, 0.0) == pytest.approx(-0.05)
    # Cylinder: distance to the centre minus the radius; negative inside.
    assert world.clearance(1.5, 1.0) == pytest.approx(0.3)
    assert world.clearance(1.1, 1.0) == pytest.approx(-0.1)
    # Box rotated by 90 degrees: half extents 0.3 along world y, 0.1 along world x.
    assert world.clearance(-1.0 + 0.25, -1.0) == pytest.approx(0.15)
    assert world.clearance(-1.0, -1.0 + 0.5) == pytest.approx(0.2)
    assert world.clearance(-1.0 + 0.4, -1.0 + 0.6) == pytest.approx(math.hypot(0.3, 0.3))  # corner
    assert world.clearance(-1.0, -1.0) == pytest.approx(-0.1)
    # Vectorized form and the scalar fast path agree everywhere.
    xy = np.random.default_rng(0).uniform(-2.7, 2.7, (500, 2))
    vec = world.clearance(xy[:, 0], xy[:, 1])
    assert vec.shape == (500,)
    np.testing.assert_allclose(vec, [world.clearance_at(x, y) for x, y in xy], atol=1e-12)


def test_ray_distances_hand_cases():
    world = World("t", (Cylinder(1.0, 0.0, 0.25), Box(0.0, 1.0, 0.5, 0.1, 0.0)), ((0.0, -1.0), (-1.0, 0.0)))
    d = world.ray_distances(0.0, 0.0, [0.0, math.pi / 2, math.pi, -math.pi / 2, math.pi / 4])
    # +x hits the cylinder's near side; +y the box's lower face; -x, -y the walls.
    # The 45-degree ray passes the cylinder (closest 0.707 > 0.25) and the box's right end
    # (x = 0.5 < 0.9 where it crosses y = 0.9), so it runs to the corner region: wall x = 2.5.
    assert d[:4] == pytest.approx([0.75, 0.9, 2.5, 2.5])
    assert d[4] == pytest.approx(2.5 * math.sqrt(2))
    # Range limit: beyond max_range is +inf.
    assert np.isinf(world.ray_distances(0.0, 0.0, [math.pi], max_range=2.0)[0])
    # From inside an obstacle: where the ray leaves it.
    assert world.ray_distances(1.0, 0.0, [0.0])[0] == pytest.approx(0.25)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(goals=((0.0, 0.5), (1.0, 0.0))), "goals\\[0\\].*clearance"),  # inside the cylinder's 0.3 m
        (dict(goals=((2.4, 0.0), (1.0, 1.0))), "goals\\[0\\].*clearance"),  # near the wall
        (dict(goals=((1.0, 1.0), (1.1, 1.1))), "apart"),
        (dict(goals=((0.2, -0.5), (1.0, 1.0))), "from the start"),
        (dict(goals=((1.0, 1.0),)), "at least two"),
        (dict(start=(0.0, 0.72, 0.0)), "start has clearance"),
        (dict(half_size=-1.0), "half_size"),
    ],
)
def test_invalid_worlds_raise_naming_the_field(kwargs, match):
    base = dict(
        name="t", obstacles=(Cylinder(0.0, 0.5, 0.1),), goals=((1.0, -1.0), (-1.0, -1.0)), start=(0.0, -0.5, 0.0)
    )
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        World(**base)


def test_bad_types_raise_type_error():
    with pytest.raises(TypeError, match="obstacles\\[0\\]"):
        World("t", ("cylinder",), GOALS)
    with pytest.raises(TypeError, match="Cylinder.radius"):
        Cylinder(0.0, 0.0, "big")
    with pytest.raises(ValueError, match="Box.half_x"):
        Box(0.0, 0.0, -1.0, 0.1)
    with pytest.raises(ValueError, match="Cylinder.x"):
        Cylinder(math.nan, 0.0, 0.1)


def test_dict_round_trip_is_json_ready():
    for world in (World.stage(), World.dense()):
        data = json.loads(json.dumps(world.to_dict()))
        assert World.from_dict(data) == world
    with pytest.raises(ValueError, match="type"):
        World.from_dict({"name": "t", "obstacles": [{"type": "Cone"}], "goals": GOALS})


def _with_radius_offset(world: World, delta: float) -> World:
    obstacles = tuple(
        dataclasses.replace(o, radius=o.radius * (1 + delta)) if isinstance(o, Cylinder) else o for o in world.obstacles
    )
    return dataclasses.replace(world, obstacles=obstacles)


def test_build_matches_the_numpy_geometry(client):
    """pybullet's rays against the built meshes agree with the exact numpy ray casting.

    A cylinder is built as a 64-gon lying between the circles of radius r (1 -+ e),
    e = (1 - cos(pi/64)) / (1 + cos(pi/64)) = 6e-4 (0.1 mm at r = 0.2 m), so every pybullet
    range must lie between the numpy ranges of the world with the radii scaled by 1 + e (hit
    sooner) and by 1 - e (hit later). Boxes and walls are exact planes: 1e-9 m."""
    world = World.dense()
    bodies = world.build(client)
    assert len(bodies) == 1 + len(world.obstacles) + 4  # floor, obstacles, walls
    e = (1 - math.cos(math.pi / 64)) / (1 + math.cos(math.pi / 64)) + 1e-9
    fat, thin = _with_radius_offset(world, e), _with_radius_offset(world, -e)
    angles = np.arange(720) * (math.pi / 360)
    for x, y in [(0.0, 0.0), (1.1, 1.1), (-2.0, -0.5), (0.4, 1.6)]:
        fr = np.tile([x, y, 0.172], (len(angles), 1))
        to = fr.copy()
        to[:, 0] += 3.5 * np.cos(angles)
        to[:, 1] += 3.5 * np.sin(angles)
        hits = p.rayTestBatch(fr, to, physicsClientId=client)
        got = np.array([h[2] * 3.5 if h[0] >= 0 else np.inf for h in hits])
        assert np.all(fat.ray_distances(x, y, angles, 3.5) <= got + 1e-9)
        assert np.all(got <= thin.ray_distances(x, y, angles, 3.5) + 1e-9)
    # In the empty world (planes only) the match is exact.
    empty = World.empty()
    cid = p.connect(p.DIRECT)
    try:
        empty.build(cid)
        fr = np.tile([0.3, -0.7, 0.172], (len(angles), 1))
        to = fr.copy()
        to[:, 0] += 3.5 * np.cos(angles)
        to[:, 1] += 3.5 * np.sin(angles)
        hits = p.rayTestBatch(fr, to, physicsClientId=cid)
        got = np.array([h[2] * 3.5 if h[0] >= 0 else np.inf for h in hits])
        want = empty.ray_distances(0.3, -0.7, angles, 3.5)
        assert np.array_equal(np.isfinite(got), np.isfinite(want))
        np.testing.assert_allclose(got[np.isfinite(got)], want[np.isfinite(want)], atol=1e-9)
    finally:
        p.disconnect(physicsClientId=cid)
