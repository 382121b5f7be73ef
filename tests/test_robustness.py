"""Hostile input outside the CLI: file modes, policy and checkpoint file checks, config
validation, and the NavEnv memory leak (docs/robustness.md)."""

from __future__ import annotations

import hashlib
import io
import math
import os
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch
from hsr._io import (
    OutputInUse,
    atomic_write,
    check_apart,
    check_output_dir,
    check_output_file,
    hidden_prefix,
    lock_path,
    output_lock,
    remove_stale_temporaries,
    rename_noreplace,
    temporary,
)

sys.path.insert(0, os.path.dirname(__file__))
from deny_below import deny_creating_below  # noqa: E402
from hsr.rl import DDQNAgent, DDQNConfig, ReplayBuffer
from hsr.rl.config import MAX_TORCH_THREADS
from hsr.rl.policy import POLICY_FORMAT, POLICY_VERSION, load_policy, load_policy_file, save_policy, save_versioned
from hsr.rl.train import CHECKPOINT_FORMAT, CHECKPOINT_VERSION, load_checkpoint, save_checkpoint

SMALL = DDQNConfig(hidden=(8,))


# --- atomic writes ----------------------------------------------------------------------------


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_atomic_write_applies_the_umask(tmp_path, mask):
    old = os.umask(mask)
    try:
        atomic_write(tmp_path / "f.txt", lambda tmp: Path(tmp).write_text("x"))
        plain = tmp_path / "plain.txt"
        plain.write_text("x")  # what open() gives: the reference
    finally:
        os.umask(old)
    got = stat.S_IMODE(os.stat(tmp_path / "f.txt").st_mode)
    assert got == 0o666 & ~mask == stat.S_IMODE(os.stat(plain).st_mode)


def test_output_checks_name_the_argument(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ValueError, match=r"--out .*not a directory"):
        check_output_dir(f, "--out")
    with pytest.raises(ValueError, match=r"--json .*is a directory"):
        check_output_file(tmp_path, "--json")
    with pytest.raises(ValueError, match=r"--json .*file"):
        check_output_file(f / "x.json", "--json")
    check_output_file(tmp_path / "new" / "deeper" / "x.json", "--json")  # creates nothing, leaves no probe
    check_output_dir(tmp_path / "new" / "run", "--out")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_output_checks_catch_a_read_only_folder(tmp_path, monkeypatch):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    if os.geteuid() == 0:  # root writes into read-only folders: deny it as the kernel would others
        deny_creating_below(ro, monkeypatch.setattr)
    try:
        for check, target in ((check_output_dir, ro / "run"), (check_output_file, ro / "run" / "x.json")):
            with pytest.raises(ValueError, match=r"^--out .*/ro/run.*: Permission denied$"):
                check(target, "--out")
            assert list(ro.iterdir()) == []  # no folder, no probe left behind
        check_output_dir(tmp_path / "rw", "--out")  # a writable sibling passes
    finally:
        ro.chmod(0o700)


# --- inputs and outputs apart ---------------------------------------------------------------------


def test_check_apart_refuses_what_would_destroy_an_input(tmp_path):
    src = tmp_path / "in.bag"
    src.write_bytes(b"log")
    (tmp_path / "sym.bag").symlink_to(src)
    os.link(src, tmp_path / "hard.bag")
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "bag.db3").write_bytes(b"db")
    inputs = {"the input": src}
    for same in (src, tmp_path / "sym.bag", tmp_path / "hard.bag", tmp_path / "." / "in.bag"):
        with pytest.raises(ValueError, match=r"^--json .*: is the same file as the input; choose another --json$"):
            check_apart(inputs, {"--json": same})
    with pytest.raises(ValueError, match=r"^--out .*: holds the input .*in.bag"):
        check_apart(inputs, {"--out": tmp_path})  # a folder replaced whole, the input inside
    with pytest.raises(ValueError, match=r"^--out .*bag.db3: lies inside the input"):
        check_apart({"the input": bag}, {"--out": bag / "bag.db3"})
    with pytest.raises(ValueError, match=r"^--json .*o.bag: is the same path as --out"):
        check_apart(inputs, {"--out": tmp_path / "o.bag", "--json": tmp_path / "o.bag"})
    with pytest.raises(ValueError, match=r"^--rrd .*: lies inside --out .*, which is replaced whole"):
        check_apart(inputs, {"--out": tmp_path / "o", "--rrd": tmp_path / "o" / "r.rrd"})
    # a folder written into may hold the input and other outputs; two such folders may coincide
    check_apart(inputs, {"--out": tmp_path, "--rrd": tmp_path / "r.rrd"}, folders=("--out",))
    check_apart({}, {"--out": tmp_path / "r", "--cache": tmp_path / "r"}, folders=("--out", "--cache"))
    check_apart(inputs, {"--out": tmp_path / "o.bag", "--json": tmp_path / "o.json"})  # siblings


# --- one writer per output --------------------------------------------------------------------------


def _racer(kind, path, barrier, results, hold):
    """One of several processes: all leave ``barrier`` together, then try ``kind`` on
    ``path``; each reports (its pid, what happened)."""
    try:
        if kind == "lock":
            barrier.wait()
            try:
                with output_lock(path, "--out"):
                    results.put((os.getpid(), "won"))
                    hold.wait()  # held until every racer has tried
            except OutputInUse as e:
                results.put((os.getpid(), ("busy", e.pid, str(e))))
        else:  # "rename": each renames its own finished temporary onto path
            tmp = temporary(path, folder=kind == "rename-dir")
            if kind == "rename-dir":
                (tmp / "who").write_text(str(os.getpid()))
            else:
                tmp.write_text(str(os.getpid()))
            barrier.wait()
            try:
                rename_noreplace(tmp, path)
                results.put((os.getpid(), "won"))
            except FileExistsError:
                results.put((os.getpid(), ("exists", tmp.exists())))
    except BaseException as e:  # noqa: BLE001 - reported to the test, not lost in the child
        results.put((os.getpid(), ("error", repr(e))))


def _race(kind, path, n=4):
    import multiprocessing

    ctx = multiprocessing.get_context("fork")  # the racers use only hsr._io
    barrier, results, hold = ctx.Barrier(n), ctx.Queue(), ctx.Event()
    procs = [ctx.Process(target=_racer, args=(kind, path, barrier, results, hold)) for _ in range(n)]
    for p in procs:
        p.start()
    got = [results.get(timeout=60) for _ in range(n)]
    hold.set()
    for p in procs:
        p.join(60)
    assert all(p.exitcode == 0 for p in procs)
    return got


def test_racing_lockers_exactly_one_wins_and_the_others_name_it(tmp_path):
    out = tmp_path / "o.bag"
    got = _race("lock", out)
    won = [pid for pid, what in got if what == "won"]
    assert len(won) == 1, got
    for pid, what in got:
        if pid != won[0]:
            assert what[0] == "busy" and what[1] == won[0], what
            assert what[2] == f"--out {out}: in use by process {won[0]} (another hsr writing it); " + (
                "wait for it or choose another --out"
            )
    assert list(tmp_path.iterdir()) == []  # the lock file went with its holder


@pytest.mark.parametrize("kind", ["rename", "rename-dir"])
def test_racing_commits_exactly_one_wins_and_nothing_is_replaced(tmp_path, kind):
    out = tmp_path / "o"
    got = _race(kind, out)
    won = [pid for pid, what in got if what == "won"]
    assert len(won) == 1, got
    assert all(what == ("exists", True) for pid, what in got if pid != won[0]), got  # each loser keeps its own
    assert (out / "who" if kind == "rename-dir" else out).read_text() == str(won[0])


@pytest.mark.parametrize("kind", ["file", "folder"])
def test_rename_noreplace_without_renameat2(tmp_path, monkeypatch, kind):
    """The fallbacks (a hard link for a file, an exclusive mkdir for a folder) refuse the
    same way where renameat2 is missing."""
    import hsr._io

    monkeypatch.setattr(hsr._io, "_renameat2", lambda *a: False)
    src, dst = tmp_path / "src", tmp_path / "dst"
    (src.mkdir() if kind == "folder" else src.write_text("new"))
    (dst.mkdir() if kind == "folder" else dst.write_text("old"))
    if kind == "folder":
        (dst / "keep").write_text("old")
    with pytest.raises(FileExistsError):
        rename_noreplace(src, dst)
    assert src.exists() and (dst / "keep" if kind == "folder" else dst).read_text() == "old"
    other = tmp_path / "other"
    rename_noreplace(src, other)
    assert not src.exists() and (other.is_dir() if kind == "folder" else other.read_text() == "new")


def test_a_lock_whose_process_is_gone_is_taken_over(tmp_path):
    out = tmp_path / "run"
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    lock_path(out).write_text(f"{dead.pid}\n")  # what a killed holder leaves
    with output_lock(out, "--out") as lock:
        assert lock == lock_path(out) and lock.read_text() == f"{os.getpid()}\n"
        with output_lock(out, "--out"):  # re-entrant within the process
            pass
        assert lock.exists()
    assert list(tmp_path.iterdir()) == []
    # a holder killed while holding it (SIGKILL: nothing of it runs)
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from hsr._io import output_lock\n"
            "with output_lock(sys.argv[1], '--out'):\n    print('HELD', flush=True); time.sleep(600)",
            str(out),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "HELD"
        with pytest.raises(OutputInUse) as e:
            with output_lock(out, "--out"):
                pass
        assert e.value.pid == holder.pid
    finally:
        holder.kill()
        holder.wait()
    assert lock_path(out).read_text() == f"{holder.pid}\n"  # left behind, stale
    with output_lock(out, "--out"):
        pass


def test_the_lock_removes_the_folders_it_made_and_stale_temporaries(tmp_path):
    out = tmp_path / "a" / "b" / "o.bag"
    with output_lock(out, "--out"):
        assert out.parent.is_dir()
    assert not (tmp_path / "a").exists()  # nothing was written: the folders go too
    out.parent.mkdir(parents=True)
    stale = [temporary(out), temporary(out, folder=True)]
    (stale[1] / "out.bag").write_bytes(b"half")
    other = temporary(out.with_name("o.bag.json"))  # another output's, whose name starts the same
    assert sorted(remove_stale_temporaries(out)) == sorted(stale)
    assert [p.name for p in out.parent.iterdir()] == [other.name]


def test_hidden_names_fit_any_valid_name(tmp_path):
    """A temporary of a 244-character name was 258 characters long: NAME_MAX is 255 bytes."""
    names = ["n" * (n - 4) + ".bag" for n in (5, 200, 215, 216, 244, 255)] + ["é" * 110, "é" * 127]  # bytes: 2 each
    for name in names:
        size = len(os.fsencode(name))
        prefix = hidden_prefix(name)
        if size <= 215:
            assert prefix == f".{name}."  # readable: the output's own name
        else:
            assert prefix.startswith(f".{name[:32]}~") and len(os.fsencode(prefix)) <= 32 * 2 + 19
        tmp = temporary(tmp_path / name)
        assert tmp.name.startswith(prefix) and len(os.fsencode(tmp.name)) <= 255
        assert len(os.fsencode(lock_path(tmp_path / name).name)) <= 255
        atomic_write(tmp_path / name, lambda t: Path(t).write_text("x"))
        assert (tmp_path / name).read_text() == "x"
        tmp.unlink()
    assert len({hidden_prefix("n" * 250 + str(i)) for i in range(3)}) == 3  # one head, three digests


# --- policy files -------------------------------------------------------------------------------


def _agent():
    torch.manual_seed(0)
    return DDQNAgent(4, 3, SMALL)


def _contents(agent, **over):
    c = {
        "config": agent.config.to_dict(),
        "obs_dim": 4,
        "n_actions": 3,
        "observation_layout": "t-v1",
        "meta": {},
        "weights": agent.online.state_dict(),
    }
    c.update(over)
    return c


def _write_container(path, contents, digest=None):
    """A version-2 file written by hand (bypassing save_versioned's checks)."""
    buf = io.BytesIO()
    torch.save(contents, buf)
    payload = buf.getvalue()
    torch.save(
        {
            "format": POLICY_FORMAT,
            "version": POLICY_VERSION,
            "sha256": digest or hashlib.sha256(payload).hexdigest(),
            "payload": torch.frombuffer(bytearray(payload), dtype=torch.uint8),
        },
        path,
    )
    return payload


def test_policy_checksum_catches_a_flipped_payload_byte(tmp_path):
    agent = _agent()
    path = tmp_path / "p.pt"
    payload = _write_container(path, _contents(agent))
    data = bytearray(path.read_bytes())
    # a window of the payload found once in the file (zip padding is zeros everywhere)
    for i in range(len(payload) // 2, len(payload) - 32, 32):
        window = payload[i : i + 32]
        if bytes(data).count(window) == 1:
            break
    at = bytes(data).find(window)
    assert at > 0
    data[at] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=rf"{path}.*(checksum|corrupt)"):
        load_policy(path, 4, 3, "t-v1")


def test_policy_file_structure_errors(tmp_path):
    agent = _agent()
    p = tmp_path / "p.pt"
    for over, msg in [({"weights": None}, "'weights' is not a dict"), ({"obs_dim": "4"}, "'obs_dim' is not an int")]:
        _write_container(p, _contents(agent, **over))
        with pytest.raises(ValueError, match=msg):
            load_policy(p, 4, 3, "t-v1")
    c = _contents(agent)
    del c["meta"]
    _write_container(p, c)
    with pytest.raises(ValueError, match="has no 'meta'"):
        load_policy(p, 4, 3, "t-v1")
    w = dict(agent.online.state_dict())
    k = next(iter(w))
    w[k] = torch.zeros(w[k].shape[0] + 1, *w[k].shape[1:])
    _write_container(p, _contents(agent, weights=w))
    with pytest.raises(ValueError, match=rf"{k!r} has shape"):
        load_policy(p, 4, 3, "t-v1")
    w = dict(agent.online.state_dict())
    w.pop(k)
    _write_container(p, _contents(agent, weights=w))
    with pytest.raises(ValueError, match="missing"):
        load_policy(p, 4, 3, "t-v1")
    _write_container(p, _contents(agent), digest="0" * 64)
    with pytest.raises(ValueError, match="checksum"):
        load_policy(p, 4, 3, "t-v1")


def test_non_finite_weights_are_neither_saved_nor_loaded(tmp_path):
    agent = _agent()
    with torch.no_grad():
        next(agent.online.parameters()).view(-1)[3] = math.nan
    with pytest.raises(ValueError, match="refusing to save policy.*non-finite"):
        save_policy(tmp_path / "p.pt", agent, "t-v1", {})
    assert not (tmp_path / "p.pt").exists()
    _write_container(tmp_path / "q.pt", _contents(agent))  # a file someone else wrote
    with pytest.raises(ValueError, match="non-finite"):
        load_policy(tmp_path / "q.pt", 4, 3, "t-v1")


def test_version_1_policy_files_still_load_with_their_checks(tmp_path):
    agent = _agent()
    legacy = {"format": POLICY_FORMAT, "version": 1, **_contents(agent)}
    torch.save(legacy, tmp_path / "v1.pt")
    loaded, _ = load_policy(tmp_path / "v1.pt", 4, 3, "t-v1")
    x = np.ones(4, np.float32)
    np.testing.assert_array_equal(loaded.q_values(x), agent.q_values(x))
    del legacy["weights"]
    torch.save(legacy, tmp_path / "v1.pt")
    with pytest.raises(ValueError, match="has no 'weights'"):
        load_policy(tmp_path / "v1.pt", 4, 3, "t-v1")
    torch.save({**legacy, "version": 7}, tmp_path / "v7.pt")
    with pytest.raises(ValueError, match="version 7"):
        load_policy(tmp_path / "v7.pt", 4, 3, "t-v1")


def test_shipped_policies_are_checksummed():
    from hsr.rl import shipped_policies

    for name, path in shipped_policies().items():
        blob = torch.load(path, map_location="cpu", weights_only=True)
        assert blob["version"] == POLICY_VERSION, name
        assert hashlib.sha256(blob["payload"].numpy().tobytes()).hexdigest() == blob["sha256"], name
        load_policy_file(name)


# --- checkpoints --------------------------------------------------------------------------------


def _checkpoint(tmp_path):
    agent = _agent()
    replay = ReplayBuffer(16, 4)
    replay.add(np.zeros(4, np.float32), 1, 0.5, np.ones(4, np.float32), False, 0.99)
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(
        path, agent, replay, np.random.default_rng(0), {"step": 1, "episode": 0, "wall_s": 0.0}, {"obs_dim": 4}
    )
    return path, agent


def test_checkpoint_roundtrip_and_checks(tmp_path):
    path, agent = _checkpoint(tmp_path)
    blob = load_checkpoint(path)
    for k, v in agent.online.state_dict().items():
        assert torch.equal(blob["agent"]["online"][k], v)
    assert blob["rng"]["numpy"] == np.random.default_rng(0).bit_generator.state
    contents = {k: v for k, v in blob.items()}
    del contents["rng"]
    buf = io.BytesIO()
    torch.save(contents, buf)
    payload = buf.getvalue()
    torch.save(
        {
            "format": CHECKPOINT_FORMAT,
            "version": CHECKPOINT_VERSION,
            "sha256": hashlib.sha256(payload).hexdigest(),
            "payload": torch.frombuffer(bytearray(payload), dtype=torch.uint8),
        },
        path,
    )
    with pytest.raises(ValueError, match=rf"{path}: checkpoint file has no 'rng'"):
        load_checkpoint(path)
    contents["rng"] = {"numpy": 1}
    save_versioned(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, contents, "checkpoint")
    with pytest.raises(ValueError, match="'rng' has no 'python', 'torch'"):
        load_checkpoint(path)


def test_checkpoint_with_non_finite_weights_is_refused(tmp_path):
    path, agent = _checkpoint(tmp_path)
    with torch.no_grad():
        next(agent.target.parameters()).view(-1)[0] = math.inf
    replay = ReplayBuffer(16, 4)
    with pytest.raises(ValueError, match="refusing to save checkpoint.*agent.target"):
        save_checkpoint(path, agent, replay, np.random.default_rng(0), {"step": 1, "episode": 0, "wall_s": 0.0}, {})
    load_checkpoint(path)  # the previous checkpoint is intact


# --- config validation --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "field,value,exc,msg",
    [
        ("lr", float("inf"), ValueError, "lr must be finite"),
        ("lr", float("nan"), ValueError, "lr must be finite"),
        ("gamma", float("nan"), ValueError, "gamma must be finite"),
        ("tau", -float("inf"), ValueError, "tau must be finite"),
        ("grad_clip", 1e400, ValueError, "grad_clip must be finite"),
        ("torch_threads", 100_000, ValueError, "torch_threads must be <="),
        ("torch_threads", MAX_TORCH_THREADS + 1, ValueError, "torch_threads"),
        ("batch_size", 1.5, TypeError, "batch_size must be an int"),
        ("batch_size", True, TypeError, "batch_size must be an int"),
        ("seed", -1, ValueError, "seed must be in"),
        ("seed", 2**64, ValueError, "seed must be in"),
        ("hidden", (64, 2.5), TypeError, r"hidden\[1\]"),
        ("hidden", "64", TypeError, "hidden must be a sequence"),
        ("target_update", 3, ValueError, "target_update"),
    ],
)
def test_ddqn_config_rejects(field, value, exc, msg):
    with pytest.raises(exc, match=msg):
        DDQNConfig(**{field: value})


def test_ddqn_config_accepts_the_bounds():
    c = DDQNConfig(torch_threads=MAX_TORCH_THREADS, seed=2**63 - 1, lr=1, gamma=1)
    assert c.lr == 1.0 and type(c.lr) is float and c.torch_threads == MAX_TORCH_THREADS


# --- the NavEnv leak --------------------------------------------------------------------------

LEAK = """
import os, sys
from hsr.sim import NavEnv
def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
for _ in range(15):
    NavEnv(sensor="{sensor}").close()
before = rss()
for _ in range({n}):
    NavEnv(sensor="{sensor}").close()
print((rss() - before) / {n})
"""


@pytest.mark.skipif(not Path("/proc/self/statm").exists(), reason="RSS read from /proc")
@pytest.mark.parametrize("sensor", ["laser", "camera90"])
def test_navenv_create_close_does_not_leak(sensor):
    """Issue 16: each create/close leaked ~138 KB (pybullet keeps references to the mesh
    lists handed to createCollisionShape). 120 cycles in a fresh process after 15 of warm-up:
    the growth per cycle must stay far below the leak's (the allocator may still move a few
    pages)."""
    code = textwrap.dedent(LEAK.format(sensor=sensor, n=120))
    # torch, run by earlier tests in this process, sets TORCHINDUCTOR_CACHE_DIR; a child that
    # inherits it measured 243 KB per cycle on the laser (2026-12-18; 0.8 KB without it, in the
    # same pytest process; not understood): the cycle is measured in a fresh process's env.
    env = {k: v for k, v in os.environ.items() if not k.startswith("TORCHINDUCTOR")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True, env=env)
    per_cycle = float(out.stdout.strip().splitlines()[-1])
    assert per_cycle < 10_000, f"{per_cycle:.0f} bytes per NavEnv create/close"
