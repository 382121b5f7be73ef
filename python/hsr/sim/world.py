"""The arena as data: walls, static obstacles and goals, with exact 2-D geometry in numpy.

A :class:`World` is a square walled arena centred on the origin plus static obstacles
(:class:`Cylinder`, :class:`Box`) and a list of fixed goal positions. Everything the task logic
needs (collision, goal placement) is computed *from this data* in numpy
(:meth:`World.clearance`, :meth:`World.ray_distances`), independent of any simulated sensor;
pybullet only sees the world through :meth:`World.build`, which turns the same data into
static triangle meshes for the sensors to ray-cast or render.

Units: metres and radians; world frame x, y on the floor, z up. The arena's *interior* is
``[-half_size, half_size]^2`` (5 x 5 m by default); the walls are ``wall_thickness`` thick,
outside the interior.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from hsr._checks import finite as _real
from hsr._checks import positive as _positive
from hsr.names import WORLDS

__all__ = ["Cylinder", "Box", "Obstacle", "World"]


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder standing on the floor. Metres."""

    x: float  #: centre, world frame
    y: float
    radius: float
    height: float = 0.5  #: taller than every sensor (laser 0.172 m, camera 0.15 m)

    def __post_init__(self) -> None:
        for name in ("x", "y"):
            object.__setattr__(self, name, _real(getattr(self, name), f"Cylinder.{name}"))
        for name in ("radius", "height"):
            object.__setattr__(self, name, _positive(getattr(self, name), f"Cylinder.{name}"))


@dataclass(frozen=True)
class Box:
    """A box standing on the floor (a short wall piece), rotated by ``yaw`` about z."""

    x: float  #: centre, world frame, metres
    y: float
    half_x: float  #: half extents along the box's own axes, metres
    half_y: float
    yaw: float = 0.0  #: radians, counter-clockwise
    height: float = 0.5

    def __post_init__(self) -> None:
        for name in ("x", "y", "yaw"):
            object.__setattr__(self, name, _real(getattr(self, name), f"Box.{name}"))
        for name in ("half_x", "half_y", "height"):
            object.__setattr__(self, name, _positive(getattr(self, name), f"Box.{name}"))

    def corners(self) -> np.ndarray:
        """(4, 2) corners in the world frame, counter-clockwise."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        local = np.array(
            [
                [-self.half_x, -self.half_y],
                [self.half_x, -self.half_y],
                [self.half_x, self.half_y],
                [-self.half_x, self.half_y],
            ]
        )
        return local @ np.array([[c, s], [-s, c]]) + (self.x, self.y)


Obstacle = Cylinder | Box


@dataclass(frozen=True)
class World:
    """A walled square arena with static obstacles and fixed goals.

    Validation (``ValueError`` naming the field): every goal lies inside the arena's interior
    with a clearance of at least ``goal_clearance`` to every obstacle and wall surface, the start
    inside it with at least ``start_clearance`` (:meth:`check_position`); goals are at
    least ``min_goal_spacing`` apart (so reaching one never reaches another) and at least
    ``min_goal_spacing`` from the start; at least two goals (a reached goal is replaced by a
    different one).
    """

    name: str
    obstacles: tuple[Obstacle, ...]
    goals: tuple[tuple[float, float], ...]
    half_size: float = 2.5  #: the interior is [-half_size, half_size]^2, metres (5 x 5 m)
    wall_thickness: float = 0.15  #: metres, outside the interior
    wall_height: float = 0.5  #: metres
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: x, y (m), yaw (rad) at reset
    goal_clearance: float = 0.3  #: minimum clearance of a goal, metres
    min_goal_spacing: float = 0.4  #: minimum distance between goals (and from the start), m
    start_clearance: float = 0.5  #: minimum clearance of the start position, metres
    _geometry: dict = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise TypeError(f"name must be a str, got {type(self.name).__name__}")
        obstacles = tuple(self.obstacles)
        for i, o in enumerate(obstacles):
            if not isinstance(o, (Cylinder, Box)):
                raise TypeError(f"obstacles[{i}] must be a Cylinder or a Box, got {type(o).__name__}")
        object.__setattr__(self, "obstacles", obstacles)
        for name in (
            "half_size",
            "wall_thickness",
            "wall_height",
            "goal_clearance",
            "min_goal_spacing",
            "start_clearance",
        ):
            object.__setattr__(self, name, _positive(getattr(self, name), name))
        try:
            goals = np.asarray(self.goals, dtype=np.float64)
            start = np.asarray(self.start, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise TypeError(f"goals and start must be sequences of numbers: {e}") from None
        if goals.ndim != 2 or goals.shape[1] != 2 or len(goals) < 2:
            raise ValueError(f"goals must be a sequence of at least two (x, y) pairs, got shape {goals.shape}")
        if start.shape != (3,) or not np.all(np.isfinite(start)):
            raise ValueError(f"start must be a finite (x, y, yaw), got {self.start!r}")
        if not np.all(np.isfinite(goals)):
            raise ValueError("goals must be finite")
        object.__setattr__(self, "goals", tuple((float(x), float(y)) for x, y in goals))
        object.__setattr__(self, "start", tuple(float(v) for v in start))
        object.__setattr__(self, "_geometry", self._make_geometry())

        for i, (x, y) in enumerate(self.goals):
            self.check_position(x, y, f"goals[{i}]", self.goal_clearance, "goal_clearance")
        gap = np.hypot(*(goals[:, None, :] - goals[None, :, :]).transpose(2, 0, 1))
        np.fill_diagonal(gap, np.inf)
        i, j = np.unravel_index(np.argmin(gap), gap.shape)
        if gap[i, j] < self.min_goal_spacing:
            raise ValueError(
                f"goals[{i}] and goals[{j}] are {gap[i, j]:.3f} m apart, "
                f"below min_goal_spacing = {self.min_goal_spacing} m"
            )
        from_start = np.hypot(goals[:, 0] - start[0], goals[:, 1] - start[1])
        for i in np.flatnonzero(from_start < self.min_goal_spacing):
            raise ValueError(f"goals[{i}] is {from_start[i]:.3f} m from the start, below min_goal_spacing")
        self.check_position(self.start[0], self.start[1], "start", self.start_clearance, "start_clearance")

    # ---------------------------------------------------------------- geometry

    @property
    def walls(self) -> tuple[Box, ...]:
        """The four walls as boxes: inner faces at +-half_size, corners overlapping."""
        h, t = self.half_size, self.wall_thickness
        o, L = h + t / 2, h + t
        return (
            Box(o, 0.0, t / 2, L, 0.0, self.wall_height),
            Box(-o, 0.0, t / 2, L, 0.0, self.wall_height),
            Box(0.0, o, L, t / 2, 0.0, self.wall_height),
            Box(0.0, -o, L, t / 2, 0.0, self.wall_height),
        )

    @property
    def diagonal(self) -> float:
        """Length of the interior's diagonal, metres (the largest possible goal distance)."""
        return 2.0 * math.sqrt(2.0) * self.half_size

    @property
    def goal_array(self) -> np.ndarray:
        """(n_goals, 2) float64 copy of the goals."""
        return np.array(self.goals, dtype=np.float64)

    def _make_geometry(self) -> dict:
        cyl = [o for o in self.obstacles if isinstance(o, Cylinder)]
        boxes = [o for o in self.obstacles if isinstance(o, Box)] + list(self.walls)
        return {
            "box_rows": tuple((b.x, b.y, math.cos(b.yaw), math.sin(b.yaw), b.half_x, b.half_y) for b in boxes),
            "cyl_rows": tuple((c.x, c.y, c.radius) for c in cyl),
            "cx": np.array([c.x for c in cyl]),
            "cy": np.array([c.y for c in cyl]),
            "cr": np.array([c.radius for c in cyl]),
            "bx": np.array([b.x for b in boxes]),
            "by": np.array([b.y for b in boxes]),
            "bc": np.array([math.cos(b.yaw) for b in boxes]),
            "bs": np.array([math.sin(b.yaw) for b in boxes]),
            "bhx": np.array([b.half_x for b in boxes]),
            "bhy": np.array([b.half_y for b in boxes]),
        }

    def clearance(self, x, y):
        """Exact 2-D distance from (x, y) to the nearest obstacle or wall surface, metres.

        Negative inside an obstacle or a wall (minus the depth of penetration). ``x``, ``y``:
        numbers or broadcastable arrays; returns a float for scalars, an array otherwise.
        Obstacles are treated as infinite prisms: every obstacle is taller than the robot
        (0.19 m), so a point's clearance is its footprint's.
        """
        g = self._geometry
        px = np.asarray(x, dtype=np.float64)
        py = np.asarray(y, dtype=np.float64)
        scalar = px.ndim == 0 and py.ndim == 0
        px, py = np.broadcast_arrays(px, py)
        px, py = px[..., None], py[..., None]
        dx, dy = px - g["bx"], py - g["by"]
        # The point in each box's own frame; signed distance to an axis-aligned rectangle.
        ax = np.abs(g["bc"] * dx + g["bs"] * dy) - g["bhx"]
        ay = np.abs(g["bc"] * dy - g["bs"] * dx) - g["bhy"]
        outside = np.hypot(np.maximum(ax, 0.0), np.maximum(ay, 0.0))
        inside = np.minimum(np.maximum(ax, ay), 0.0)
        d = (outside + inside).min(axis=-1)
        if g["cx"].size:
            dc = np.hypot(px - g["cx"], py - g["cy"]) - g["cr"]
            d = np.minimum(d, dc.min(axis=-1))
        return float(d) if scalar else d

    def clearance_at(self, x: float, y: float) -> float:
        """:meth:`clearance` of one point, in plain Python: a few microseconds instead of the
        tens that numpy's per-call overhead costs on arrays of a dozen obstacles (the
        environment calls it every step). Same formulas, same result."""
        best = math.inf
        for bx, by, c, s, hx, hy in self._geometry["box_rows"]:
            dx, dy = x - bx, y - by
            ax = abs(c * dx + s * dy) - hx
            ay = abs(c * dy - s * dx) - hy
            if ax > 0.0 or ay > 0.0:
                d = math.hypot(max(ax, 0.0), max(ay, 0.0))
            else:
                d = max(ax, ay)
            if d < best:
                best = d
        for cx, cy, r in self._geometry["cyl_rows"]:
            d = math.hypot(x - cx, y - cy) - r
            if d < best:
                best = d
        return best

    def check_position(self, x: float, y: float, name: str, min_clearance: float, rule: str) -> float:
        """The clearance (:meth:`clearance_at`, metres) of a position the robot or a goal is
        placed at, or a ValueError naming ``name``: outside the arena's interior (``|x|`` or
        ``|y|`` not below ``half_size``: beyond the walls the clearance is positive again, so
        the clearance alone would accept it), or a clearance below ``min_clearance`` (inside an
        obstacle it is negative); ``rule`` names the setting ``min_clearance`` comes from."""
        h = self.half_size
        if not (abs(x) < h and abs(y) < h):  # also NaN
            raise ValueError(
                f"{name} is outside the arena at ({x:g}, {y:g}): |x| and |y| must be below half_size = {h:g} m"
            )
        c = self.clearance_at(x, y)
        if c < min_clearance:
            raise ValueError(f"{name} has clearance {c:.3f} m at ({x:g}, {y:g}), below {rule} = {min_clearance:g} m")
        return c

    def ray_distances(self, x: float, y: float, angles, max_range: float = math.inf) -> np.ndarray:
        """Exact 2-D ray casting from (x, y): distance to the first surface along each world
        angle (radians), +inf when nothing is hit within ``max_range``. The ground truth the
        sensor tests compare pybullet's ray casts with (all obstacles are taller than the
        sensors, so a horizontal ray sees the footprints).
        """
        g = self._geometry
        a = np.asarray(angles, dtype=np.float64)
        ux, uy = np.cos(a)[..., None], np.sin(a)[..., None]
        best = np.full(a.shape, np.inf)
        if g["cx"].size:
            # |o + t u - c|^2 = r^2: t = -b - sqrt(b^2 - k), b = u.(o - c), k = |o - c|^2 - r^2
            ox, oy = x - g["cx"], y - g["cy"]
            b = ux * ox + uy * oy
            k = ox * ox + oy * oy - g["cr"] ** 2
            disc = b * b - k
            with np.errstate(invalid="ignore"):
                root = np.sqrt(disc)
                t = np.where(k > 0, -b - root, -b + root)  # from inside a cylinder: the exit
            t = np.where((disc >= 0) & (t >= 0), t, np.inf)
            best = np.minimum(best, t.min(axis=-1))
        # Slab test in each box's frame.
        ox, oy = x - g["bx"], y - g["by"]
        lx, ly = g["bc"] * ox + g["bs"] * oy, g["bc"] * oy - g["bs"] * ox
        dx, dy = g["bc"] * ux + g["bs"] * uy, g["bc"] * uy - g["bs"] * ux
        with np.errstate(divide="ignore", invalid="ignore"):
            t1x, t2x = (-g["bhx"] - lx) / dx, (g["bhx"] - lx) / dx
            t1y, t2y = (-g["bhy"] - ly) / dy, (g["bhy"] - ly) / dy
        # A ray parallel to a slab: inside it for all t, or never.
        inx = np.abs(lx) <= g["bhx"]
        iny = np.abs(ly) <= g["bhy"]
        tminx = np.where(dx == 0, np.where(inx, -np.inf, np.inf), np.minimum(t1x, t2x))
        tmaxx = np.where(dx == 0, np.where(inx, np.inf, -np.inf), np.maximum(t1x, t2x))
        tminy = np.where(dy == 0, np.where(iny, -np.inf, np.inf), np.minimum(t1y, t2y))
        tmaxy = np.where(dy == 0, np.where(iny, np.inf, -np.inf), np.maximum(t1y, t2y))
        tin, tout = np.maximum(tminx, tminy), np.minimum(tmaxx, tmaxy)
        t = np.where(tin >= 0, tin, tout)  # from inside a box: where the ray leaves it
        t = np.where((tin <= tout) & (t >= 0), t, np.inf)
        best = np.minimum(best, t.min(axis=-1))
        return np.where(best <= max_range, best, np.inf)

    def goal_distances(self) -> np.ndarray:
        """(n_goals,) straight-line distance of each goal from the start, metres."""
        g = self.goal_array
        return np.hypot(g[:, 0] - self.start[0], g[:, 1] - self.start[1])

    # ---------------------------------------------------------------- pybullet

    def build(self, client: int, visual: bool = False, cylinder_segments: int = 64) -> list[int]:
        """Create the floor, walls and obstacles as static bodies in pybullet client ``client``.

        Every solid is a static triangle mesh (a prism over its footprint with a top cap):
        Bullet ray-casts a triangle mesh several times faster than its convex primitives
        (measured: 360 rays 0.23 ms against meshes, 1.1 ms against box/cylinder shapes). A
        cylinder is a prism over a regular ``cylinder_segments``-gon whose vertex radius is
        ``2r / (1 + cos(pi/n))``, so its surface lies within ``+-r (1 - cos(pi/n)) /
        (1 + cos(pi/n))`` of the true circle (0.09 mm for r = 0.15 m, n = 64): far below the
        sensors' noise, and the numpy geometry above stays exact. ``visual``: also create
        visual shapes (needed by the ``render`` camera backend only). Returns the body ids.
        """
        import pybullet as p

        if isinstance(cylinder_segments, bool) or not isinstance(cylinder_segments, (int, np.integer)):
            raise TypeError(f"cylinder_segments must be an int, got {type(cylinder_segments).__name__}")
        if cylinder_segments < 8:
            raise ValueError(f"cylinder_segments must be >= 8, got {cylinder_segments}")
        n = int(cylinder_segments)
        bodies = []

        def add(vertices: np.ndarray, indices: list[int]) -> None:
            v, idx = _mesh_lists(vertices, indices)
            col = p.createCollisionShape(p.GEOM_MESH, vertices=v, indices=idx, physicsClientId=client)
            vis = -1
            if visual:
                vis = p.createVisualShape(p.GEOM_MESH, vertices=v, indices=idx, physicsClientId=client)
            bodies.append(p.createMultiBody(0, col, vis, [0, 0, 0], physicsClientId=client))

        # The floor: the camera sees it below the horizon (the height band drops it).
        e = self.half_size + self.wall_thickness
        add(np.array([[-e, -e, 0], [e, -e, 0], [e, e, 0], [-e, e, 0]], float), [0, 1, 2, 0, 2, 3])
        for o in self.obstacles + self.walls:
            if isinstance(o, Cylinder):
                k = np.arange(n) * (2 * math.pi / n)
                rv = 2 * o.radius / (1 + math.cos(math.pi / n))
                footprint = np.stack([o.x + rv * np.cos(k), o.y + rv * np.sin(k)], axis=1)
            else:
                footprint = o.corners()
            add(*_prism(footprint, o.height))
        return bodies

    # ---------------------------------------------------------------- data

    def to_dict(self) -> dict:
        """Plain data (JSON-ready): obstacles tagged with ``"type"``."""
        d = {k: v for k, v in asdict(self).items() if not k.startswith("_")}
        d["obstacles"] = [dict(asdict(o), type=type(o).__name__) for o in self.obstacles]
        d["goals"] = [list(g) for g in self.goals]
        d["start"] = list(self.start)
        return d

    @classmethod
    def from_dict(cls, data: dict) -> World:
        """Inverse of :meth:`to_dict`."""
        if not isinstance(data, dict):
            raise TypeError(f"data must be a dict, got {type(data).__name__}")
        d = dict(data)
        kinds = {"Cylinder": Cylinder, "Box": Box}
        obstacles = []
        for i, o in enumerate(d.pop("obstacles", ())):
            o = dict(o)
            kind = o.pop("type", None)
            if kind not in kinds:
                raise ValueError(f"obstacles[{i}].type must be 'Cylinder' or 'Box', got {kind!r}")
            obstacles.append(kinds[kind](**o))
        d["goals"] = tuple(tuple(g) for g in d["goals"])
        if "start" in d:
            d["start"] = tuple(d["start"])
        return cls(obstacles=tuple(obstacles), **d)

    # ---------------------------------------------------------------- files

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> World:
        """A world file (docs/sim.md, "World files"): JSON (``.json``) or YAML (``.yaml``,
        ``.yml``; needs PyYAML). Errors (ValueError, TypeError) start with the path and name
        the field, e.g. ``boxes[2].size: must be 3 positive numbers``."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"world file {path}: no such file")
        text = path.read_text()
        try:
            if path.suffix in (".yaml", ".yml"):
                try:
                    import yaml
                except ImportError:
                    raise ValueError(
                        "YAML world files need PyYAML (pip install pyyaml); or write the world as JSON"
                    ) from None
                data = yaml.safe_load(text)
            elif path.suffix == ".json":
                data = json.loads(text)
            else:
                raise ValueError("a world file ends in .json, .yaml or .yml")
        except ValueError as e:  # json.JSONDecodeError and yaml.YAMLError's message
            raise ValueError(f"world file {path}: {e}") from None
        except Exception as e:  # yaml.YAMLError
            raise ValueError(f"world file {path}: not valid YAML: {e}") from None
        try:
            return cls(**_world_fields(data, path.stem))
        except (TypeError, ValueError) as e:
            raise type(e)(f"world file {path}: {e}") from None

    @classmethod
    def load(cls, world: str | os.PathLike) -> World:
        """A built-in world by name (:meth:`named`) or a world file by path."""
        if isinstance(world, str) and world in WORLDS:
            return cls.named(world)
        if isinstance(world, str) and not world.endswith((".json", ".yaml", ".yml")):
            raise ValueError(f"world must be one of {WORLDS} or a .json/.yaml world file, got {world!r}")
        return cls.from_file(world)

    # ---------------------------------------------------------------- factories

    @classmethod
    def named(cls, name: str) -> World:
        """One of the built-in arenas by name: ``"stage"``, ``"empty"`` or ``"dense"``."""
        if name not in WORLDS:
            raise ValueError(f"world must be one of {WORLDS}, got {name!r}")
        return getattr(cls, name)()

    @classmethod
    def stage(cls) -> World:
        """TurtleBot3-stage-like: four cylinders (stage 2) and four short wall pieces (stage 4)
        in the 5 x 5 m arena; 16 goals from 0.6 m to 3.0 m from the start."""
        obstacles = (
            Cylinder(1.1, 1.1, 0.15),
            Cylinder(-1.1, 1.1, 0.15),
            Cylinder(1.1, -1.1, 0.15),
            Cylinder(-1.1, -1.1, 0.15),
            Box(0.0, 1.9, 0.6, 0.075),
            Box(1.9, 0.0, 0.075, 0.6),
            Box(-1.6, -0.1, 0.4, 0.075, math.pi / 4),
            Box(0.2, -1.8, 0.1, 0.35),
        )
        return cls("stage", obstacles, _STAGE_GOALS)

    @classmethod
    def empty(cls) -> World:
        """The bare 5 x 5 m arena (walls only), with the stage world's 16 goals."""
        return cls("empty", (), _STAGE_GOALS)

    @classmethod
    def dense(cls) -> World:
        """A cluttered arena: 10 cylinders and 6 wall pieces; 16 goals from 0.6 m to 3.0 m."""
        obstacles = (
            Cylinder(0.8, 0.6, 0.12),
            Cylinder(-0.7, 0.7, 0.15),
            Cylinder(0.6, -0.8, 0.15),
            Cylinder(-0.8, -0.6, 0.12),
            Cylinder(1.6, 1.6, 0.2),
            Cylinder(-1.6, 1.7, 0.15),
            Cylinder(1.7, -1.5, 0.15),
            Cylinder(-1.5, -1.6, 0.2),
            Cylinder(0.0, 1.3, 0.1),
            Cylinder(0.05, -1.5, 0.1),
            Box(1.5, 0.1, 0.075, 0.45),
            Box(-1.5, 0.0, 0.075, 0.45),
            Box(0.9, 2.0, 0.4, 0.075),
            Box(-0.8, -2.0, 0.4, 0.075),
            Box(2.0, -0.8, 0.3, 0.075, math.pi / 4),
            Box(-2.0, 0.9, 0.3, 0.075, -math.pi / 4),
        )
        return cls("dense", obstacles, _DENSE_GOALS)


#: the vertex and index lists handed to pybullet, by a hash of the mesh (see _mesh_lists)
_MESH_LISTS: dict[str, tuple[list, list]] = {}


def _mesh_lists(vertices: np.ndarray, indices: list[int]) -> tuple[list, list]:
    """The mesh as the Python lists pybullet takes, the same list objects for the same mesh.

    pybullet's createCollisionShape/createVisualShape keep two references to the ``vertices``
    list, to each vertex in it and to the ``indices`` list on every call and never release
    them (measured with sys.getrefcount: +2 per call), so fresh lists per build leaked about
    25 KB per cylinder, ~140-280 KB per environment. Handing over the same objects for the
    same mesh bounds that to one copy per distinct solid in the process: the leaked references
    then point at lists this cache keeps alive anyway."""
    import hashlib

    v = np.ascontiguousarray(vertices, dtype=np.float64)
    idx = np.ascontiguousarray(indices, dtype=np.int64)
    key = hashlib.sha256(v.tobytes() + b"|" + idx.tobytes()).hexdigest()
    hit = _MESH_LISTS.get(key)
    if hit is None:
        hit = _MESH_LISTS[key] = (v.tolist(), idx.tolist())
    return hit


_FILE_KEYS = ("name", "arena", "walls", "boxes", "cylinders", "goals", "start")
_ARENA_KEYS = {"size": "half_size", "wall_thickness": "wall_thickness", "wall_height": "wall_height"}


def _numbers(value, n: int, name: str, positive: bool = False) -> tuple[float, ...]:
    """``value`` as ``n`` finite (and positive) numbers, or a ValueError naming ``name``."""
    what = f"{n} {'positive' if positive else 'finite'} number{'s' if n > 1 else ''}"
    seq = value if isinstance(value, (list, tuple)) else [value]
    if len(seq) != n or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in seq):
        raise ValueError(f"{name}: must be {what}, got {value!r}")
    out = tuple(float(v) for v in seq)
    if not all(math.isfinite(v) and (v > 0 or not positive) for v in out):
        raise ValueError(f"{name}: must be {what}, got {value!r}")
    return out


def _entries(data: dict, key: str, allowed: dict[str, bool]) -> list[dict]:
    """The list ``data[key]`` of mappings with only ``allowed`` keys (name -> required)."""
    items = data.get(key, [])
    if not isinstance(items, list):
        raise ValueError(f"{key}: must be a list, got {type(items).__name__}")
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise ValueError(f"{key}[{i}]: must be a mapping, got {item!r}")
        for k in item:
            if k not in allowed:
                raise ValueError(f"{key}[{i}].{k}: unknown field (fields: {', '.join(allowed)})")
        for k, required in allowed.items():
            if required and k not in item:
                raise ValueError(f"{key}[{i}].{k}: missing")
    return items


def _world_fields(data, default_name: str) -> dict:
    """A world file's content -> :class:`World` arguments (the format of docs/sim.md)."""
    if not isinstance(data, dict):
        raise ValueError(f"must hold a mapping with {', '.join(_FILE_KEYS)}, got {type(data).__name__}")
    for k in data:
        if k not in _FILE_KEYS:
            raise ValueError(f"{k}: unknown field (fields: {', '.join(_FILE_KEYS)})")
    name = data.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise ValueError(f"name: must be a non-empty string, got {name!r}")
    out: dict = {"name": name}
    arena = data.get("arena", {})
    if not isinstance(arena, dict):
        raise ValueError(f"arena: must be a mapping, got {arena!r}")
    for k, v in arena.items():
        if k not in _ARENA_KEYS:
            raise ValueError(f"arena.{k}: unknown field (fields: {', '.join(_ARENA_KEYS)})")
        (x,) = _numbers(v, 1, f"arena.{k}", positive=True)
        out[_ARENA_KEYS[k]] = x / 2 if k == "size" else x
    obstacles: list = []
    for i, w in enumerate(_entries(data, "walls", {"from": True, "to": True, "thickness": False, "height": False})):
        a = np.array(_numbers(w["from"], 2, f"walls[{i}].from"))
        b = np.array(_numbers(w["to"], 2, f"walls[{i}].to"))
        (t,) = _numbers(w.get("thickness", 0.1), 1, f"walls[{i}].thickness", positive=True)
        (h,) = _numbers(w.get("height", 0.5), 1, f"walls[{i}].height", positive=True)
        length = float(np.hypot(*(b - a)))
        if length <= 0:
            raise ValueError(f"walls[{i}]: from and to must differ")
        c = (a + b) / 2
        obstacles.append(Box(c[0], c[1], length / 2, t / 2, math.atan2(b[1] - a[1], b[0] - a[0]), h))
    for i, b in enumerate(_entries(data, "boxes", {"center": True, "size": True, "yaw": False})):
        cx, cy = _numbers(b["center"], 2, f"boxes[{i}].center")
        sx, sy, sz = _numbers(b["size"], 3, f"boxes[{i}].size", positive=True)
        (yaw,) = _numbers(b.get("yaw", 0.0), 1, f"boxes[{i}].yaw")
        obstacles.append(Box(cx, cy, sx / 2, sy / 2, yaw, sz))
    for i, c in enumerate(_entries(data, "cylinders", {"center": True, "radius": True, "height": False})):
        cx, cy = _numbers(c["center"], 2, f"cylinders[{i}].center")
        (r,) = _numbers(c["radius"], 1, f"cylinders[{i}].radius", positive=True)
        (h,) = _numbers(c.get("height", 0.5), 1, f"cylinders[{i}].height", positive=True)
        obstacles.append(Cylinder(cx, cy, r, h))
    out["obstacles"] = tuple(obstacles)
    goals = data.get("goals")
    if not isinstance(goals, list) or len(goals) < 2:
        raise ValueError(f"goals: must be a list of at least two [x, y], got {goals!r}")
    out["goals"] = tuple(_numbers(g, 2, f"goals[{i}]") for i, g in enumerate(goals))
    if "start" in data:
        out["start"] = _numbers(data["start"], 3, "start")
    return out


def _prism(footprint: np.ndarray, height: float) -> tuple[np.ndarray, list[int]]:
    """Vertical prism over a convex counter-clockwise footprint: side walls and a top cap."""
    n = len(footprint)
    v = np.zeros((2 * n, 3))
    v[:n, :2] = footprint
    v[n:, :2] = footprint
    v[n:, 2] = height
    idx = []
    for i in range(n):
        j = (i + 1) % n
        idx += [i, j, n + j, i, n + j, n + i]
    for i in range(1, n - 1):  # top cap, a fan
        idx += [n, n + i, n + i + 1]
    return v, idx


_STAGE_GOALS = (
    (0.6, 0.0),
    (0.0, -0.7),
    (-0.8, 0.3),
    (0.5, 0.9),
    (1.2, 0.3),
    (-0.4, -1.2),
    (-0.9, -0.45),
    (0.9, -1.6),
    (-0.3, 1.5),
    (1.7, 1.0),
    (-1.9, 1.1),
    (-1.9, -1.7),
    (2.0, -1.3),
    (1.0, 2.1),
    (-1.2, 2.1),
    (2.1, 2.1),
)

_DENSE_GOALS = (
    (0.6, 0.0),
    (0.0, -0.7),
    (-0.6, -0.1),
    (0.1, 0.75),
    (1.0, -0.3),
    (-1.0, 0.1),
    (1.1, 1.1),
    (-1.1, -1.1),
    (-1.1, 1.2),
    (1.2, -1.2),
    (0.4, 1.6),
    (-0.5, 1.8),
    (2.0, 0.6),
    (-2.0, -0.5),
    (0.6, -2.0),
    (2.1, 2.1),
)
