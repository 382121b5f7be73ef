"""``hsr.Planner``: a trained policy as a robot's planner: 24 ranges and a goal in, a velocity
command out (docs/planner.md).

    planner = hsr.Planner.load("laser")          # a shipped name, a policy file, or an .onnx file
    cmd = planner.step(ranges, odometry_pose, goal_xy, scan_age=age)
    robot.drive(cmd.linear, cmd.angular)         # cmd.stop says why, when it is a stop

The observation is :func:`hsr.observation.build_observation`, the environment's own; what a
policy needs to be driven (its slot count and angles, range and goal-distance scales, the
actions' velocities, the control period, the goal radius) is its :class:`PolicyContract`, read
from the policy file's meta (defaults: the values the shipped policies were trained with) or
from an exported file's metadata (``hsr export``).

Importing this module imports neither torch nor the simulator: a planner made from an .onnx
file runs on onnxruntime alone; a policy file (.pt) loads torch when it is loaded.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import NamedTuple

import numpy as np

from hsr._checks import as_float, as_int, nonnegative, positive
from hsr.layout import DEFAULT_PLANNER
from hsr.names import CAMERAS, WORLDS
from hsr.observation import OBSERVATION_LAYOUT, TRAINED_GOAL_DISTANCE_SCALE, build_observation, goal_geometry

__all__ = [
    "Planner",
    "PolicyContract",
    "Command",
    "Commands",
    "STOP_REASONS",
    "STOP_INDEX",
    "DEFAULT_MAX_SCAN_AGE",
    "ONNX_FORMAT",
]

#: Why :meth:`Planner.step` stops the robot (``Command.stop``): the goal is within the goal
#: radius; the scan is older than ``max_scan_age``; it does not hold one range per slot; it
#: holds NaN (every slot is an input of the policy).
STOP_REASONS = ("goal_reached", "stale_scan", "scan_size", "scan_nan")
#: ``Command.index`` of a stop (no action of the policy)
STOP_INDEX = -1
#: Seconds: a scan older than this stops the robot. 2.5 control periods of 0.2 s: one scan
#: missed at 5 Hz (the LDS-01 laser) is driven through, two are not.
DEFAULT_MAX_SCAN_AGE = 0.5
#: The ``hsr.format`` value of an exported ONNX file's metadata (``hsr export``).
ONNX_FORMAT = "hsr-planner-onnx"
#: Metadata keys of an exported ONNX file.
ONNX_KEYS = ("hsr.format", "hsr.version", "hsr.contract", "hsr.meta", "hsr.weights_sha256")
ONNX_VERSION = 1


class Command(NamedTuple):
    """One velocity command: the policy's action ``index`` with its velocities, or a stop
    (``index`` = :data:`STOP_INDEX`, zero velocities, ``stop`` one of :data:`STOP_REASONS` and
    ``detail`` a sentence saying what was wrong)."""

    index: int
    linear: float  #: m/s, forward
    angular: float  #: rad/s, counter-clockwise (positive: left)
    stop: str | None = None
    detail: str = ""


class Commands(NamedTuple):
    """:meth:`Planner.act_batch`'s commands: one row per observation."""

    index: np.ndarray  #: (N,) int64
    linear: np.ndarray  #: (N,) float64, m/s
    angular: np.ndarray  #: (N,) float64, rad/s


def _floats(values, name: str) -> tuple[float, ...]:
    try:
        out = tuple(float(as_float(v, f"{name}[{i}]")) for i, v in enumerate(values))
    except TypeError as e:
        raise TypeError(f"{name} must be a sequence of numbers ({e})") from None
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{name} must hold finite numbers, got {list(out)}")
    return out


@dataclass(frozen=True)
class PolicyContract:
    """What a policy needs to be driven: its observation and its actions. Metres, seconds,
    radians. Built from a policy file (:meth:`from_policy_file`), an environment
    (:meth:`from_env`: what a policy trained there reads) or an exported file's metadata
    (:meth:`from_dict`)."""

    #: the observation's name (:data:`hsr.observation.OBSERVATION_LAYOUT`)
    observation_layout: str
    #: ranges per observation (the planner's slots)
    n_slots: int
    #: ranges are divided by this (no return, +inf, reads 1)
    range_max: float
    #: the goal distance is divided by this (in the simulator: the arena's diagonal)
    goal_distance_scale: float
    #: m/s, the same for every action
    linear_velocity: float
    #: rad/s, one per action (index 0 first)
    angular_velocities: tuple[float, ...]
    #: seconds: each action was held this long in training (the planner's step period)
    control_period: float
    #: metres: a goal closer than this counted as reached in training
    goal_radius: float
    #: radians in (-pi, pi], slot 0 first: where each range is read (None: not known)
    slot_angles: tuple[float, ...] | None
    #: the sensor it was trained on (None: not known)
    sensor: str | None

    def __post_init__(self) -> None:
        if not isinstance(self.observation_layout, str):
            raise TypeError("observation_layout must be a str")
        object.__setattr__(self, "n_slots", as_int(self.n_slots, "n_slots", 1))
        for name in ("range_max", "goal_distance_scale", "control_period", "goal_radius"):
            object.__setattr__(self, name, positive(getattr(self, name), name))
        object.__setattr__(self, "linear_velocity", _floats([self.linear_velocity], "linear_velocity")[0])
        w = _floats(self.angular_velocities, "angular_velocities")
        if not w:
            raise ValueError("angular_velocities must hold at least one action")
        object.__setattr__(self, "angular_velocities", w)
        if self.slot_angles is not None:
            a = _floats(self.slot_angles, "slot_angles")
            if len(a) != self.n_slots:
                raise ValueError(f"slot_angles must hold n_slots ({self.n_slots}) angles, got {len(a)}")
            object.__setattr__(self, "slot_angles", a)
        if self.sensor is not None and not isinstance(self.sensor, str):
            raise TypeError("sensor must be a str or None")

    @property
    def obs_dim(self) -> int:
        """Values per observation: the ranges, the heading and the distance."""
        return self.n_slots + 2

    @property
    def n_actions(self) -> int:
        return len(self.angular_velocities)

    def to_dict(self) -> dict:
        """JSON-ready (lists for tuples); :meth:`from_dict` reads it back."""
        d = asdict(self)
        d["angular_velocities"] = list(self.angular_velocities)
        d["slot_angles"] = None if self.slot_angles is None else list(self.slot_angles)
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> PolicyContract:
        """From :meth:`to_dict`'s dict; ValueError naming missing or unknown fields."""
        if not isinstance(d, Mapping):
            raise TypeError(f"a policy contract must be a dict, got {type(d).__name__}")
        names = {f.name for f in fields(cls)}
        missing, unknown = names - set(d), set(d) - names
        if missing or unknown:
            raise ValueError(f"policy contract: missing fields {sorted(missing)}, unknown fields {sorted(unknown)}")
        return cls(**d)

    @classmethod
    def from_env(cls, env) -> PolicyContract:
        """The contract of a policy trained in ``env`` (a :class:`hsr.sim.NavEnv`): what its
        observations and actions are. ``to_dict()`` of it is what a policy's meta records."""
        u = getattr(env, "unwrapped", env)
        return cls(
            observation_layout=u.observation_layout,
            n_slots=len(u.slot_angles),
            range_max=u.range_max,
            goal_distance_scale=u.goal_distance_scale,
            linear_velocity=u.robot.linear_velocity,
            angular_velocities=u.robot.angular_velocities,
            control_period=u.robot.dt,
            goal_radius=u.goal_radius,
            slot_angles=tuple(float(a) for a in u.slot_angles),
            sensor=u.sensor,
        )

    @classmethod
    def from_policy_file(cls, blob: Mapping, where: object, goal_distance_scale: float | None = None) -> PolicyContract:
        """From a policy file's contents (:func:`hsr.rl.policy.load_policy_file`): the fields
        its meta records, the others the values the shipped policies were trained with (the
        simulator's defaults: ``NavEnvConfig()``, ``RobotConfig()``; the goal-distance scale
        :data:`~hsr.observation.TRAINED_GOAL_DISTANCE_SCALE` for a policy trained on a
        built-in world). ``goal_distance_scale`` overrides the meta's (a policy trained on a
        world file records none). ValueError naming ``where`` when the file's observation
        is not the one this planner builds."""
        from hsr.sim.env import NavEnvConfig  # the simulator's defaults: the training's

        meta = dict(blob["meta"])
        layout, obs_dim, n_actions = blob["observation_layout"], int(blob["obs_dim"]), int(blob["n_actions"])
        if layout != OBSERVATION_LAYOUT:
            raise ValueError(f"policy {where} reads observations {layout!r}; hsr.Planner builds {OBSERVATION_LAYOUT!r}")
        n_slots = DEFAULT_PLANNER.n_total  # the layout's "24 ranges"
        if obs_dim != n_slots + 2:
            raise ValueError(
                f"policy {where} takes observations of size {obs_dim}; {OBSERVATION_LAYOUT!r} with "
                f"{n_slots} slots has size {n_slots + 2}"
            )
        env = NavEnvConfig()
        if goal_distance_scale is not None:
            scale = positive(goal_distance_scale, "goal_distance_scale")
        elif "goal_distance_scale" in meta:
            scale = meta["goal_distance_scale"]
        elif meta.get("world", "stage") in WORLDS:
            scale = TRAINED_GOAL_DISTANCE_SCALE
        else:
            raise ValueError(
                f"policy {where} was trained on the world {meta['world']!r} and records no goal-distance "
                "scale: pass goal_distance_scale (that world's diagonal, metres)"
            )
        contract = cls(
            observation_layout=layout,
            n_slots=n_slots,
            range_max=meta.get("range_max", env.laser.range_max),
            goal_distance_scale=scale,
            linear_velocity=meta.get("linear_velocity", env.robot.linear_velocity),
            angular_velocities=meta.get("angular_velocities", env.robot.angular_velocities),
            control_period=meta.get("control_period", env.robot.dt),
            goal_radius=meta.get("goal_radius", env.goal_radius),
            slot_angles=meta.get("slot_angles", _trained_slot_angles(meta, n_slots)),
            sensor=meta.get("sensor"),
        )
        if contract.n_actions != n_actions:
            raise ValueError(
                f"policy {where} has {n_actions} actions but {contract.n_actions} angular velocities "
                f"{list(contract.angular_velocities)}"
            )
        return contract


def _trained_slot_angles(meta: Mapping, n_slots: int) -> tuple[float, ...] | None:
    """The slot angles a policy was trained on, from its sensor and layout: the laser's beams
    (the aligned layout's slots are defined as those), or the camera layout's slots."""
    from hsr.layout import make_layout

    sensor = meta.get("sensor")
    if sensor == "laser":
        layout, fov = "aligned", 360.0
    elif sensor in CAMERAS and "layout" in meta:
        layout, fov = meta["layout"], 360.0 if sensor == "camera360" else float(sensor[len("camera") :])
    else:
        return None
    return tuple(float(a) for a in make_layout(layout, fov, n_total=n_slots).slot_angles)


def _finite_number(value: object, name: str) -> float:
    v = as_float(value, name)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {v}")
    return v


def _point(value: object, n: int, name: str, what: str) -> tuple[float, ...]:
    """``value`` as ``n`` finite floats, else a TypeError/ValueError naming ``name``."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be {what}, got {type(value).__name__}") from None
    if a.shape != (n,):
        raise ValueError(f"{name} must be {what}, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    return tuple(float(v) for v in a)


class Planner:
    """A policy's greedy action for the observation of 24 ranges and a goal, as a command.

    Made by :meth:`load`. ``act`` / ``act_batch`` take the goal as distance and heading;
    ``step`` takes the robot's odometry pose and the goal in the odometry frame, and stops
    the robot (zero velocities, ``Command.stop`` the reason) at the goal or on a bad scan.

    Args:
        q_values: observations (N, obs_dim) float32 -> Q-values (N, n_actions).
        contract: the policy's :class:`PolicyContract`.
        source: where the policy came from (for messages).
        meta: the policy file's meta (sensor, camera setup, training), kept as ``meta``.
        goal_radius: metres; ``step`` stops closer than this (None: the contract's, the
            training's goal radius: 0.2 m for the shipped policies).
        max_scan_age: seconds; ``step`` stops on an older scan (default
            :data:`DEFAULT_MAX_SCAN_AGE`).
    """

    def __init__(
        self,
        q_values: Callable[[np.ndarray], np.ndarray],
        contract: PolicyContract,
        source: str = "",
        goal_radius: float | None = None,
        max_scan_age: float = DEFAULT_MAX_SCAN_AGE,
        meta: Mapping | None = None,
    ) -> None:
        if not isinstance(contract, PolicyContract):
            raise TypeError(f"contract must be a PolicyContract, got {type(contract).__name__}")
        if contract.observation_layout != OBSERVATION_LAYOUT:
            raise ValueError(
                f"policy {source} reads observations {contract.observation_layout!r}; "
                f"hsr.Planner builds {OBSERVATION_LAYOUT!r}"
            )
        self._q = q_values
        self.contract = contract
        self.source = str(source)
        self.meta = dict(meta or {})
        self.goal_radius = contract.goal_radius if goal_radius is None else positive(goal_radius, "goal_radius")
        self.max_scan_age = positive(max_scan_age, "max_scan_age")

    @classmethod
    def load(
        cls,
        policy: str | os.PathLike,
        *,
        goal_distance_scale: float | None = None,
        goal_radius: float | None = None,
        max_scan_age: float = DEFAULT_MAX_SCAN_AGE,
    ) -> Planner:
        """A planner from ``policy``: the name of a shipped policy (``"laser"``,
        ``"camera90"``), a policy file (``policy.pt``, torch) or an ONNX file written by
        ``hsr export`` (``*.onnx``, onnxruntime; torch is not imported).

        ``goal_distance_scale`` (metres) overrides a policy file's (see
        :meth:`PolicyContract.from_policy_file`); ``goal_radius`` and ``max_scan_age`` are
        ``step``'s (class docstring). FileNotFoundError listing the shipped policies for an
        unknown name; ValueError naming the file for one whose observation is not this
        planner's."""
        if not isinstance(policy, (str, os.PathLike)):
            raise TypeError(f"policy must be a name or a path, got {type(policy).__name__}")
        path = Path(policy)
        if path.suffix.lower() == ".onnx" and path.is_file():
            if goal_distance_scale is not None:
                raise ValueError(
                    "goal_distance_scale: an exported file's scale is in its metadata; pass it to hsr export"
                )
            q, contract, meta = _onnx_backend(path)
        else:
            agent, contract, path, meta = load_policy_contract(policy, goal_distance_scale)
            q = agent.q_values  # the evaluation's own path: its actions bit for bit
        return cls(q, contract, str(path), goal_radius=goal_radius, max_scan_age=max_scan_age, meta=meta)

    # --- the policy ----------------------------------------------------------------------

    @property
    def n_slots(self) -> int:
        return self.contract.n_slots

    def q_values(self, observations: np.ndarray) -> np.ndarray:
        """Q-values of observations (N, obs_dim) float32: (N, n_actions)."""
        obs = np.ascontiguousarray(observations, dtype=np.float32)
        if obs.ndim != 2 or obs.shape[1] != self.contract.obs_dim:
            raise ValueError(f"observations must have shape (N, {self.contract.obs_dim}), got {obs.shape}")
        return np.asarray(self._q(obs))

    def observation(self, ranges, goal_distance, goal_heading) -> np.ndarray:
        """The policy's observation (obs_dim,) or (N, obs_dim) float32 (the environment's
        :func:`~hsr.observation.build_observation`), the inputs checked: ``ranges`` (n_slots,)
        or (N, n_slots) metres (+inf: no return), no NaN; ``goal_distance`` >= 0 metres;
        ``goal_heading`` radians in [-pi, pi], positive to the left."""
        r = self._ranges(ranges)
        batch = r.ndim == 2
        d = np.asarray(goal_distance, dtype=np.float64) if batch else _finite_number(goal_distance, "goal_distance")
        h = np.asarray(goal_heading, dtype=np.float64) if batch else _finite_number(goal_heading, "goal_heading")
        for name, v in (("goal_distance", d), ("goal_heading", h)):
            if batch and np.shape(v) != (len(r),):
                raise ValueError(f"{name} must have shape ({len(r)},) like ranges' rows, got {np.shape(v)}")
            if not np.isfinite(v).all():
                raise ValueError(f"{name} must be finite, got {v if not batch else v[~np.isfinite(v)][:3]}")
        if np.any(d < 0):
            raise ValueError(f"goal_distance must be >= 0 metres, got {d if not batch else d[d < 0][:3]}")
        if np.any(np.abs(h) > math.pi):
            raise ValueError(
                f"goal_heading must be in [-pi, pi] radians (wrap it), got {h if not batch else h[np.abs(h) > math.pi][:3]}"
            )
        c = self.contract
        return build_observation(r, h, d, c.range_max, c.goal_distance_scale)

    def act(self, ranges, goal_distance: float, goal_heading: float) -> Command:
        """The greedy action for one scan and goal (:meth:`observation`), as a command."""
        obs = self.observation(ranges, goal_distance, goal_heading)
        if obs.ndim != 1:
            raise ValueError(f"ranges must have shape ({self.n_slots},) for act (act_batch takes a batch)")
        return self._command(int(np.argmax(self.q_values(obs[None])[0])))

    def act_batch(self, ranges, goal_distance, goal_heading) -> Commands:
        """:meth:`act` for N scans and goals (``ranges`` (N, n_slots), the others (N,))."""
        r = np.asarray(ranges)
        if r.ndim != 2:
            raise ValueError(f"ranges must have shape (N, {self.n_slots}) for act_batch, got {r.shape}")
        index = self.q_values(self.observation(r, goal_distance, goal_heading)).argmax(axis=1).astype(np.int64)
        c = self.contract
        return Commands(index, np.full(len(index), c.linear_velocity), np.asarray(c.angular_velocities)[index])

    # --- the robot loop ------------------------------------------------------------------

    def step(self, ranges, odometry_pose, goal_xy, *, scan_age: float = 0.0) -> Command:
        """The command for one control period (the contract's ``control_period``, 0.2 s for
        the shipped policies): distance and heading to ``goal_xy`` (x, y) from
        ``odometry_pose`` (x, y, yaw), both in the odometry frame, metres and radians.

        A stop (zero velocities; ``Command.stop``, :data:`STOP_REASONS`) instead of the policy's
        action, in this order: the goal is closer than ``goal_radius``; the scan is older than
        ``max_scan_age`` (``scan_age``, seconds: now minus the scan's stamp); ``ranges`` does
        not hold ``n_slots`` numbers; it holds NaN. A pose or goal that is not finite is the
        caller's error (ValueError naming it), not a stop."""
        pose = _point(odometry_pose, 3, "odometry_pose", "(x, y, yaw): three numbers")
        goal = _point(goal_xy, 2, "goal_xy", "(x, y): two numbers")
        age = nonnegative(scan_age, "scan_age")
        distance, heading = goal_geometry(pose, goal)
        if distance < self.goal_radius:
            return self.stop("goal_reached", f"the goal is {distance:.3f} m away (goal_radius {self.goal_radius:g} m)")
        if age > self.max_scan_age:
            return self.stop("stale_scan", f"the scan is {age:.3f} s old (max_scan_age {self.max_scan_age:g} s)")
        try:
            r = np.asarray(ranges, dtype=np.float64)
        except (TypeError, ValueError):
            return self.stop("scan_size", f"the scan is not an array of numbers ({type(ranges).__name__})")
        if r.shape != (self.n_slots,):
            return self.stop("scan_size", f"the scan has shape {r.shape}, the policy reads {self.n_slots} slots")
        nan = np.flatnonzero(np.isnan(r))
        if len(nan):
            return self.stop("scan_nan", f"the scan holds NaN in slots {nan.tolist()}")
        return self.act(r, distance, heading)

    def stop(self, reason: str, detail: str = "") -> Command:
        """A stop command: zero velocities, with its reason (one of :data:`STOP_REASONS`)."""
        if reason not in STOP_REASONS:
            raise ValueError(f"reason must be one of {', '.join(STOP_REASONS)}, got {reason!r}")
        return Command(STOP_INDEX, 0.0, 0.0, reason, str(detail))

    def check_slots(self, slots) -> None:
        """ValueError naming ``slots`` unless the scan's slots (angles in radians, or a
        ``Layout`` / ``Pipeline`` whose layout gives them) are the policy's, within 1e-6 rad.
        A policy trained on the laser reads the laser's beams (k * 15 degrees): the aligned
        layout's slots; the paper's camera layouts put them elsewhere."""
        angles = getattr(getattr(slots, "layout", slots), "slot_angles", slots)
        a = np.asarray(angles, dtype=np.float64)
        want = self.contract.slot_angles
        if a.shape != (self.n_slots,):
            raise ValueError(f"slots: the policy reads {self.n_slots} slots, the scan has shape {a.shape}")
        if want is None:
            raise ValueError(f"slots: policy {self.source} does not record its slot angles")
        off = np.flatnonzero(np.abs(np.remainder(a - np.asarray(want) + math.pi, 2 * math.pi) - math.pi) > 1e-6)
        if len(off):
            k = int(off[0])
            raise ValueError(
                f"slots: the scan's slot {k} is at {math.degrees(a[k]):.2f} deg ({len(off)} of {self.n_slots} slots "
                f"differ), policy {self.source} (trained on {self.contract.sensor}) reads it at "
                f"{math.degrees(want[k]):.2f} deg"
            )

    # --- internals -----------------------------------------------------------------------

    def _ranges(self, ranges) -> np.ndarray:
        try:
            r = np.asarray(ranges, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError(f"ranges must be an array of numbers, got {type(ranges).__name__}") from None
        if r.ndim not in (1, 2) or r.shape[-1] != self.n_slots:
            raise ValueError(
                f"ranges must hold {self.n_slots} ranges (the policy's slots) per row, got shape {r.shape}"
            )
        if np.isnan(r).any():
            bad = np.flatnonzero(np.isnan(r).any(axis=0) if r.ndim == 2 else np.isnan(r))
            raise ValueError(f"ranges holds NaN in slots {bad.tolist()} (every slot is an input of the policy)")
        return r

    def _command(self, index: int) -> Command:
        c = self.contract
        return Command(index, c.linear_velocity, c.angular_velocities[index])

    def __repr__(self) -> str:
        return f"Planner({self.source!r}, {self.n_slots} slots, {self.contract.n_actions} actions)"


def load_policy_contract(policy, goal_distance_scale: float | None = None):
    """(agent, contract, path, meta) of a policy file or shipped name (torch): the agent as
    the evaluation loads it, its contract (:meth:`PolicyContract.from_policy_file`)."""
    from hsr.rl.policy import load_policy, load_policy_file, resolve_policy

    path = resolve_policy(policy)
    blob = load_policy_file(path)
    contract = PolicyContract.from_policy_file(blob, path, goal_distance_scale)
    agent, meta = load_policy(path, contract.obs_dim, contract.n_actions, contract.observation_layout)
    return agent, contract, path, meta


def onnx_weights_digest(initializers: Sequence[tuple[str, np.ndarray]]) -> str:
    """SHA-256 of an ONNX graph's weights: each initializer's name and float32 bytes, by name."""
    import hashlib

    h = hashlib.sha256()
    for name, a in sorted(initializers, key=lambda t: t[0]):
        h.update(name.encode())
        h.update(np.ascontiguousarray(a, dtype=np.float32).tobytes())
    return h.hexdigest()


def read_onnx_contract(path: Path, metadata: Mapping[str, str]) -> tuple[PolicyContract, dict]:
    """The contract and the policy meta in an exported file's metadata; ValueError naming
    the file when they are missing or not this format."""
    if metadata.get("hsr.format") != ONNX_FORMAT:
        raise ValueError(f"{path} is not an ONNX file written by hsr export (no {ONNX_FORMAT!r} metadata)")
    if metadata.get("hsr.version") != str(ONNX_VERSION):
        raise ValueError(f"{path}: hsr ONNX version {metadata.get('hsr.version')!r}, this hsr reads {ONNX_VERSION}")
    try:
        contract = PolicyContract.from_dict(json.loads(metadata["hsr.contract"]))
        meta = json.loads(metadata.get("hsr.meta", "{}"))
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{path}: bad hsr metadata: {e}") from None
    return contract, meta


def _onnx_backend(path: Path):
    """Q-values of an exported file by onnxruntime, its contract and meta from its metadata, its
    weights checked against their recorded SHA-256 (with the ``onnx`` package)."""
    try:
        import onnxruntime as ort
    except ImportError:
        raise ImportError("hsr.Planner on an .onnx file needs onnxruntime: pip install 'hsr[onnx]'") from None
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = opts.inter_op_num_threads = 1
    try:
        session = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
    except Exception as e:  # noqa: BLE001 - onnxruntime raises its own classes for a bad file
        raise ValueError(f"{path} is not a readable ONNX file: {e}") from None
    contract, meta = read_onnx_contract(path, session.get_modelmeta().custom_metadata_map)
    try:
        import onnx
        from onnx import numpy_helper
    except ImportError:  # onnxruntime alone runs it; the checksum needs the onnx package
        onnx = None
    if onnx is not None:
        model = onnx.load(str(path))
        got = onnx_weights_digest([(t.name, numpy_helper.to_array(t)) for t in model.graph.initializer])
        want = {p.key: p.value for p in model.metadata_props}.get("hsr.weights_sha256")
        if got != want:
            raise ValueError(f"{path}: the network's weights do not match their SHA-256 (corrupt file)")
    (inp,), (out,) = session.get_inputs(), session.get_outputs()
    if inp.shape[-1] != contract.obs_dim or out.shape[-1] != contract.n_actions:
        raise ValueError(
            f"{path}: the network maps {inp.shape[-1]} inputs to {out.shape[-1]} outputs; its contract says "
            f"{contract.obs_dim} -> {contract.n_actions}"
        )
    name = inp.name

    def q_values(obs: np.ndarray) -> np.ndarray:
        return session.run(None, {name: obs})[0]

    return q_values, contract, meta
