"""Rerun recordings of every hsr stage: one :class:`Recorder` per ``.rrd`` file.

The recorder owns an explicit ``rerun.RecordingStream`` (no global Rerun state) with a file
sink. Stages log through it:

- the environment, by wrapping it: ``env = recorder.wrap(NavEnv(...))`` (a
  ``gymnasium.Wrapper``) records the world, the sensors, every pipeline stage, the 360 rig's
  synchronization and the action/reward of each step;
- the agent, through the ``on_step`` callbacks of :func:`hsr.rl.train` and
  :func:`hsr.rl.evaluate` (:meth:`Recorder.on_train_step`, :meth:`Recorder.on_eval_step`) or
  :meth:`Recorder.log_agent` from your own loop.

Timelines, always of the same type: ``step`` (sequence: environment steps since the recorder
started, the first step is 1), ``sim_time`` (duration: ``step * dt``), ``episode`` (sequence:
resets of the wrapped environment, the first is 0). Per-step data is buffered and sent in
columns (``send_columns``) every ``batch`` recorded steps, so a step costs a few array copies.
``every=k`` records one step in k; ``stages`` switches whole entity families off. The entity
tree, the blueprint and the costs are documented in docs/recording.md.

To see what the pipeline computes inside ``NavEnv.step`` without changing it, the wrapper
installs pass-through *taps* on the public methods of the environment's own objects (on
those instances only, removed by :meth:`Recorder.close`): ``camera.capture`` (depth images),
``rig.poll`` (the 360 rig's frames), ``pipeline.scan`` (the clouds and the homogenized beams
X) and ``pipeline.sync.push`` (the synchronized sets and their stamps). Each tap calls the
original with the same arguments and returns its result unchanged, so a recorded run is
bit-identical to an unrecorded one (tested).
"""

from __future__ import annotations

import colorsys
import contextlib
import math
import os
from collections.abc import Callable, Iterable
from pathlib import Path

import gymnasium as gym
import numpy as np
import rerun as rr

from hsr._checks import as_int
from hsr.viz._arrow import bar_chart_column

__all__ = ["Recorder", "RecordedEnv", "STAGES", "TIMELINES", "SOURCE_CLASSES"]

#: The entity families; ``Recorder(stages=...)`` records a subset.
STAGES = ("world", "sensors", "stages", "sync", "rl", "eval")
#: Timeline name -> Rerun time type.
TIMELINES = {"step": "sequence", "sim_time": "duration", "episode": "sequence"}
#: The estimator's source codes (hsr.Source) as Rerun annotation classes: id, label, colour.
SOURCE_CLASSES = (
    (0, "measured", (46, 160, 67)),
    (1, "geometric", (31, 119, 180)),
    (2, "back value", (148, 103, 189)),
    (3, "interpolated", (255, 127, 14)),
    (4, "prior", (214, 39, 40)),
)
UNKNOWN_COLOR = (150, 150, 150, 255)  #: Fig. 2: the unknown slots Z, one colour
LASER_COLOR = (230, 230, 230, 255)
NO_RETURN_ALPHA = 70  #: beams with no return (+inf) are drawn to range_max, faded


def _palette(n: int) -> np.ndarray:
    """Fig. 2: one colour per camera beam (by its index in X), RGBA uint8 (n, 4)."""
    out = np.empty((max(n, 1), 4), np.uint8)
    for i in range(max(n, 1)):
        r, g, b = colorsys.hsv_to_rgb(0.8 * i / max(n - 1, 1), 0.85, 0.95)
        out[i] = (int(255 * r), int(255 * g), int(255 * b), 255)
    return out[:n]


def _top_down(r: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Robot-frame polar (range, angle) -> 2-D view coordinates, forward up, left to the left:
    (u, v) = (-y, -x). Shape (..., 2) float32."""
    out = np.empty(r.shape + (2,), np.float32)
    out[..., 0] = -r * np.sin(angles)
    out[..., 1] = -r * np.cos(angles)
    return out


def _stack(arrays: list) -> np.ndarray:
    """``np.stack`` of same-shape arrays; for 1-D ones one concatenate (3x faster for many
    small arrays, the common case here)."""
    first = arrays[0]
    if getattr(first, "ndim", 0) == 1:
        return np.concatenate(arrays).reshape(len(arrays), -1)
    return np.stack(arrays)


def _quat_z(yaw: np.ndarray) -> np.ndarray:
    q = np.zeros((len(yaw), 4), np.float32)
    q[:, 2] = np.sin(0.5 * yaw)
    q[:, 3] = np.cos(0.5 * yaw)
    return q


class _Times(list):
    """The three time columns of a batch of rows, and its row count."""

    def __init__(self, n: int, columns: list) -> None:
        super().__init__(columns)
        self.n = n


#: NavEnv ``info`` keys a recorded step keeps, as (column, info key); optional ones only when
#: the first row of a batch has them.
_INFO_COLUMNS = (("pose", "pose"), ("goal", "goal"), ("laser", "laser_scan"), ("ranges", "ranges"),
                 ("source", "source"))
_OPTIONAL_INFO_COLUMNS = (("exact", "laser_scan_exact"), ("laser360", "laser_scan_360"),
                          ("synced", "synced"))


class _StepColumns:
    """One batch of recorded environment steps as preallocated numpy columns.

    A step writes one row (a few small array copies); a flush reads the filled slices: no
    per-row stacking or list comprehension. Each batch gets fresh arrays (the previous ones
    may still be referenced by the Rerun SDK, which converts without copying)."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.n = 0
        self.arrays: dict[str, np.ndarray] = {}
        self.info_keys: tuple = ()
        self.taps: list[dict] = []

    def _start(self, info: dict) -> None:
        cap = self.capacity
        a = {"step": np.empty(cap, np.int64), "episode": np.empty(cap, np.int64),
             "action": np.empty(cap, np.float64), "reward": np.empty(cap, np.float64)}
        keys = []
        if all(k in info for _, k in _INFO_COLUMNS):  # a NavEnv: the world, sensors, stages
            keys = list(_INFO_COLUMNS) + [c for c in _OPTIONAL_INFO_COLUMNS if c[1] in info]
            for name, k in keys:
                v = np.asarray(info[k])
                a[name] = np.empty((cap,) + v.shape, v.dtype)
            a["prev"] = np.empty_like(a["pose"])
        self.arrays, self.info_keys = a, tuple(keys)

    def append(self, step: int, episode: int, action, reward, info: dict, tap: dict, prev) -> None:
        if self.n == 0:
            self._start(info)
        i, a = self.n, self.arrays
        a["step"][i] = step
        a["episode"][i] = episode
        a["action"][i] = action
        a["reward"][i] = reward
        for name, k in self.info_keys:
            a[name][i] = info[k]
        if self.info_keys:
            a["prev"][i] = prev
        self.taps.append(tap)
        self.n = i + 1

    def take(self) -> tuple[int, dict, list]:
        """The filled rows (n, {column: array[:n]}, taps), and a fresh, empty batch."""
        n, a, taps = self.n, {k: v[:self.n] for k, v in self.arrays.items()}, self.taps
        self.n, self.arrays, self.info_keys, self.taps = 0, {}, (), []
        return n, a, taps


class _Tap:
    """A pass-through wrapper installed as an instance attribute over ``obj.name``."""

    def __init__(self, obj: object, name: str, make: Callable[[Callable], Callable]) -> None:
        self.obj, self.name = obj, name
        self.had_own = name in vars(obj)
        self.original = getattr(obj, name)
        setattr(obj, name, make(self.original))

    def remove(self) -> None:
        if self.had_own:
            setattr(self.obj, self.name, self.original)
        else:
            try:
                delattr(self.obj, self.name)
            except AttributeError:
                pass


class RecordedEnv(gym.Wrapper):
    """A NavEnv whose steps stream to a :class:`Recorder` (see :meth:`Recorder.wrap`)."""

    def __init__(self, env: gym.Env, recorder: Recorder) -> None:
        super().__init__(env)
        self.recorder = recorder
        recorder._attach(self)

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.recorder._on_reset(obs, info)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.recorder._on_step(action, obs, reward, terminated, truncated, info)
        return obs, reward, terminated, truncated, info

    def close(self):
        self.recorder._detach(self)
        return super().close()


class Recorder:
    """Streams hsr's stages to one Rerun recording.

    Args:
        path: the ``.rrd`` file to write (its folder is created). Or None with ``stream``.
        every: record one step in ``every`` (steps ``every, 2*every, ...``); episode returns,
            the evaluation report and static data are always recorded.
        stages: the entity families to record, a subset of :data:`STAGES`
            (``world``, ``sensors``, ``stages``, ``sync``, ``rl``, ``eval``).
        batch: recorded steps buffered before they are sent as columns.
        stream: an existing ``rr.RecordingStream`` to log to instead (its sinks are yours).
        application_id, recording_id: of the new stream.
        blueprint: send the default blueprint (:func:`hsr.viz.default_blueprint`) when an
            environment is attached; False for none, or a ``rerun.blueprint.Blueprint``.

    Use as a context manager, or call :meth:`close` (it flushes and closes the file).
    """

    def __init__(
        self,
        path: str | os.PathLike | None = None,
        *,
        every: int = 1,
        stages: Iterable[str] = STAGES,
        batch: int = 4096,
        stream: rr.RecordingStream | None = None,
        application_id: str = "hsr",
        recording_id: str | None = None,
        blueprint: object = True,
    ) -> None:
        self.every = as_int(every, "every", 1)
        self.batch = as_int(batch, "batch", 1)
        if isinstance(stages, str):
            stages = (stages,)
        stages = tuple(stages)
        unknown = [s for s in stages if s not in STAGES]
        if unknown:
            raise ValueError(f"stages: unknown {unknown} (known: {', '.join(STAGES)})")
        self.stages = frozenset(stages)
        if stream is None and path is None:
            raise ValueError("give a path (an .rrd file) or a stream")
        if stream is not None and not isinstance(stream, rr.RecordingStream):
            raise TypeError(f"stream must be a rerun.RecordingStream, got {type(stream).__name__}")
        self.path = None if path is None else Path(path)
        self._own_stream = stream is None  # created here: closed by close()
        if stream is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            stream = rr.RecordingStream(application_id, recording_id=recording_id)
            stream.save(self.path)
        self.stream = stream
        stream.set_log_time_enabled(False)  # only hsr's three timelines
        self._blueprint = blueprint
        self._blueprint_sent = False
        self.dt = 0.2
        self.step = 0  #: environment steps seen (the ``step`` timeline)
        self.episode = -1  #: resets seen (the ``episode`` timeline); -1 before the first
        self._env: RecordedEnv | None = None
        self._sync = None
        self._taps: list[_Tap] = []
        self._tap: dict = {}
        self._rows = _StepColumns(self.batch)  # recorded env steps
        self._agent_rows: list[tuple] = []  # (step, episode, q, epsilon, loss)
        self._eval_rows: list[tuple] = []  # (step, episode, repeat, goals, collisions)
        self._returns: list[tuple] = []  # (step, episode, return, length)
        self._ep_return = 0.0
        self._ep_length = 0
        self._obs = None
        self._obs_before = None
        self._traj_last = None
        self._recorded_now = False
        self._closed = False
        self._synced_counters = False
        #: what the attached environments had, for the blueprint (views for what exists)
        self.seen = {"envs": 0, "pipeline": False, "rig": False, "cameras": 0, "max_steps": 0,
                     "range_max": 0.0}
        self.counts: dict[str, int] = {}  #: rows sent per entity path (for summaries and tests)
        self._deferred: dict[str, list] = {}
        self._log_static_series()

    # ------------------------------------------------------------------ public API

    def wrap(self, env: gym.Env) -> RecordedEnv:
        """Record ``env`` (a NavEnv, or a wrapper of one): returns the recording wrapper."""
        self._check_open()
        return RecordedEnv(env, self)

    def on_train_step(self, d: dict) -> None:
        """``hsr.rl.train(..., on_step=recorder.on_train_step)``: Q-values, epsilon, loss.

        On its first call the ``step`` and ``episode`` timelines are aligned with the
        trainer's counters (a resumed run goes on from its checkpoint's step)."""
        if not self._synced_counters and self._env is not None and "step" in d:
            self._synced_counters = True
            self._shift_counters(int(d["step"]) - self.step, int(d.get("episode", self.episode)) - self.episode)
        self._agent_step(d, d.get("epsilon"), d.get("loss"))

    def on_eval_step(self, d: dict) -> None:
        """``hsr.rl.evaluate(..., on_step=recorder.on_eval_step)``: Q-values and the running
        goals, collisions and success rate of the current repeat."""
        self._agent_step(d, None, None)
        if "eval" in self.stages and self._recorded_now:
            self._eval_rows.append((self.step, self.episode, int(d.get("repeat", 0)),
                                    int(d.get("goals", 0)), int(d.get("collisions", 0))))
        self._maybe_flush()

    def log_agent(self, agent=None, obs=None, *, q_values=None, epsilon=None, loss=None) -> None:
        """From your own loop, after ``env.step``: the agent's Q-values (``q_values``, or
        ``agent.q_values(obs)``; default obs: the observation the action was chosen on),
        epsilon and loss at the current step."""
        if q_values is None and agent is not None:
            q_values = agent.q_values(self._obs_before if obs is None else obs)
        self._agent_step({"q_values": q_values}, epsilon, loss)

    def log_eval_report(self, report: dict) -> None:
        """The report of :func:`hsr.rl.evaluate` as a markdown table at ``eval/report``, at
        the current step (each evaluation of a recording keeps its own)."""
        self._check_open()
        if "eval" not in self.stages:
            return
        lines = [f"# Evaluation: {report.get('policy', '?')}", "",
                 f"{report.get('minutes', '?')} simulated minutes per repeat"
                 f"{', fine-tuning' if report.get('finetune') else ''}", "",
                 "| repeat | goals | collisions | success |", "|---:|---:|---:|---:|"]
        for r in report.get("repeats", []):
            lines.append(f"| {r['repeat']} | {r['goals']} | {r['collisions']} | {r['success']:.1%} |")
        if "median_success" in report:
            lines += ["", f"**median success: {report['median_success']:.1%}**"]
        self.flush()
        self._send("eval/report", self._times([self.step], [max(self.episode, 0)]),
                   rr.TextDocument.columns(text=["\n".join(lines)], media_type=["text/markdown"]))

    def flush(self) -> None:
        """Send every buffered row now."""
        if self._closed:
            return
        self._flush_env()
        self._flush_agent()
        self._flush_eval()
        self._flush_returns()

    def close(self) -> None:
        """Flush, remove the taps, and close the file (idempotent)."""
        if self._closed:
            return
        self.flush()
        if not self._blueprint_sent:
            self._send_blueprint(None)
        self._remove_taps()
        self._closed = True
        self.stream.flush()
        if self._own_stream:
            self.stream.disconnect()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ env side

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the recorder is closed")

    def _attach(self, wrapper: RecordedEnv) -> None:
        self._check_open()
        u = wrapper.unwrapped
        if self._env is not None and self._env.unwrapped is not u:
            # Another environment follows on the same timelines (hsr demo: laser, then a
            # camera): send the previous one's rows with its own geometry first.
            self.flush()
            self._remove_taps()
        self._env = wrapper
        robot = getattr(u, "robot", None)
        self.dt = float(getattr(robot, "dt", 0.2))
        self._u = u
        self.sensor = getattr(u, "sensor", None)
        self.pipeline = getattr(u, "pipeline", None)
        self.camera = getattr(u, "camera", None)
        self.rig = getattr(u, "rig", None)
        self.range_min = float(getattr(u, "range_min", 0.12))
        self.range_max = float(getattr(u, "range_max", 3.5))
        self.slot_angles = np.asarray(getattr(u, "slot_angles", np.arange(24) * (2 * math.pi / 24)))
        laser = getattr(u, "laser", None)
        n_rays = laser.config.n_rays if laser is not None else 360
        # Where the slots sit on the laser's own rays (the laser, the aligned layouts, the 360
        # rig) and the laser is at the robot's centre, the exact per-slot truth is the
        # noise-free laser reading the env already computes; elsewhere (the paper layouts)
        # it is ray-cast at the slot angles (World.ray_distances).
        on_rays = np.allclose(np.mod(self.slot_angles, 2 * math.pi), np.arange(24) * (2 * math.pi / 24),
                              rtol=0, atol=1e-9) if len(self.slot_angles) == 24 else False
        self._truth_from_laser = bool(on_rays and laser is not None and laser.config.x == 0.0)
        self.laser_angles = np.arange(24) * (2 * math.pi / 24)
        self.laser_angles_360 = np.arange(n_rays) * (2 * math.pi / n_rays)
        self.laser_height = float(laser.config.height) if laser is not None else 0.172
        self.sub_cameras = []
        if self.camera is not None:
            self.sub_cameras = list(self.camera.sub_cameras)
            self._rig_offset = (0,)
        elif self.rig is not None:
            front, back = self.rig.cameras
            self.sub_cameras = list(front.sub_cameras) + list(back.sub_cameras)
            self._rig_offset = (0, len(front.sub_cameras))
        if self.pipeline is not None:
            layout = self.pipeline.layout
            self.layout = layout
            self.beam_angles = np.asarray(layout.scan_spec.angles())
            self.n_beams = len(self.beam_angles)
            self.beam_colors = _palette(self.n_beams)
            self.slot_of_beam = np.asarray(layout.slot_of_beam, np.int64)
            self.beam_of_slot = np.full(layout.n_total, -1, np.int64)
            self.beam_of_slot[self.slot_of_beam] = np.arange(len(self.slot_of_beam))
        self._install_taps()
        sync = getattr(self.pipeline, "sync", None)
        self._sync = sync if ("sync" in self.stages and self.rig is not None) else None
        self._log_static_env()
        seen = dict(self.seen)
        seen["envs"] += 1
        seen["pipeline"] |= self.pipeline is not None
        seen["rig"] |= self.rig is not None
        seen["cameras"] = max(seen["cameras"], len(self.sub_cameras))
        seen["max_steps"] = max(seen["max_steps"], int(getattr(u, "max_steps", 500)))
        seen["range_max"] = max(seen["range_max"], self.range_max)
        changed = {k: v for k, v in seen.items() if k != "envs"} != {
            k: v for k, v in self.seen.items() if k != "envs"}
        self.seen = seen
        if not self._blueprint_sent or changed:
            self._send_blueprint(self)

    def _detach(self, wrapper: RecordedEnv) -> None:
        if self._env is wrapper:
            self.flush()
            self._remove_taps()

    def _install_taps(self) -> None:
        if self._taps:
            return
        rec = self

        if self.camera is not None:
            def capture_tap(orig):
                def capture(pose, rng):
                    depths = orig(pose, rng)
                    rec._tap["depths"] = [(k, d) for k, d in enumerate(depths)]
                    return depths
                return capture
            self._taps.append(_Tap(self.camera, "capture", capture_tap))
        if self.rig is not None:
            def poll_tap(orig):
                def poll(t_now, pose_at, noise_rng, stamp_rng):
                    frames = orig(t_now, pose_at, noise_rng, stamp_rng)
                    rec._tap["frames"] = frames
                    return frames
                return poll
            self._taps.append(_Tap(self.rig, "poll", poll_tap))
        if self.pipeline is not None:
            def scan_tap(orig):
                def scan(clouds):
                    x = orig(clouds)
                    rec._tap["x"] = x
                    rec._tap["clouds"] = clouds
                    return x
                return scan
            self._taps.append(_Tap(self.pipeline, "scan", scan_tap))
            if self.pipeline.sync is not None:
                def push_tap(orig):
                    def push(source, stamp, payload=None):
                        sets = orig(source, stamp, payload)
                        if sets:
                            rec._tap.setdefault("sets", []).extend(sets)
                        return sets
                    return push
                self._taps.append(_Tap(self.pipeline.sync, "push", push_tap))

    def _remove_taps(self) -> None:
        for t in reversed(self._taps):
            t.remove()
        self._taps = []

    def _on_reset(self, obs, info) -> None:
        if self._closed:
            return
        self.episode += 1
        self._tap = {}
        self._obs = obs
        self._ep_return, self._ep_length = 0.0, 0
        pose = info.get("pose")
        self._traj_last = None if pose is None else np.asarray(pose, np.float64)

    def _on_step(self, action, obs, reward, terminated, truncated, info) -> None:
        if self._closed:
            return
        self.step += 1
        tap, self._tap = self._tap, {}
        self._obs_before, self._obs = self._obs, obs
        self._ep_return += float(reward)
        self._ep_length += 1
        self._recorded_now = self.step % self.every == 0
        if self._recorded_now:
            if self._sync is not None:
                tap["dropped"] = self._sync.dropped
            pose = info.get("pose")
            prev = pose if self._traj_last is None else self._traj_last
            self._traj_last = pose
            self._rows.append(self.step, self.episode, action, reward, info, tap, prev)
            if self._rows.n >= self.batch:
                self.flush()
        if (terminated or truncated) and "rl" in self.stages:
            self._returns.append((self.step, self.episode, self._ep_return, self._ep_length))

    def _agent_step(self, d: dict, epsilon, loss) -> None:
        self._check_open()
        if self._env is None:  # no wrapped env: take the driver's counters
            self.step = int(d.get("step", self.step + 1))
            self.episode = int(d.get("episode", max(self.episode, 0)))
            self._recorded_now = self.step % self.every == 0
        if "rl" not in self.stages or not self._recorded_now:
            return
        q = d.get("q_values")
        agent = d.get("agent")
        if q is None and agent is not None:
            obs = self._obs_before if self._env is not None else d.get("obs")
            if obs is not None:
                q = agent.q_values(obs)
        self._agent_rows.append((
            self.step, self.episode,
            None if q is None else np.asarray(q, np.float32).reshape(-1),
            None if epsilon is None else float(epsilon),
            None if loss is None else float(loss),
        ))
        self._maybe_flush()

    def _shift_counters(self, d_step: int, d_episode: int) -> None:
        if not (d_step or d_episode):
            return
        self.step += d_step
        self.episode += d_episode
        if self._rows.n:
            self._rows.arrays["step"][:self._rows.n] += d_step
            self._rows.arrays["episode"][:self._rows.n] += d_episode
        self._returns = [(r[0] + d_step, r[1] + d_episode) + r[2:] for r in self._returns]

    def _maybe_flush(self) -> None:
        if (self._rows.n >= self.batch or len(self._agent_rows) >= self.batch
                or len(self._eval_rows) >= self.batch):
            self.flush()

    # ------------------------------------------------------------------ sending

    def _times(self, steps, episodes) -> _Times:
        s = np.asarray(steps, np.int64)
        return _Times(len(s), [
            rr.TimeColumn("step", sequence=s),
            rr.TimeColumn("sim_time", duration=s * self.dt),
            rr.TimeColumn("episode", sequence=np.asarray(episodes, np.int64)),
        ])

    @contextlib.contextmanager
    def _at_next_step(self):
        """Row-oriented logs at the coming step (the first of a newly attached environment)."""
        st = self.stream
        st.set_time("step", sequence=self.step + 1)
        st.set_time("sim_time", duration=(self.step + 1) * self.dt)
        st.set_time("episode", sequence=self.episode + 1)
        try:
            yield
        finally:
            st.reset_time()

    def _later(self, path: str, archetype) -> None:
        """Static properties (names, colours, radii, image format) of a per-step entity,
        logged with its first rows: an entity that never gets data stays out of the tree."""
        self._deferred.setdefault(path, []).append(archetype)

    def _send(self, path: str, times: _Times, columns) -> None:
        if path in self._deferred:
            for a in self._deferred.pop(path):
                self.stream.log(path, a, static=True)
        self.stream.send_columns(path, indexes=times, columns=columns, strict=True)
        self._count(path, times.n)

    def _count(self, path: str, n: int) -> None:
        self.counts[path] = self.counts.get(path, 0) + n

    def _send_blueprint(self, target) -> None:
        self._blueprint_sent = True
        bp = self._blueprint
        if bp is False or bp is None:
            return
        if bp is True:
            from hsr.viz.blueprint import default_blueprint

            bp = default_blueprint(self)
        self.stream.send_blueprint(bp)

    def _log_static_series(self) -> None:
        for name, color in (("action", (31, 119, 180)), ("reward", (46, 160, 67)),
                            ("epsilon", (148, 103, 189)), ("loss", (214, 39, 40)),
                            ("return", (255, 127, 14))):
            self._later(f"rl/{name}", rr.SeriesLines(names=name, colors=color))
        for name in ("goals", "collisions", "success", "repeat"):
            self._later(f"eval/{name}", rr.SeriesLines(names=name))

    def _log_static_env(self) -> None:
        log = self.stream.log
        u = self._u
        rmax = self.range_max
        if "world" in self.stages and hasattr(u, "world"):
            w = u.world
            log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            walls = w.walls
            log("world/arena/walls", rr.Boxes3D(
                centers=[(b.x, b.y, b.height / 2) for b in walls],
                half_sizes=[(b.half_x, b.half_y, b.height / 2) for b in walls],
                colors=(120, 120, 130), fill_mode="solid"), static=True)
            from hsr.sim.world import Box, Cylinder

            boxes = [o for o in w.obstacles if isinstance(o, Box)]
            cyls = [o for o in w.obstacles if isinstance(o, Cylinder)]
            log("world/arena/boxes", rr.Boxes3D(
                centers=[(b.x, b.y, b.height / 2) for b in boxes] or np.zeros((0, 3)),
                half_sizes=[(b.half_x, b.half_y, b.height / 2) for b in boxes] or np.zeros((0, 3)),
                rotation_axis_angles=[rr.RotationAxisAngle(axis=(0, 0, 1), radians=b.yaw) for b in boxes] or None,
                colors=(160, 110, 70), fill_mode="solid"), static=True)
            log("world/arena/cylinders", rr.Cylinders3D(
                centers=[(c.x, c.y, c.height / 2) for c in cyls] or np.zeros((0, 3)),
                radii=[c.radius for c in cyls] or np.zeros(0),
                lengths=[c.height for c in cyls] or np.zeros(0),
                colors=(160, 110, 70), fill_mode="solid"), static=True)
            g = np.asarray(w.goals, np.float64)
            log("world/goals", rr.Points3D(
                np.c_[g, np.full(len(g), 0.01)], radii=0.04, colors=(250, 200, 40, 110),
                labels=[f"g{i}" for i in range(len(g))], show_labels=False), static=True)
            self._later("world/goal", rr.Points3D.from_fields(radii=0.2, colors=(250, 200, 40, 160)))
            self._later("world/trajectory", rr.LineStrips3D.from_fields(radii=0.01, colors=(40, 200, 255)))
            robot = getattr(u, "robot", None)
            radius = float(getattr(robot, "radius", 0.105))
            height = float(getattr(robot, "height", 0.19))
            log("world/robot/body", rr.Cylinders3D(
                centers=[(0, 0, height / 2)], radii=radius, lengths=height, colors=(60, 60, 70)),
                static=True)
            log("world/robot/heading", rr.Arrows3D(
                origins=[(0, 0, height + 0.01)], vectors=[(radius + 0.08, 0, 0)], colors=(255, 255, 255)),
                static=True)
        if "sensors" in self.stages:
            self._later("world/robot/sensors/laser",
                        rr.Points3D.from_fields(radii=0.015, colors=(255, 60, 60)))
            # A camera's mount, intrinsics and image format are logged once per attached
            # environment, on the timelines at its first step (not static): runs of different
            # cameras can follow one another in one recording (hsr demo).
            with self._at_next_step():
                for k, sc in enumerate(self.sub_cameras):
                    base = f"world/robot/sensors/cam{k}"
                    e = np.asarray(sc.extrinsic, np.float64)
                    log(base, rr.Transform3D(translation=e[:3, 3], mat3x3=e[:3, :3]))
                    log(f"{base}/image", rr.Pinhole(
                        image_from_camera=[[sc.fx, 0, sc.cx + 0.5], [0, sc.fy, sc.cy + 0.5], [0, 0, 1]],
                        resolution=[sc.width, sc.height], camera_xyz=rr.ViewCoordinates.RDF,
                        image_plane_distance=0.25))
                    self._later(f"{base}/image/depth", rr.DepthImage.from_fields(
                        meter=1.0, colormap="turbo", depth_range=(0.0, rmax)))
                    self._later(f"{base}/cloud", rr.Points3D.from_fields(radii=0.008, colors=(80, 220, 120)))
                # Sub-cameras of an earlier environment that this one lacks: cleared.
                for k in range(len(self.sub_cameras), self.seen["cameras"]):
                    log(f"world/robot/sensors/cam{k}", rr.Clear(recursive=True))
        if self.seen["envs"]:
            with self._at_next_step():
                if "stages" in self.stages and self.pipeline is None and self.seen["pipeline"]:
                    for path in ("stages/X", "stages/Y", "stages/estimates", "stages/laser"):
                        log(path, rr.Clear(recursive=False))
                if "sync" in self.stages and self.rig is None and self.seen["rig"]:
                    log("sync", rr.Clear(recursive=True))
        if "stages" in self.stages:
            log("stages", rr.AnnotationContext([(i, label, c) for i, label, c in SOURCE_CLASSES]),
                static=True)
            self._later("stages/laser", rr.Points2D.from_fields(radii=0.05, colors=LASER_COLOR,
                                                                draw_order=30.0))
            self._later("stages/estimates", rr.Points2D.from_fields(radii=0.09, draw_order=20.0))
            self._later("stages/mae", rr.SeriesLines(names=["measured slots", "estimated slots"],
                                                     colors=[(46, 160, 67), (255, 127, 14)]))
        if "sync" in self.stages and self.rig is not None:
            n = len(self.sub_cameras)
            self._later("sync/offset", rr.SeriesLines(names="back - front stamp (s)"))
            self._later("sync/dropped", rr.SeriesLines(names=[f"cam{k}" for k in range(n)]))
            self._later("sync/synced", rr.SeriesPoints(names="new pair", marker_sizes=2.0))

    # --- flushes

    def _flush_env(self) -> None:
        n, c, taps = self._rows.take()
        if not n:
            return
        steps, episodes = c["step"], c["episode"]
        times = self._times(steps, episodes)
        st = self.stages
        if "rl" in st:
            self._send("rl/action", times, rr.Scalars.columns(scalars=c["action"]))
            self._send("rl/reward", times, rr.Scalars.columns(scalars=c["reward"]))
        if "pose" not in c:
            return  # not a NavEnv: only the rl family applies
        poses = c["pose"]
        if "world" in st:
            self._send("world/robot", times, rr.Transform3D.columns(
                translation=np.c_[poses[:, :2], np.zeros(n)].astype(np.float32),
                quaternion=_quat_z(poses[:, 2])))
            self._send("world/goal", times, rr.Points3D.columns(
                positions=np.c_[c["goal"], np.full(n, 0.01)].astype(np.float32)))
            seg = np.empty((n, 2, 3), np.float32)
            seg[:, 0, :2], seg[:, 1, :2] = c["prev"][:, :2], poses[:, :2]
            seg[:, :, 2] = 0.02
            self._send("world/trajectory", times, rr.LineStrips3D.columns(strips=seg))
        if "sensors" in st:
            self._flush_laser(c, times, n)
            self._flush_cameras(taps, steps, episodes)
        if "stages" in st:
            self._flush_stages(c, taps, times, n)
        if "sync" in st and self.rig is not None:
            self._flush_sync(c, taps, times, n)

    def _flush_laser(self, c: dict, times, n: int) -> None:
        if "laser360" in c:
            r, a = c["laser360"].astype(np.float64), self.laser_angles_360
        else:
            r, a = c["laser"].astype(np.float64), self.laser_angles
        k = r.shape[1]
        pts = np.empty((n, k, 3), np.float32)
        pts[..., 0] = r * np.cos(a)
        pts[..., 1] = r * np.sin(a)
        pts[..., 2] = self.laser_height
        self._send("world/robot/sensors/laser", times, rr.Points3D.columns(
            positions=pts.reshape(-1, 3)).partition(np.full(n, k)))

    def _flush_cameras(self, taps, steps, episodes) -> None:
        if not self.sub_cameras:
            return
        n_sub = len(self.sub_cameras)
        steps, episodes = steps.tolist(), episodes.tolist()
        depth_rows = [([], [], []) for _ in range(n_sub)]
        if self.camera is not None:  # single camera: every step captures every sub-camera
            for s, e, tap in zip(steps, episodes, taps):
                for k, d in tap.get("depths", ()):
                    row = depth_rows[k]
                    row[0].append(s)
                    row[1].append(e)
                    row[2].append(d)
        else:  # the 360 rig: the frames polled this step (0, 1 or 2 cameras)
            offset = self._rig_offset
            for s, e, tap in zip(steps, episodes, taps):
                for cam, _stamp, _t, depths in tap.get("frames", ()):
                    for j, d in enumerate(depths):
                        row = depth_rows[offset[cam] + j]
                        row[0].append(s)
                        row[1].append(e)
                        row[2].append(d)
        cloud_idx = [i for i, tap in enumerate(taps) if "clouds" in tap]
        for k in range(n_sub):
            base = f"world/robot/sensors/cam{k}"
            s, e, images = depth_rows[k]
            if images:
                buf = _stack(images).astype(np.float32, copy=False)
                buf = np.where(np.isnan(buf), np.float32(0.0), buf)  # Rerun: 0 = no depth
                h, w = buf.shape[1:]
                # The format travels with each image: cameras of different resolutions can
                # follow one another in a recording.
                fmt = rr.components.ImageFormat(width=w, height=h, color_model="L", channel_datatype="F32")
                self._send(f"{base}/image/depth", self._times(s, e), rr.DepthImage.columns(
                    buffer=buf.view(np.uint8).reshape(len(images), -1), format=[fmt] * len(images)))
            if cloud_idx:
                # Organized clouds of one sub-camera share a shape: one mask for the batch.
                c = _stack([taps[i]["clouds"][k] for i in cloud_idx]).astype(np.float32, copy=False)
                c = c.reshape(len(cloud_idx), -1, 3)
                # A no-return pixel is NaN in all three coordinates (depth_to_points): test z.
                # (np.compress: several times faster than boolean indexing here.)
                ok = ~np.isnan(c[:, :, 2])
                pts = np.compress(ok.reshape(-1), c.reshape(-1, 3), axis=0)
                t = self._times([steps[i] for i in cloud_idx], [episodes[i] for i in cloud_idx])
                self._send(f"{base}/cloud", t, rr.Points3D.columns(positions=pts).partition(ok.sum(axis=1)))

    def _truth(self, c: dict) -> np.ndarray:
        """(n, 24) exact ranges at each slot's angle from the true pose (NavEnv.true_ranges);
        where the slots sit on the laser's rays, the env's noise-free laser reading."""
        if self._truth_from_laser and "exact" in c:
            return c["exact"].astype(np.float64)
        return self._u.true_ranges(c["pose"])

    def _flush_stages(self, c: dict, taps: list, times, n: int) -> None:
        rmax = self.range_max
        steps, episodes = c["step"], c["episode"]
        ranges = c["ranges"].astype(np.float64)
        source = c["source"].astype(np.uint16)
        k = ranges.shape[1]
        sa = self.slot_angles
        self._send("stages/ranges", times, rr.Arrows2D.columns(
            vectors=_top_down(ranges, sa).reshape(-1, 2),
            class_ids=source.reshape(-1)).partition(np.full(n, k)))
        if self.pipeline is not None:  # cameras (for the laser, stages/ranges is the laser)
            laser = c["laser"].astype(np.float64)
            self._send("stages/laser", times, rr.Points2D.columns(
                positions=_top_down(laser, self.laser_angles).reshape(-1, 2)).partition(
                    np.full(n, laser.shape[1])))
            est = (source == 1) | (source == 2)
            self._send("stages/estimates", times, rr.Points2D.columns(
                positions=_top_down(ranges, sa)[est].reshape(-1, 2),
                class_ids=source[est]).partition(est.sum(axis=1)))
        if self._truth_from_laser or hasattr(self._u, "true_ranges"):
            err = ranges - self._truth(c)
        else:
            err = ranges - c["laser"].astype(np.float64)
        self._send("stages/error", times, [bar_chart_column(err.astype(np.float32))])
        measured = source == 0
        with np.errstate(invalid="ignore"):
            abs_err = np.abs(err)
            mae_m = np.where(measured.any(1), (abs_err * measured).sum(1) / measured.sum(1), np.nan)
            mae_e = np.where((~measured).any(1), (abs_err * ~measured).sum(1) / (~measured).sum(1), np.nan)
        self._send("stages/mae", times, rr.Scalars.columns(
            scalars=np.c_[mae_m, mae_e].reshape(-1)).partition(np.full(n, 2)))
        if self.pipeline is None:
            return
        xs = [(s, e, tap["x"]) for s, e, tap in zip(steps, episodes, taps) if "x" in tap]
        if not xs:
            return
        s_x = [t[0] for t in xs]
        e_x = [t[1] for t in xs]
        tx = self._times(s_x, e_x)
        m = len(xs)
        X = _stack([t[2] for t in xs]).astype(np.float64)
        nb = X.shape[1]
        miss = ~np.isfinite(X)
        colors = np.broadcast_to(self.beam_colors, (m, nb, 4)).copy()
        colors[miss, 3] = NO_RETURN_ALPHA
        self._send("stages/X", tx, rr.Arrows2D.columns(
            vectors=_top_down(np.where(miss, rmax, X), self.beam_angles).reshape(-1, 2),
            colors=colors.reshape(-1, 4)).partition(np.full(m, nb)))
        # layout.sort, for the whole batch: Y[slot_of_beam[i]] = X[i], NaN in the unknown slots
        # (docs/method.md section 3; tested against layout.sort).
        Y = np.full((m, k), np.nan)
        Y[:, self.slot_of_beam] = X
        unknown = np.isnan(Y)
        no_ret = np.isposinf(Y)
        ycol = np.empty((m, k, 4), np.uint8)
        known = self.beam_of_slot >= 0
        ycol[:, known] = self.beam_colors[self.beam_of_slot[known]]
        ycol[unknown] = UNKNOWN_COLOR
        ycol[no_ret, 3] = NO_RETURN_ALPHA
        self._send("stages/Y", tx, rr.Arrows2D.columns(
            vectors=_top_down(np.where(unknown | no_ret, rmax, Y), sa).reshape(-1, 2),
            colors=ycol.reshape(-1, 4)).partition(np.full(m, k)))

    def _flush_sync(self, c: dict, taps: list, times, n: int) -> None:
        steps, episodes = c["step"], c["episode"]
        synced = c["synced"] if "synced" in c else np.ones(n, bool)
        self._send("sync/synced", times, rr.Scalars.columns(scalars=synced.astype(np.float64)))
        dropped = np.array([t.get("dropped", (0,) * len(self.sub_cameras)) for t in taps], np.float64)
        off_s, off_e, off_v = [], [], []
        nf = self._rig_offset[1]
        for s, e, tap, ok in zip(steps, episodes, taps, synced):
            sets = tap.get("sets")
            if ok and sets:
                stamps = [m[0] for m in sets[-1]]
                off_s.append(s), off_e.append(e)
                off_v.append(float(np.mean(stamps[nf:]) - np.mean(stamps[:nf])))
        if off_s:
            self._send("sync/offset", self._times(off_s, off_e), rr.Scalars.columns(scalars=off_v))
        k = dropped.shape[1] if dropped.ndim == 2 else 0
        if k:
            self._send("sync/dropped", times, rr.Scalars.columns(
                scalars=dropped.reshape(-1)).partition(np.full(n, k)))

    def _flush_agent(self) -> None:
        rows, self._agent_rows = self._agent_rows, []
        if not rows:
            return
        for path, idx in (("rl/q", 2), ("rl/epsilon", 3), ("rl/loss", 4)):
            sel = [r for r in rows if r[idx] is not None]
            if not sel:
                continue
            t = self._times([r[0] for r in sel], [r[1] for r in sel])
            if path == "rl/q":
                widths = {len(r[2]) for r in sel}
                if len(widths) == 1:
                    self._send(path, t, [bar_chart_column(_stack([r[2] for r in sel]))])
                else:  # ragged (never for one agent): one row at a time
                    for r in sel:
                        self._send(path, self._times([r[0]], [r[1]]), [bar_chart_column(r[2][None, :])])
            else:
                self._send(path, t, rr.Scalars.columns(scalars=np.array([r[idx] for r in sel])))

    def _flush_eval(self) -> None:
        rows, self._eval_rows = self._eval_rows, []
        if not rows:
            return
        t = self._times([r[0] for r in rows], [r[1] for r in rows])
        rep = np.array([r[2] for r in rows], np.float64)
        goals = np.array([r[3] for r in rows], np.float64)
        coll = np.array([r[4] for r in rows], np.float64)
        with np.errstate(invalid="ignore", divide="ignore"):
            success = np.where(goals + coll > 0, goals / (goals + coll), 0.0)
        for name, v in (("goals", goals), ("collisions", coll), ("success", success), ("repeat", rep)):
            self._send(f"eval/{name}", t, rr.Scalars.columns(scalars=v))

    def _flush_returns(self) -> None:
        rows, self._returns = self._returns, []
        if not rows:
            return
        t = self._times([r[0] for r in rows], [r[1] for r in rows])
        self._send("rl/return", t, rr.Scalars.columns(scalars=np.array([r[2] for r in rows], np.float64)))
