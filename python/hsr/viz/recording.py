"""Rerun recordings of every hsr stage: one :class:`Recorder` per ``.rrd`` file.

The recorder owns an explicit ``rerun.RecordingStream`` (no global Rerun state) with a file
sink. What it records comes to it explicitly:

- the environment, by wrapping it: ``env = recorder.wrap(NavEnv(...))`` (a
  :class:`RecordedEnv`, a ``gymnasium.Wrapper``) switches the NavEnv's step trace on for the
  steps it records (``NavEnv.trace``, :class:`hsr.trace.StepTrace` in ``info["trace"]``: the depth images, the
  clouds, X, Y, the synchronized sets and drops) and hands each step's info to the recorder;
- the agent, through the ``on_step`` callbacks of :func:`hsr.rl.train` and
  :func:`hsr.rl.evaluate` (:meth:`Recorder.on_train_step`, :meth:`Recorder.on_eval_step`) or
  :meth:`Recorder.log_agent` from your own loop.

One logger per entity family (:mod:`hsr.viz.loggers`: world, sensors, stages, sync, rl, eval)
turns the buffered steps into columns. Timelines, always of the same type: ``step``
(sequence: environment steps since the recorder started, the first step is 1), ``sim_time``
(duration: ``step * dt``), ``episode`` (sequence: resets of the wrapped environment, the first
is 0). Per-step data is sent in columns every ``batch`` recorded steps. ``every=k`` records
one step in k; ``stages`` switches whole entity families off. Tracing changes nothing the
environment computes: a recorded run is bit-identical to an unrecorded one (tested). The
entity tree, the blueprint and the costs: docs/recording.md.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import gymnasium as gym
import rerun as rr

from hsr._checks import as_int
from hsr.names import SOURCES
from hsr.viz._columns import StepColumns
from hsr.viz._envview import EnvView
from hsr.viz._sink import TIMELINES, Sink
from hsr.viz.loggers import LOGGERS

__all__ = ["Recorder", "RecordedEnv", "STAGES", "TIMELINES", "SOURCE_CLASSES", "parse_stages"]

#: The entity families; ``Recorder(stages=...)`` records a subset.
STAGES = tuple(LOGGERS)
#: The estimator's source codes (hsr.names.SOURCES) as Rerun annotation classes.
SOURCE_CLASSES = tuple((s.code, s.name, s.color) for s in SOURCES)


class RecordedEnv(gym.Wrapper):
    """A NavEnv whose steps stream to a :class:`Recorder` (see :meth:`Recorder.wrap`): it
    switches the NavEnv's step trace on for the steps the recorder keeps (every one, or one
    in ``every``: the others cost nothing) and passes every reset and step on."""

    def __init__(self, env: gym.Env, recorder: Recorder) -> None:
        if not recorder.stages:
            raise ValueError(f"wrap: this recorder records no stage; give it at least one of: {', '.join(STAGES)}")
        super().__init__(env)
        self.recorder = recorder
        self.view = EnvView.of(env)
        self._traced_before = None
        if self.view is not None:
            self._traced_before, self.view.env.trace = self.view.env.trace, True
        recorder._attach(self)

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.recorder._on_reset(obs, info)
        return obs, info

    def step(self, action):
        if self.view is not None:  # trace the steps the recorder keeps (switchable per step)
            rec = self.recorder
            self.view.env.trace = not rec._closed and (rec.step + 1) % rec.every == 0
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.recorder._on_step(action, obs, reward, terminated, truncated, info)
        return obs, reward, terminated, truncated, info

    def close(self):
        self.recorder._detach(self)
        if self.view is not None:
            self.view.env.trace = self._traced_before
        return super().close()


#: ``Recorder.seen`` before any environment is attached
_SEEN_NOTHING = {
    "envs": 0,
    "pipeline": False,
    "map": False,
    "rig": False,
    "cameras": 0,
    "max_steps": 0,
    "range_max": 0.0,
    "arena_half_size": 0.0,
    "training": False,
}


def _check_stages(stages: Iterable[str] | str, name: str = "stages", empty: bool = True) -> frozenset[str]:
    """The entity families to record, each one of :data:`STAGES` (a ValueError naming ``name``
    and the known stages otherwise); with ``empty=False`` at least one."""
    if isinstance(stages, str):
        stages = (stages,)
    try:
        stages = tuple(stages)
    except TypeError:
        raise TypeError(f"{name}: must be a stage name or an iterable of them, got {type(stages).__name__}") from None
    unknown = [s for s in stages if s not in STAGES]
    if unknown:
        raise ValueError(f"{name}: unknown {unknown} (known: {', '.join(STAGES)})")
    if not stages and not empty:
        raise ValueError(f"{name}: names no stage; record at least one of: {', '.join(STAGES)}")
    return frozenset(stages)


def parse_stages(text: str | None, name: str = "--rrd-stages") -> tuple[str, ...]:
    """The stages of a comma-separated list (the commands' ``--rrd-stages``), checked as
    :class:`Recorder` checks them, errors naming ``name``: None is every stage
    (:data:`STAGES`); blank items are skipped; a list of none (``""``, ``","``) or an unknown
    stage is a ValueError."""
    if text is None:
        return STAGES
    stages = tuple(s.strip() for s in text.split(",") if s.strip())
    _check_stages(stages, name, empty=False)
    return stages


class Recorder:
    """Streams hsr's stages to one Rerun recording.

    Args:
        path: the ``.rrd`` file to write (its folder is created). Or None with ``stream``.
        every: record one step in ``every`` (steps ``every, 2*every, ...``); episode returns,
            the evaluation report and static data are always recorded.
        stages: the entity families to record, a subset of :data:`STAGES` (``world``, ``sensors``,
            ``stages``, ``sync``, ``rl``, ``eval``); none: the caller's own entities only, no :meth:`wrap`.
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
        self.stages = _check_stages(stages)
        self.path = None if path is None else Path(path)
        self._own_stream = stream is None  # created here: closed by close()
        self.stream = _open_stream(self.path, stream, application_id, recording_id)
        self.sink = Sink(self.stream)
        self.loggers = {name: cls(self.sink) for name, cls in LOGGERS.items() if name in self.stages}
        self._blueprint, self._blueprint_sent = blueprint, False
        self.step = 0  #: environment steps seen (the ``step`` timeline)
        self.episode = -1  #: resets seen (the ``episode`` timeline); -1 before the first
        self._env: RecordedEnv | None = None
        self._rows = StepColumns(self.batch)  # recorded env steps
        self._ep_return, self._ep_length = 0.0, 0
        self._obs = self._obs_before = self._traj_last = None
        self._recorded_now = self._closed = self._synced_counters = False
        #: what the attached environments had, for the blueprint (views for what exists)
        self.seen = dict(_SEEN_NOTHING)

    @property
    def counts(self) -> dict[str, int]:
        """Rows sent per entity path (for summaries and tests)."""
        return self.sink.counts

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
        if not self.seen.get("training"):  # the blueprint adds the epsilon and loss plots
            self.seen = dict(self.seen, training=True)
            self._send_blueprint()

    def on_eval_step(self, d: dict) -> None:
        """``hsr.rl.evaluate(..., on_step=recorder.on_eval_step)``: Q-values and the running
        goals, collisions and success rate of the current repeat."""
        self._agent_step(d, None, None)
        if "eval" in self.loggers and self._recorded_now:
            self.loggers["eval"].add(self.step, self.episode, d)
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
        if "eval" in self.loggers:
            self.flush()
            self.loggers["eval"].report(report, self.step, max(self.episode, 0))

    def flush(self) -> None:
        """Send every buffered row now."""
        if self._closed:
            return
        batch = self._rows.take(self.sink)
        view = self._env.view if self._env is not None else None
        if batch is not None:
            for name, logger in self.loggers.items():
                if name == "rl" or view is not None:  # not a NavEnv: only the rl family applies
                    logger.flush(batch, view)
        for name in ("rl", "eval"):
            if name in self.loggers:
                self.loggers[name].flush_rows()

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        if self._closed:
            return
        self.flush()
        if not self._blueprint_sent:
            self._send_blueprint()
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
        if self._env is not None and self._env.unwrapped is not wrapper.unwrapped:
            # Another environment follows on the same timelines (hsr demo: laser, then a
            # camera): send the previous one's rows with its own geometry first.
            self.flush()
        self._env, view = wrapper, wrapper.view
        if view is None:
            return
        self.sink.dt = view.dt
        # A camera's mount etc. are logged at the coming step: several environments can
        # follow one another in a recording.
        with self.sink.at_step(self.step + 1, self.episode + 1):
            for logger in self.loggers.values():
                logger.attach(view, self.seen)
        seen, self.seen = self.seen, _seen_with(self.seen, view)
        if not self._blueprint_sent or dict(seen, envs=0) != dict(self.seen, envs=0):
            self._send_blueprint()

    def _detach(self, wrapper: RecordedEnv) -> None:
        if self._env is wrapper:
            self.flush()

    def _on_reset(self, obs, info) -> None:
        if self._closed:
            return
        self.episode += 1
        self._obs = obs
        self._ep_return, self._ep_length = 0.0, 0
        self._traj_last = None if info.get("pose") is None else info["pose"].copy()

    def _on_step(self, action, obs, reward, terminated, truncated, info) -> None:
        if self._closed:
            return
        self.step += 1
        self._obs_before, self._obs = self._obs, obs
        self._ep_return += float(reward)
        self._ep_length += 1
        self._recorded_now = self.step % self.every == 0
        if self._recorded_now:
            pose = info.get("pose")
            prev = pose if self._traj_last is None else self._traj_last
            self._traj_last = pose
            self._rows.append(self.step, self.episode, action, reward, info, prev)
            if self._rows.n >= self.batch:
                self.flush()
        if (terminated or truncated) and "rl" in self.loggers:
            self.loggers["rl"].returns.append((self.step, self.episode, self._ep_return, self._ep_length))

    def _agent_step(self, d: dict, epsilon, loss) -> None:
        self._check_open()
        if self._env is None:  # no wrapped env: take the driver's counters
            self.step = int(d.get("step", self.step + 1))
            self.episode = int(d.get("episode", max(self.episode, 0)))
            self._recorded_now = self.step % self.every == 0
        if "rl" not in self.loggers or not self._recorded_now:
            return
        q, agent = d.get("q_values"), d.get("agent")
        obs = self._obs_before if self._env is not None else d.get("obs")
        if q is None and agent is not None and obs is not None:
            q = agent.q_values(obs)
        self.loggers["rl"].add_agent(self.step, self.episode, q, epsilon, loss)
        self._maybe_flush()

    def _shift_counters(self, d_step: int, d_episode: int) -> None:
        if not (d_step or d_episode):
            return
        self.step += d_step
        self.episode += d_episode
        self._rows.shift(d_step, d_episode)
        if "rl" in self.loggers:
            self.loggers["rl"].shift(d_step, d_episode)

    def _maybe_flush(self) -> None:
        if max(self._rows.n, *(lg.pending for lg in self.loggers.values())) >= self.batch:
            self.flush()

    def _send_blueprint(self) -> None:
        self._blueprint_sent = True
        if self._blueprint is not False and self._blueprint is not None:
            from hsr.viz.blueprint import default_blueprint

            self.stream.send_blueprint(default_blueprint(self) if self._blueprint is True else self._blueprint)


def _open_stream(path: Path | None, stream, application_id: str, recording_id) -> rr.RecordingStream:
    """``stream``, or a new one saving to ``path``; on hsr's three timelines only."""
    if stream is None and path is None:
        raise ValueError("give a path (an .rrd file) or a stream")
    if stream is not None and not isinstance(stream, rr.RecordingStream):
        raise TypeError(f"stream must be a rerun.RecordingStream, got {type(stream).__name__}")
    if stream is None:
        path.parent.mkdir(parents=True, exist_ok=True)
        stream = rr.RecordingStream(application_id, recording_id=recording_id)
        stream.save(path)
    stream.set_log_time_enabled(False)
    return stream


def _seen_with(seen: dict, view: EnvView) -> dict:
    """What the recording holds once ``view``'s environment is attached (for the blueprint)."""
    return dict(
        seen,
        envs=seen["envs"] + 1,
        pipeline=seen["pipeline"] or view.has_pipeline,
        map=seen["map"] or view.map_cell_size is not None,
        rig=seen["rig"] or view.is_rig,
        cameras=max(seen["cameras"], len(view.sub_cameras)),
        max_steps=max(seen["max_steps"], view.max_steps),
        range_max=max(seen["range_max"], view.range_max),
        arena_half_size=max(seen["arena_half_size"], float(view.env.world.half_size)),
    )
