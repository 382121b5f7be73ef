"""Fuzzing configs and files: DDQNConfig from any dict, policy files with flipped bytes, robot
logs through ``hsr scan``.

A config dict builds exactly when every value is of its field's type and in its documented
range (the field comments of hsr.rl.config.DDQNConfig, written out here as ``_valid``), and
then holds those very values; otherwise a TypeError/ValueError names a bad key. A policy file
with any byte flipped either fails to load with a ValueError naming the file (a flip inside
the checksummed payload: the checksum error), or loads the very same weights (a flip the
format does not depend on), never different ones silently.

A robot log with hostile parts (a damaged /tf_static, a camera frame that changes mid-log, a
wall nearer than range_min, a topic of two message types, a laser with non-finite angles, a
principal point outside the image, the odometry's child frame as the base) is converted by
``hsr scan`` exactly when a model of those parts written out here says it can be, and then
every measured slot lies where the wall is seen from that frame's camera (closed-form
geometry); otherwise it exits 2 with one line naming one of the parts. A log of any format
truncated, with flipped bytes, emptied or with a file removed exits 0 with valid scans or 2
with one line, never a traceback."""

from __future__ import annotations

import math
import re
import shutil
import sys
from dataclasses import fields
from numbers import Integral, Real
from pathlib import Path

import numpy as np
import pytest
import torch
from _strategies import HOSTILE_FLOAT, HOSTILE_INT, LOG_DAMAGE, LOG_FORMATS, NOT_A_NUMBER, log_recipes
from hsr.rl import DDQNAgent, DDQNConfig
from hsr.rl.config import MAX_HIDDEN, MAX_SEED, MAX_TORCH_THREADS
from hsr.rl.policy import load_policy, save_policy
from hypothesis import given, settings
from hypothesis import strategies as st

NAMES = [f.name for f in fields(DDQNConfig)]
DEFAULTS = DDQNConfig().to_dict()
HOSTILE = st.one_of(
    HOSTILE_FLOAT,
    HOSTILE_INT,
    NOT_A_NUMBER,
    st.sampled_from(["hard", "polyak", "soft"]),
    st.lists(st.integers(-2, 600), max_size=3),
)

#: each field's documented range, as (kind, low, low inclusive, high, high inclusive)
RANGES = {
    "gamma": ("float", 0.0, True, 1.0, True),
    "n_step": ("int", 1, True, None, None),
    "lr": ("float", 0.0, False, None, None),
    "batch_size": ("int", 1, True, None, None),
    "buffer_size": ("int", 1, True, None, None),
    "learning_starts": ("int", 0, True, None, None),
    "replay_ratio": ("float", 0.0, False, 64.0, True),
    "target_every": ("int", 1, True, None, None),
    "tau": ("float", 0.0, False, 1.0, True),
    "eps_start": ("float", 0.0, True, 1.0, True),
    "eps_end": ("float", 0.0, True, 1.0, True),
    "eps_decay_steps": ("int", 0, True, None, None),
    "huber_delta": ("float", 0.0, False, None, None),
    "reward_scale": ("float", 0.0, False, None, None),
    "grad_clip": ("float", 0.0, False, None, None),
    "torch_threads": ("int", 1, True, MAX_TORCH_THREADS, True),
    "seed": ("int", 0, True, MAX_SEED, True),
    "n_envs": ("int", 1, True, 256, True),
}
assert set(RANGES) | {"hidden", "target_update"} == set(NAMES), "a DDQNConfig field without a range here"


def _is_int(v) -> bool:
    return not isinstance(v, (bool, np.bool_)) and isinstance(v, (Integral, np.integer))


def _in(v, low, low_in, high, high_in) -> bool:
    if low is not None and not (v >= low if low_in else v > low):
        return False
    return high is None or (v <= high if high_in else v < high)


def _valid(name: str, v) -> bool:
    """``v`` is a value DDQNConfig documents for field ``name``."""
    if name == "hidden":
        if isinstance(v, (str, bytes)) or not hasattr(v, "__iter__"):
            return False
        v = list(v)
        return bool(v) and all(_is_int(h) and 1 <= h <= MAX_HIDDEN for h in v)
    if name == "target_update":
        return isinstance(v, str) and v in ("hard", "polyak")
    if name not in RANGES:
        return False  # unknown key
    kind, *bounds = RANGES[name]
    if kind == "int":
        return _is_int(v) and _in(v, *bounds)
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, Real) or not math.isfinite(float(v)):
        return False
    return _in(float(v), *bounds)


def _in_range_value(name: str):
    """Values of ``name`` inside its documented range, bounds included."""
    if name == "hidden":
        return st.lists(st.integers(1, 600), min_size=1, max_size=3)
    if name == "target_update":
        return st.sampled_from(["hard", "polyak"])
    kind, low, low_in, high, high_in = RANGES[name]
    if kind == "int":
        return st.integers(low, high if high is not None else 10**7)
    top = high if high is not None else 1e6
    inside = st.floats(low, top, exclude_min=not low_in, exclude_max=high is not None and not high_in)
    bounds = [v for v, included in ((low, low_in), (high, high_in)) if v is not None and included]
    return inside | st.sampled_from(bounds) if bounds else inside


@st.composite
def overrides(draw):
    keys = draw(st.lists(st.sampled_from(NAMES + ["bogus"]), max_size=4, unique=True))
    out = {}
    for k in keys:
        # mostly in range, so that most dicts build and their values are checked
        hostile = k == "bogus" or draw(st.integers(0, 2)) == 2
        out[k] = draw(HOSTILE if hostile else _in_range_value(k))
    return out


BUILT = {"configs": 0, "refused": 0, "examples": 0}


@given(overrides())
def _config_from_any_dict(over):
    BUILT["examples"] += 1
    bad = [k for k, v in over.items() if not _valid(k, v)]
    d = {**DEFAULTS, **over}
    if bad:
        with pytest.raises((TypeError, ValueError)) as info:
            DDQNConfig.from_dict(d)
        assert any(k in str(info.value) for k in bad), (bad, str(info.value))
        BUILT["refused"] += 1
        return
    c = DDQNConfig.from_dict(d)  # every value in its range: it must build
    BUILT["configs"] += 1
    for name in NAMES:
        v, want = getattr(c, name), d[name]
        if name == "hidden":
            assert type(v) is tuple and v == tuple(int(h) for h in want) and all(type(h) is int for h in v)
        elif name in RANGES and RANGES[name][0] == "float":
            assert type(v) is float and v == float(want) and math.isfinite(v), name
        elif name in RANGES:
            assert type(v) is int and v == want, name
        else:
            assert v == want, name
        assert _valid(name, v), (name, v)  # every documented range, defaults included


def test_ddqn_config_from_any_dict():
    BUILT.update(configs=0, refused=0, examples=0)
    _config_from_any_dict()
    # both branches are common: many examples build a config and check its values
    assert min(BUILT["configs"], BUILT["refused"]) >= BUILT["examples"] // 4, BUILT


@pytest.mark.parametrize(
    "name,value", [("gamma", 1.5), ("tau", 0.0), ("huber_delta", -1.0), ("grad_clip", 0.0), ("reward_scale", -2.0)]
)
def test_ddqn_config_range_refusal_names_the_field(name, value):
    assert not _valid(name, value)
    with pytest.raises(ValueError, match=name):
        DDQNConfig.from_dict({**DEFAULTS, name: value})


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    agent = DDQNAgent(4, 3, DDQNConfig(hidden=(8,)))
    path = save_policy(tmp_path_factory.mktemp("p") / "p.pt", agent, "test-v1", {"sensor": "test"})
    data = path.read_bytes()
    # the checksummed payload's bytes, read back with torch alone: stored raw in the file
    payload = torch.load(path, weights_only=True)["payload"].numpy().tobytes()
    assert data.count(payload) == 1
    where = (data.find(payload), data.find(payload) + len(payload))
    return path, data, {k: v.clone() for k, v in agent.online.state_dict().items()}, where


def _same(agent, weights) -> None:
    state = agent.online.state_dict()
    assert set(state) == set(weights)
    for k, v in state.items():
        assert torch.equal(v, weights[k]), k


def test_unflipped_policy_loads_the_saved_weights(policy, tmp_path):
    path, data, weights, _ = policy
    copy = tmp_path / "copy.pt"
    copy.write_bytes(data)
    agent, meta = load_policy(copy, 4, 3, "test-v1")
    _same(agent, weights)
    assert meta == {"sensor": "test"}


#: every error load_policy documents for a bad file (hsr.rl.policy)
DOCUMENTED = re.compile(
    r"not a readable hsr policy file|is not an hsr policy file|without its payload or checksum"
    r"|corrupt \(SHA-256 checksum mismatch\)|payload is not a dict|format version|policy file has no"
    r"|policy file's .* is not|non-finite values|config is invalid|do not fit the network|has shape"
    r"|expects observations|actions; the environment"
)
FLIPS = {"loaded": 0, "checksum": 0, "examples": 0}


@given(
    st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(1, 255)), min_size=1, max_size=8),
    st.booleans(),
)
def _flipped_policy_bytes(policy, tmp_path_factory, flips, in_payload):
    """``in_payload``: every flip lands inside the checksummed payload (else anywhere); a
    changed payload, the rest of the file intact, is refused by its checksum."""
    path, data, weights, (lo, hi) = policy
    FLIPS["examples"] += 1
    bad = bytearray(data)
    start, size = (lo, hi - lo) if in_payload else (0, len(bad))
    for where, mask in flips:
        bad[start + int(where * size)] ^= mask
    target = tmp_path_factory.mktemp("flip") / "p.pt"
    target.write_bytes(bytes(bad))
    outside_same = bad[:lo] == data[:lo] and bad[hi:] == data[hi:]
    if outside_same and bad[lo:hi] != data[lo:hi]:  # (flips at one place may cancel out)
        with pytest.raises(ValueError) as info:
            load_policy(target, 4, 3, "test-v1")
        assert str(info.value) == f"{target}: policy file is corrupt (SHA-256 checksum mismatch)"
        FLIPS["checksum"] += 1
        return
    try:
        agent, meta = load_policy(target, 4, 3, "test-v1")
    except ValueError as e:
        assert str(target) in str(e) and DOCUMENTED.search(str(e)), str(e)
        return
    FLIPS["loaded"] += 1
    _same(agent, weights)
    assert meta == {"sensor": "test"}


def test_flipped_policy_bytes_never_load_other_weights(policy, tmp_path_factory):
    FLIPS.update(loaded=0, checksum=0, examples=0)
    _flipped_policy_bytes(policy, tmp_path_factory)
    assert FLIPS["checksum"] >= FLIPS["examples"] // 4, FLIPS  # the checksum is exercised


# ------------------------------------------------------------------ robot logs through hsr scan

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/: io_logs
import io_logs as L  # noqa: E402  (rosbags only when a log is written)
from hsr.layout import DEFAULT_PLANNER  # noqa: E402

SUFFIX = {"ros1": ".bag", "mcap": ".mcap", "ros2-sqlite3": "", "ros2-mcap": ""}
FOOT = L.mount(0.02, 0.0, 0.01, 0.0)  # base_link in base_footprint
RANGE_MIN, RANGE_MAX = DEFAULT_PLANNER.range_min, DEFAULT_PLANNER.range_max
CAMERA_MIN_DEPTH = 0.05  # the simulator camera's Min-Z: ScanConfig's default too-close floor (docs/io.md)
# The /hsr/scan messages of an output. The examples of a derandomized test follow its source,
# so the tests below keep calling this name.
_written = L.read_scans


@pytest.fixture(scope="module")
def io_logs():
    pytest.importorskip("rosbags")
    return L


def _convert(src, out, **config):
    """``hsr.io.convert``'s report, or the ValueError (BagError) it documents for bad input:
    ``hsr scan`` prints its first line and exits 2 (tests/test_io.py checks that)."""
    from hsr.io import ScanConfig, convert

    try:
        return convert(src, out, ScanConfig(**config)), None
    except ValueError as e:
        assert str(e) and "Traceback" not in str(e), repr(e)
        return None, str(e).splitlines()[0]


def _mount(x, y, yaw, dz=0.0) -> np.ndarray:
    """A level camera body 0.15 m (+ dz) above the base."""
    return L.mount(x, y, 0.15 + dz, yaw)


def _tf_messages(r, opt) -> list[list]:
    """The /tf_static messages of a recipe, (parent, child, 4x4) each."""
    edges = [("base_footprint", "base_link", FOOT)] if r["footprint"] else []
    for c in ("a", "b"):
        edges += [("base_link", f"{c}_link", _mount(*r["mounts"][c])), (f"{c}_link", f"{c}_opt", opt)]
    damage = r["tf"]
    if damage == "republished":
        return [edges, list(edges)]
    if damage == "dropped edge":
        edges.pop(r["dropped"] % len(edges))
    elif damage == "cycle through the base":
        edges.append(("a_opt", "base_link", np.eye(4)))
    elif damage == "self loop":
        f = ("odom", "base_link", "base_footprint", "b_opt", "b_link")[r["dropped"]]
        edges.append((f, f, np.eye(4)))
    elif damage == "two parents":
        edges.append(("odom", "a_link", _mount(*r["mounts"]["a"])))
    elif damage == "two transforms":
        edges.append(("base_link", "a_link", _mount(*r["mounts"]["a"], dz=0.1)))
    return [edges]


def _model_tree(messages):
    """child -> (parent, 4x4), or the error an ambiguous tree must give."""
    tree = {}
    for edges in messages:
        for parent, child, m in edges:
            if child in tree:
                if tree[child][0] != parent:
                    return None, rf"frame '{child}' has two parents"
                if not np.allclose(tree[child][1], m, atol=1e-6):
                    return None, rf"frame '{child}' is given two different transforms"
                continue
            tree[child] = (parent, m)
    return tree, None


def _model_pose(tree, frame: str, base: str):
    """The pose of ``frame`` in ``base`` by composing the tree's edges, or the error."""

    def up(f):
        out, pose = {f: np.eye(4)}, np.eye(4)
        while f in tree:
            parent, m = tree[f]
            if parent in out:
                return None
            pose = m @ pose
            out[parent] = pose
            f = parent
        return out

    a, b = up(frame), up(base)
    if a is None or b is None:
        return "form a cycle"
    for ancestor, pose in a.items():
        if ancestor in b:
            return np.linalg.inv(b[ancestor]) @ pose
    return f"does not link it to the base frame '{base}'"


def _write_recipe(r, path: Path) -> Path:
    cam = L.Pinhole() if r["cx"] is None else L.Pinhole(cx_override=r["cx"])
    ids = ["a_opt" if r["change_at"] is None or k < r["change_at"] else "b_opt" for k in range(r["n"])]
    frames = [(100 + 0.1 * k, ids[k], np.full((cam.height, cam.width), r["wall"])) for k in range(r["n"])]

    def extra(log):
        mixed = r["mixed"]
        t = 100.0
        if mixed == "depth":
            log.write(L.DEPTH_TOPIC, "sensor_msgs/msg/CameraInfo", t, log.info(t, "a_opt", cam))
        elif mixed == "info":
            log.write(L.INFO_TOPIC, "sensor_msgs/msg/Image", t, log.image(t, "a_opt", frames[0][2], "32FC1"))
        elif mixed in ("odom", "tf", "/other"):
            topic = {"odom": "/odom", "tf": "/tf_static", "/other": "/other"}[mixed]
            log.write(topic, "sensor_msgs/msg/LaserScan", t, log.laser(t, np.ones(8)))
        if mixed in ("laser", "/other"):
            log.write("/scan" if mixed == "laser" else "/other", "nav_msgs/msg/Odometry", t, log.odom(t, (0, 0, 0)))
        if r["laser"] is not None:
            field, value = r["laser"]
            for k in range(r["n"]):
                log.write(
                    "/scan",
                    "sensor_msgs/msg/LaserScan",
                    frames[k][0],
                    log.laser(frames[k][0], np.ones(360), **{field: value}),
                )

    return L.write_frames(
        path,
        r["fmt"],
        frames,
        cam=cam,
        tf=_tf_messages(r, L.optical()),
        encoding=r["encoding"],
        odom_child=r["odom_child"],
        extra=extra,
    )


def _expected_errors(r, opt) -> tuple[list[str], dict]:
    """The errors the recipe must end in (any one of them; none: it must convert), and per
    frame id the model's pose of the camera frame in the base."""
    errors = []
    used = {"depth", "info", "tf"} | ({"odom"} if r["odom_child"] else set()) | ({"laser"} if r["laser"] else set())
    if r["mixed"] in used:
        errors.append(r"carries 2 message types")
    if r["laser"] is not None:
        field, value = r["laser"]
        a0, inc = (value, 2 * math.pi / 360) if field == "angle_min" else (0.0, value)
        with np.errstate(all="ignore"):
            angles = a0 + inc * np.arange(360)
        if inc == 0 or not np.all(np.isfinite(angles)):
            errors.append(r"/scan: LaserScan")
    if r["cx"] is not None:
        if not math.isfinite(r["cx"]):
            errors.append(r"non-finite principal point")
        elif not -0.5 <= r["cx"] <= 63.5:
            errors.append(r"the principal point cx=\S+ lies outside the image")
    tree, ambiguous = _model_tree(_tf_messages(r, opt))
    poses = {}
    if ambiguous:
        errors.append(ambiguous)
    else:
        base = "base_footprint" if r["odom_child"] == "base_footprint" else "base_link"
        for fid in ["a_opt"] + (["b_opt"] if r["change_at"] is not None else []):
            pose = _model_pose(tree, fid, base)
            if isinstance(pose, str):
                errors.append(re.escape(pose))
            else:
                poses[fid] = pose
    return errors, poses


LOGS = {"examples": 0, "converted": 0, "refused": 0, "near": 0, "changed": 0}


@settings(max_examples=max(1, settings().max_examples // 2))  # a log costs about 0.1 s
@given(log_recipes())
def _hostile_logs(io_logs, tmp_path_factory, r):
    LOGS["examples"] += 1
    tmp = tmp_path_factory.mktemp("log")
    src = _write_recipe(r, tmp / f"in{SUFFIX[r['fmt']]}")
    out = tmp / "out.bag"
    opt = L.optical()
    errors, poses = _expected_errors(r, opt)
    report, err = _convert(
        src,
        out,
        depth_topics=(L.DEPTH_TOPIC,),
        odom_topic="/odom" if r["odom_child"] else None,
        laser_topic="/scan" if r["laser"] is not None else None,
    )
    if errors:
        assert err is not None, (r, errors)
        assert any(re.search(e, err) for e in errors), (r, errors, err)
        assert not out.exists() and [p.name for p in tmp.iterdir()] == [src.name], list(tmp.iterdir())
        LOGS["refused"] += 1
        return
    assert err is None, (r, err)
    LOGS["converted"] += 1
    ranges, sources, frames = _written(out)
    base = "base_footprint" if r["odom_child"] == "base_footprint" else "base_link"
    assert len(ranges) == r["n"] and set(frames) == {base}
    assert np.all((ranges >= np.float32(RANGE_MIN)) & (ranges <= np.float32(RANGE_MAX))) and np.all(sources <= 4)
    if r["change_at"] is not None:
        LOGS["changed"] += 1
        assert any("the message frame changes mid-log ('a_opt', 'b_opt')" in n for n in report.notes), report.notes
    if r["cx"] is not None or not math.isfinite(r["wall"]) and r["wall"] < 0:
        return  # an off-centre view, or REP-117 -inf pixels: the range band only
    from hsr.layout import make_layout
    from hsr.names import DEFAULT_LAYOUT

    angles = make_layout(DEFAULT_LAYOUT, 90.0).slot_angles
    delta = math.radians(1.0) + math.radians(90.0 / 64)  # the aperture plus a pixel's footprint
    d = r["wall"]
    for k in range(r["n"]):
        fid = "a_opt" if r["change_at"] is None or k < r["change_at"] else "b_opt"
        body = poses[fid] @ np.linalg.inv(opt)
        # too close: nearer than the camera's Min-Z or than the depth at which a return of a
        # level camera can lie inside range_min of the base (range_min - a . t)
        axis_t = body[0, 0] * body[0, 3] + body[1, 0] * body[1, 3]
        near = math.isfinite(d) and d < max(CAMERA_MIN_DEPTH, RANGE_MIN - axis_t)
        LOGS["near"] += near
        for j in np.flatnonzero(sources[k] == 0):
            if not math.isfinite(d):  # nothing before the camera: no return
                assert ranges[k, j] == np.float32(RANGE_MAX), (r, k, j, ranges[k])
                continue
            bracket = L.wall_bracket(angles[j], d, body, delta)
            if bracket is None:
                continue
            if near:  # never free space: the planner's range_min
                assert ranges[k, j] == np.float32(RANGE_MIN), (r, k, j, ranges[k])
            else:
                lo, hi = (min(v, RANGE_MAX) for v in bracket)
                tol = 2e-4 + 1e-4 * hi
                assert lo - tol <= ranges[k, j] <= hi + tol, (r, k, j, ranges[k, j], bracket)


def test_hostile_logs_are_converted_or_refused_as_the_model_says(io_logs, tmp_path_factory):
    LOGS.update(examples=0, converted=0, refused=0, near=0, changed=0)
    _hostile_logs(io_logs, tmp_path_factory)
    # both outcomes common; near walls and frame changes reach the geometry check
    n = LOGS["examples"]
    assert min(LOGS["converted"], LOGS["refused"]) >= n // 5 and LOGS["near"] and LOGS["changed"], LOGS


DAMAGED = {"examples": 0, "converted": 0, "refused": 0}


@pytest.fixture(scope="module")
def intact_logs(io_logs, tmp_path_factory):
    """One small log per format: 4 depth frames of a wall, CameraInfo, /tf_static, odometry, laser."""
    tmp = tmp_path_factory.mktemp("intact")
    frames = [(100 + 0.1 * k, "cam_opt", np.full((4, 64), 0.8)) for k in range(4)]

    def laser(log):
        for t, _, _ in frames:
            log.write("/scan", "sensor_msgs/msg/LaserScan", t, log.laser(t, np.ones(360)))

    tf = L.camera_tf(("cam", _mount(0.05, 0.0, 0.0)))
    return {
        fmt: L.write_frames(tmp / f"{fmt}{SUFFIX[fmt]}", fmt, frames, tf=tf, odom_child="base_link", extra=laser)
        for fmt in LOG_FORMATS
    }


@settings(max_examples=max(1, settings().max_examples * 2 // 5))
@given(st.sampled_from(LOG_FORMATS), st.integers(0, 7), LOG_DAMAGE)
def _damaged_logs(io_logs, intact_logs, tmp_path_factory, fmt, which, damage):
    DAMAGED["examples"] += 1
    tmp = tmp_path_factory.mktemp("damaged")
    good = intact_logs[fmt]
    src = tmp / good.name
    if good.is_dir():
        shutil.copytree(good, src)
    else:
        shutil.copy(good, src)
    files = [src] if src.is_file() else sorted(src.iterdir())
    target = files[which % len(files)]
    kind, how = damage
    data = bytearray(target.read_bytes())
    if kind == "truncate":
        target.write_bytes(bytes(data[: int(how * len(data))]))
    elif kind == "flip":
        for where, mask in how:
            data[int(where * len(data))] ^= mask
        target.write_bytes(bytes(data))
    elif kind == "empty":
        target.write_bytes(b"")
    else:
        target.unlink()
    out = tmp / "out.bag"
    _, err = _convert(src, out, depth_topics=(L.DEPTH_TOPIC,), odom_topic="/odom", laser_topic="/scan")
    if err is not None:
        assert not out.exists() and not [p for p in tmp.iterdir() if p.name.startswith(".out")]
        DAMAGED["refused"] += 1
        return
    DAMAGED["converted"] += 1  # a flip the formats do not check: the scans are still in the band
    ranges, sources, _ = _written(out)
    assert 1 <= len(ranges) <= 4
    assert np.all((ranges >= np.float32(RANGE_MIN)) & (ranges <= np.float32(RANGE_MAX))) and np.all(sources <= 4)


def test_damaged_logs_of_every_format_convert_or_are_refused(io_logs, intact_logs, tmp_path_factory):
    DAMAGED.update(examples=0, converted=0, refused=0)
    _damaged_logs(io_logs, intact_logs, tmp_path_factory)
    assert DAMAGED["refused"] >= DAMAGED["examples"] // 2, DAMAGED  # most damage is caught
