"""The hsr command under hostile input (issue 16), one test per defect, each in a subprocess
(``python -m hsr.cli``): one line on stderr naming the argument, exit status 2, no traceback,
nothing written; Ctrl-C: one line, status 130."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest


def hsr(*args: str, timeout: float = 120, cwd=None) -> subprocess.CompletedProcess:
    # A relative PYTHONPATH (PYTHONPATH=python) must still find hsr from another cwd.
    path = os.pathsep.join(os.path.abspath(p) for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p)
    return subprocess.run(
        [sys.executable, "-m", "hsr.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
        env={**os.environ, "PYTHONPATH": path},
    )


def _errors(r: subprocess.CompletedProcess) -> list[str]:
    """stderr without pybullet's banner."""
    return [ln for ln in r.stderr.splitlines() if ln.strip() and "pybullet build time" not in ln]


def refused(r: subprocess.CompletedProcess, *words: str) -> str:
    """Exit 2, no traceback, the last line names every word; returns that line."""
    assert r.returncode == 2, (r.returncode, r.stderr[-800:])
    assert "Traceback" not in r.stderr, r.stderr[-800:]
    line = _errors(r)[-1]
    for w in words:
        assert w in line, (w, line)
    return line


TRAIN = ("train", "--steps", "50", "--quiet")


# --- --set and flags ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "item,words",
    [
        ("torch_threads=100000", ["torch_threads", "<="]),  # segfaulted inside torch
        ("lr=1e400", ["lr", "finite"]),  # parsed as inf, trained NaN weights
        ("lr=NaN", ["lr", "finite"]),
        ("batch_size=1.5", ["batch_size", "int"]),
        ("bogus=1", ["--set", "bogus", "unknown"]),
        ("lr", ["--set", "KEY=VALUE"]),
        ("lr=abc", ["--set", "lr=abc", "JSON"]),
    ],
)
def test_train_set_errors_are_named(tmp_path, item, words):
    r = hsr(*TRAIN, "--out", tmp_path / "run", "--set", item)
    refused(r, *words)
    assert not (tmp_path / "run" / "policy.pt").exists()


@pytest.mark.parametrize(
    "item,words",
    [
        ("distance_base=0", ["--reward", "distance_base", "> 0"]),
        ("distance_base=inf", ["--reward", "distance_base", "finite"]),
        ("goal_bonus=abc", ["--reward", "goal_bonus=abc"]),
        ("bogus=1", ["--reward", "bogus", "unknown"]),
        ("goal_bonus", ["--reward", "KEY=VALUE"]),
    ],
)
@pytest.mark.parametrize("command", ["train", "eval"])
def test_reward_errors_are_named(tmp_path, item, words, command):
    args = (*TRAIN, "--out", tmp_path / "run") if command == "train" else ("eval", "--policy", "laser")
    refused(hsr(*args, "--reward", item), *words)
    assert not (tmp_path / "run").exists()


def test_resume_with_another_reward_is_refused(finished_run, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(finished_run, out)
    rows = _rows(out / "metrics.csv")
    args = ("train", "--steps", "300", "--quiet", "--out", out, "--world", "empty", "--set", "hidden=[8]", "--resume")
    refused(hsr(*args, "--reward", "distance_base=1", timeout=300), "reward", "distance_base")
    assert _rows(out / "metrics.csv") == rows


def test_set_takes_a_bare_word_for_a_string_field(tmp_path):
    """target_update=polyak (no JSON quotes) is accepted; the run itself is checked by
    test_rl, so a 1-step budget shows the flag got through."""
    r = hsr(
        "train",
        "--steps",
        "1",
        "--quiet",
        "--out",
        tmp_path / "run",
        "--set",
        "target_update=polyak",
        "--set",
        "hidden=[8]",
        "--world",
        "empty",
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-800:]


@pytest.mark.parametrize(
    "flag,value",
    [
        ("--minutes", "inf"),
        ("--minutes", "nan"),
        ("--minutes", "0"),
        ("--seed", "-1"),
        ("--seed", "1e20"),
        ("--seed", str(2**64)),
        ("--repeats", "0"),
    ],
)
def test_eval_numeric_flags_are_named(tmp_path, flag, value):
    r = hsr("eval", "--policy", "laser", flag, value, "--json", tmp_path / "r.json")
    refused(r, flag)
    assert not (tmp_path / "r.json").exists()


@pytest.mark.parametrize(
    "flag,value",
    [
        ("--seed", "-1"),
        ("--seed", "1e20"),
        ("--steps", "0"),
        ("--checkpoint-every", "-5"),
        ("--rrd-every", "0"),
        ("--aperture", "0"),
        ("--aperture", "-1"),
        ("--aperture", "nan"),
        ("--aperture", "inf"),
        ("--aperture", "200"),
        ("--aperture", "wide"),
    ],
)
def test_train_numeric_flags_are_named(tmp_path, flag, value):
    r = hsr(
        *[a for a in TRAIN if a != "50" and a != "--steps"], "--steps", "10", "--out", tmp_path / "run", flag, value
    )
    refused(r, flag)


def _parse(*argv):
    from hsr.cli import build_parser, resolve_setup

    args = build_parser().parse_args([str(a) for a in argv])
    resolve_setup(args)
    return args


def test_setup_flags_reach_the_cameras(tmp_path):
    # --aperture is degrees on the command line, radians in the library; a flag wins over the preset.
    import math

    from hsr.cli import _env_factory

    def homogenizers(*flags):
        env = _env_factory(_parse("train", "--steps", "1", "--sensor", "camera90", "--out", tmp_path, *flags))()
        try:
            cfg = env.config
            return (cfg.layout, cfg.estimator), [(h.aperture, h.mark_unseen) for h in env.pipeline.homogenizers]
        finally:
            env.close()

    one = pytest.approx(math.radians(1.0))
    # The default: the ablation's recommendation (aligned, reproject, +-1 degree, unseen estimated).
    assert homogenizers() == (("aligned", "reproject"), [(one, True)])
    # One flag away: the paper's reading (Table 1, Algorithms 1-3, whole-bin beams, nothing marked).
    assert homogenizers("--preset", "paper") == (("paper", "paper"), [(None, False)])
    assert homogenizers("--preset", "v1") == (("paper", "reproject"), [(None, False)])
    # Flags over a preset; "bin" and --no-mark-unseen undo the default's options.
    assert homogenizers("--preset", "paper", "--aperture", "2", "--mark-unseen") == (
        ("paper", "paper"),
        [(pytest.approx(math.radians(2.0)), True)],
    )
    assert homogenizers("--aperture", "bin", "--no-mark-unseen", "--estimator", "paper") == (
        ("aligned", "paper"),
        [(None, False)],
    )


def test_each_command_has_its_default_setup():
    from hsr import names

    assert _parse("eval", "--policy", "laser").setup == names.DEFAULT
    assert _parse("scan", "in.bag", "--out", "out.bag").setup == names.DEFAULT
    assert _parse("demo").setup == names.DEFAULT
    # hsr reproduce reproduces the paper: Table 3 is the paper's reading unless told otherwise.
    assert _parse("reproduce", "--plan").setup == names.SETUPS["paper"]
    assert _parse("reproduce", "--plan", "--preset", "recommended").setup == names.DEFAULT
    refused(hsr("eval", "--policy", "laser", "--preset", "best"), "--preset")


def test_eval_notes_a_policy_run_with_another_setup(tmp_path):
    # The shipped camera90 policy was trained with the default setup: no note with the default,
    # a note naming the preset that matches when run with the paper's.
    quiet = hsr("eval", "--policy", "camera90", "--sensor", "camera90", "--minutes", "0.05", "--repeats", "1")
    assert quiet.returncode == 0 and "note:" not in quiet.stderr
    r = hsr(
        *("eval", "--policy", "camera90", "--sensor", "camera90", "--minutes", "0.05", "--repeats", "1"),
        *("--preset", "paper"),
    )
    assert r.returncode == 0 and "note:" in r.stderr and "--preset recommended" in r.stderr
    # The laser policy has no camera setup: no note on a camera.
    r = hsr("eval", "--policy", "laser", "--sensor", "camera90", "--minutes", "0.05", "--repeats", "1")
    assert r.returncode == 0 and "note:" not in r.stderr


# --- output paths, checked before the work ------------------------------------------------------


def test_eval_json_to_an_unwritable_path_fails_at_once(tmp_path):
    """It used to fail only after the whole evaluation: nothing is evaluated now (no
    "repeat" line), and the message names --json."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for target in (blocker / "r.json", tmp_path):  # below a file; a directory
        r = hsr("eval", "--policy", "laser", "--minutes", "5", "--json", target)
        refused(r, "--json", str(target))
        assert "repeat" not in r.stdout


def test_rrd_on_a_directory(tmp_path):
    refused(hsr("eval", "--policy", "laser", "--rrd", tmp_path), "--rrd", "directory")
    refused(hsr(*TRAIN, "--out", tmp_path / "run", "--rrd", tmp_path), "--rrd", "directory")
    refused(hsr("demo", "--out", tmp_path), "--out", "directory")


def test_an_existing_file_as_the_run_directory(tmp_path):
    f = tmp_path / "run"
    f.write_text("mine")
    refused(hsr(*TRAIN, "--out", f), "--out", "not a directory")
    assert f.read_text() == "mine"
    refused(hsr("reproduce", "--quick", "--out", f), "--out", "not a directory")
    refused(hsr("reproduce", "--quick", "--out", tmp_path / "res", "--cache", f), "--cache")


# Root writes into read-only folders; for it, the child plays the kernel's part below the
# folder in argv[1] (tests/deny_below.py), then runs the CLI on the rest of argv.
_DENY_BELOW = (
    f"import runpy, sys; sys.path.insert(0, {str(Path(__file__).resolve().parent)!r}); "
    "from deny_below import deny_creating_below; deny_creating_below(sys.argv.pop(1)); "
    "runpy.run_module('hsr.cli', run_name='__main__', alter_sys=True)"
)


def test_read_only_out(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    # A run far too long for the timeout: refused before the work, or the test times out.
    args = ("train", "--steps", "100000000", "--quiet", "--out", str(ro / "run"))
    try:
        if os.geteuid() == 0:
            cmd = [sys.executable, "-c", _DENY_BELOW, str(ro), *args]
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        else:
            r = hsr(*args)
        refused(r, "--out", str(ro / "run"), "Permission denied")
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o700)


def test_a_file_above_the_run_directory(tmp_path):
    (tmp_path / "g").write_text("x")
    refused(hsr(*TRAIN, "--out", tmp_path / "g" / "run"), "--out")


# --- files -----------------------------------------------------------------------------------


def _laser_policy_copy(tmp_path: Path) -> Path:
    from hsr.rl import shipped_policies

    p = tmp_path / "laser.pt"
    p.write_bytes(shipped_policies()["laser"].read_bytes())
    return p


def test_a_corrupted_policy_is_refused(tmp_path):
    """200 flipped bytes used to load and score 75 % instead of 100 %."""
    p = _laser_policy_copy(tmp_path)
    data = bytearray(p.read_bytes())
    for i in range(len(data) // 3, len(data) // 3 + 200):
        data[i] ^= 0xFF
    p.write_bytes(bytes(data))
    refused(hsr("eval", "--policy", p, "--minutes", "0.5", "--repeats", "1"), str(p), "corrupt")


def test_a_nan_policy_is_refused(tmp_path):
    import torch
    from hsr.rl.policy import load_policy_file, save_versioned

    blob = load_policy_file("laser")
    w = blob["weights"]
    k = next(iter(w))
    w[k] = torch.full_like(w[k], float("nan"))
    with pytest.raises(ValueError, match="non-finite"):
        save_versioned(tmp_path / "nan.pt", "hsr-policy", 2, blob, "policy", finite=("weights",))
    # written by hand, past the save check: the loader refuses it too
    save_versioned(tmp_path / "nan.pt", "hsr-policy", 2, blob, "policy")
    refused(hsr("eval", "--policy", tmp_path / "nan.pt", "--minutes", "0.5", "--repeats", "1"), "non-finite")


def test_a_policy_with_a_missing_key(tmp_path):
    from hsr.rl.policy import load_policy_file, save_versioned

    blob = load_policy_file("laser")
    del blob["observation_layout"]
    save_versioned(tmp_path / "p.pt", "hsr-policy", 2, blob, "policy")
    refused(hsr("eval", "--policy", tmp_path / "p.pt", "--minutes", "0.5"), "observation_layout")


# --- Ctrl-C ------------------------------------------------------------------------------------


def test_ctrl_c_is_one_line(tmp_path):
    run = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "hsr.cli", *TRAIN[:2], "100000", "--quiet", "--out", str(run)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not (run / "metrics.csv").exists() and time.monotonic() < deadline:
            time.sleep(0.2)  # metrics.csv is created just before the first step
        assert (run / "metrics.csv").exists()
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    lines = [ln for ln in err.splitlines() if ln.strip() and "pybullet build time" not in ln]
    assert proc.returncode == 130 and "Traceback" not in err, err[-800:]
    assert lines == ["hsr train: interrupted"], lines


# --- defects fixed on other branches ---------------------------------------------------------------


def _rows(path: Path) -> int:
    with open(path, newline="") as f:
        return sum(1 for _ in csv.DictReader(f))


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "laser"
    r = hsr(
        "train",
        "--steps",
        "200",
        "--quiet",
        "--out",
        out,
        "--world",
        "empty",
        "--set",
        "hidden=[8]",
        "--checkpoint-every",
        "50",
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-800:]
    return out


def test_train_into_an_existing_run_is_refused(finished_run, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(finished_run, out)
    before = (out / "metrics.csv").read_bytes()
    r = hsr("train", "--steps", "100", "--quiet", "--out", out, "--world", "empty", "--set", "hidden=[8]")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert (out / "metrics.csv").read_bytes() == before


def test_resume_without_a_checkpoint_keeps_the_metrics(finished_run, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(finished_run, out)
    (out / "checkpoint.pt").unlink()
    rows = _rows(out / "metrics.csv")
    r = hsr(
        "train",
        "--steps",
        "300",
        "--quiet",
        "--out",
        out,
        "--world",
        "empty",
        "--set",
        "hidden=[8]",
        "--resume",
        timeout=300,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert _rows(out / "metrics.csv") == rows


def test_resume_with_another_sensor_is_refused(finished_run, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(finished_run, out)
    r = hsr(
        "train",
        "--steps",
        "300",
        "--quiet",
        "--out",
        out,
        "--world",
        "empty",
        "--set",
        "hidden=[8]",
        "--resume",
        "--sensor",
        "camera90",
        timeout=300,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr


def test_a_leftover_checkpoint_tmp_is_removed(finished_run, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(finished_run, out)
    (out / ".checkpoint.pt.abc123.tmp").write_bytes(b"\0" * 1024)  # what a SIGKILL leaves
    r = hsr(
        "train",
        "--steps",
        "300",
        "--quiet",
        "--out",
        out,
        "--world",
        "empty",
        "--set",
        "hidden=[8]",
        "--resume",
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-500:]
    assert not list(out.glob(".checkpoint.pt.*.tmp"))


def test_eval_with_less_than_one_step_is_refused():
    r = hsr("eval", "--policy", "laser", "--minutes", "0.0001", "--repeats", "1")
    assert r.returncode == 2 and "--minutes" in r.stderr and "Traceback" not in r.stderr


# --- outputs that would destroy an input or another output ----------------------------------------

DEPTH = "/camera/depth/image_raw"


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """A 6-frame one-camera run (tests/io_logs.py) as a ROS 1 bag and a ROS 2 bag folder of
    mcap storage (its storage file: <folder>/<folder>.mcap)."""
    pytest.importorskip("rosbags")
    import io_logs as L

    cams = [L.Camera("camera", 90.0)]
    sim = L.simulate(cams, n_frames=6)
    folder = tmp_path_factory.mktemp("logs")
    return {
        "ros1": L.write_log(folder / "in.bag", "ros1", cams, sim),
        "ros2-mcap": L.write_log(folder / "d", "ros2-mcap", cams, sim),
    }


def _copy(src: Path, dst: Path) -> Path:
    import shutil

    dst.parent.mkdir(parents=True, exist_ok=True)
    (shutil.copytree if src.is_dir() else shutil.copyfile)(src, dst)
    return dst


def _tree(path: Path) -> dict:
    """{relative path: bytes} of every file below ``path`` (or of ``path`` itself)."""
    if path.is_file():
        return {".": path.read_bytes()}
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


SCAN = ("scan", "--depth-topic", DEPTH, "--quiet")


def test_json_onto_the_input_or_the_output_is_refused(tmp_path, logs):
    """--json in.bag replaced the log with 614 bytes of JSON; --json o.bag replaced the scan;
    eval --json p.pt destroyed the policy. The same file by a symlink or a hard link too."""
    src = _copy(logs["ros1"], tmp_path / "in.bag")
    before = src.read_bytes()
    (tmp_path / "link.bag").symlink_to(src)
    os.link(src, tmp_path / "hard.bag")
    for target in (src, tmp_path / "link.bag", tmp_path / "hard.bag"):
        refused(hsr(*SCAN, src, "--out", tmp_path / "o.bag", "--json", target), "--json", str(target), "input")
        assert src.read_bytes() == before
    refused(hsr(*SCAN, src, "--out", tmp_path / "o.bag", "--json", tmp_path / "o.bag"), "--json", "--out")
    refused(hsr(*SCAN, src, "--out", tmp_path / "o.bag", "--rrd", tmp_path / "o.bag"), "--rrd", "--out")
    assert not (tmp_path / "o.bag").exists()
    p = _laser_policy_copy(tmp_path)
    policy = p.read_bytes()
    for flag in ("--json", "--rrd"):
        refused(hsr("eval", "--policy", p, "--minutes", "0.5", "--repeats", "1", flag, p), flag, "--policy")
        refused(hsr("demo", "--policy", p, "--steps", "3", "--out", p, "--overwrite"), "--out", "--policy")
    assert p.read_bytes() == policy
    world = tmp_path / "w.json"
    world.write_text('{"goals": [[0.5, 0.5], [-0.5, -0.5]]}')
    refused(hsr(*TRAIN, "--out", tmp_path / "run", "--world", world, "--rrd", world), "--rrd", "--world")
    assert world.read_text() == '{"goals": [[0.5, 0.5], [-0.5, -0.5]]}'
    assert not (tmp_path / "run").exists()


def test_overwrite_never_deletes_the_input_or_a_folder_of_files(tmp_path, logs):
    # the input inside the output folder: `hsr scan d/sub/in.bag --out d/sub --overwrite`
    sub = tmp_path / "d" / "sub"
    _copy(logs["ros1"], sub / "in.bag")
    (sub / "notes.txt").write_text("mine")
    before = _tree(sub)
    refused(hsr(*SCAN, sub / "in.bag", "--out", sub, "--overwrite"), "--out", str(sub))
    assert _tree(sub) == before
    # the same inside a ROS 2 bag folder, which --overwrite may replace: still the input
    bag = _copy(logs["ros2-mcap"], tmp_path / "bag")
    _copy(logs["ros1"], bag / "in.bag")
    before = _tree(bag)
    refused(hsr(*SCAN, bag / "in.bag", "--out", bag, "--overwrite"), "--out", "holds the input")
    assert _tree(bag) == before
    # the output inside the input: `hsr scan d --out d/d.mcap --overwrite` (its storage file)
    d = _copy(logs["ros2-mcap"], tmp_path / "r2" / "d")
    assert (d / "d.mcap").is_file()
    before = _tree(d)
    refused(hsr(*SCAN, d, "--out", d / "d.mcap", "--overwrite"), "--out", "inside the input")
    refused(hsr(*SCAN, d, "--out", tmp_path / "o.bag", "--json", d / "r.json"), "--json", "inside the input")
    assert _tree(d) == before
    # a folder that is not a bag is never replaced, even if it holds no input
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("years")
    refused(hsr(*SCAN, logs["ros1"], "--out", mine, "--overwrite"), "--out", "not a ROS 2 bag")
    assert (mine / "thesis.tex").read_text() == "years"


# --- two writers on one output ----------------------------------------------------------------------

#: a child that imports hsr first, then waits for the wall-clock time in argv[1] (the barrier:
#: both racers leave it within milliseconds) and runs the CLI on the rest of argv
_AT = (
    "import sys, time; t = float(sys.argv.pop(1)); import hsr.cli, hsr.io.scan, hsr.rl; "
    "time.sleep(max(0.0, t - time.time())); sys.exit(hsr.cli.main(sys.argv[1:]))"
)


def _race(*args, timeout=300) -> list[tuple[subprocess.Popen, str, str]]:
    start = time.time() + 15  # both children have imported hsr by then, on a loaded machine
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _AT, str(start), *map(str, args)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    try:
        return [(p, *p.communicate(timeout=timeout)) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()


def _one_winner(results, out: Path) -> tuple[subprocess.Popen, str]:
    """Exactly one racer exits 0; the other exits 2 naming --out, the output and why: the
    winner holds it (its pid), or the winner had already written it."""
    won = [r for r in results if r[0].returncode == 0]
    lost = [r for r in results if r[0].returncode != 0]
    assert len(won) == 1 and len(lost) == 1, [(p.returncode, err[-400:]) for p, _, err in results]
    winner, (loser, _, err) = won[0][0], lost[0]
    assert loser.returncode == 2 and "Traceback" not in err, err[-800:]
    line = [ln for ln in err.splitlines() if ln.strip() and "pybullet build time" not in ln][-1]
    assert "--out" in line and str(out) in line, line
    assert f"in use by process {winner.pid}" in line or "exists" in line, line
    return winner, line


def test_two_scans_on_one_output_exactly_one_wins(tmp_path, logs):
    """Both used to exit 0, the second replacing the first."""
    src = _copy(logs["ros1"], tmp_path / "in.bag")
    out = tmp_path / "same.bag"
    _one_winner(_race(*SCAN, src, "--out", out), out)
    pytest.importorskip("rosbags")
    from hsr.io import Bag

    with Bag(out) as bag:
        assert bag.format == "ros1" and bag.count("/hsr/scan") == 6
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.bag", "same.bag"]  # no lock, no temporary


def test_two_trainings_into_one_folder_exactly_one_wins(tmp_path):
    """Both used to exit 0 and one run was lost."""
    out = tmp_path / "run"
    winner, line = _one_winner(
        _race("train", "--steps", "300", "--quiet", "--out", out, "--world", "empty", "--set", "hidden=[8]"), out
    )
    assert f"in use by process {winner.pid}" in line  # a training outlasts the other's start
    assert _rows(out / "metrics.csv") > 0 and not (out / ".hsr.lock").exists()


def test_a_held_output_fails_at_once_naming_the_holder(tmp_path, logs):
    """The loser learns it at the start (a run far too long for the timeout), not at its end."""
    from hsr._io import output_lock

    run = tmp_path / "run"
    with output_lock(run, "--out", folder=True):
        r = hsr("train", "--steps", "100000000", "--quiet", "--out", run)
        refused(r, "--out", str(run), f"in use by process {os.getpid()}")
        assert [p.name for p in run.iterdir()] == [".hsr.lock"]  # nothing of the loser's
    out = tmp_path / "o.bag"
    with output_lock(out, "--out"):
        refused(hsr(*SCAN, logs["ros1"], "--out", out), "--out", str(out), f"in use by process {os.getpid()}")
    assert not out.exists() and not list(tmp_path.glob(".o.bag*"))


def test_a_stale_lock_is_recovered(tmp_path, logs):
    """A lock file whose process is gone (it held pid, then died) does not block the output."""
    from hsr._io import lock_path

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    out = tmp_path / "o.bag"
    lock_path(out).write_text(f"{dead.pid}\n")
    r = hsr(*SCAN, logs["ros1"], "--out", out)
    assert r.returncode == 0, r.stderr[-800:]
    assert out.is_file() and not lock_path(out).exists()


# --- signals and killed runs -----------------------------------------------------------------------

#: a child whose scan stops after its first scan is written (the hidden temporary then holds
#: it), says WRITING and waits there for the test's signal, then runs the CLI on argv
_STALLED_SCAN = (
    "import sys, time; import hsr.io.write as w; _write = w.ScanWriter.write\n"
    "def write(self, *a):\n"
    "    _write(self, *a)\n"
    "    if self.count == 1:\n"
    "        print('WRITING', flush=True); time.sleep(600)\n"
    "w.ScanWriter.write = write\n"
    "import hsr.cli; sys.exit(hsr.cli.main(sys.argv[1:]))"
)


def _stalled_scan(*args) -> subprocess.Popen:
    p = subprocess.Popen(
        [sys.executable, "-c", _STALLED_SCAN, *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert p.stdout.readline().strip() == "WRITING", p.stderr.read()[-800:]
    return p


def _hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGHUP"])
def test_sigterm_and_sighup_during_scan_remove_its_temporaries(tmp_path, logs, sig):
    """SIGTERM/SIGHUP left the hidden temporary folders (SIGINT already removed them)."""
    out = tmp_path / "o"
    p = _stalled_scan(*SCAN, logs["ros1"], "--out", out, "--rrd", tmp_path / "o.rrd", "--json", tmp_path / "o.json")
    try:
        assert any(n.endswith(".tmp") for n in _hidden(tmp_path))  # the scan is half written
        p.send_signal(getattr(signal, sig))
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    lines = [ln for ln in err.splitlines() if ln.strip() and "pybullet build time" not in ln]
    assert p.returncode == 128 + getattr(signal, sig) and lines == [f"hsr scan: stopped by {sig}"], (p.returncode, err)
    assert list(tmp_path.iterdir()) == []  # no output, no temporary, no lock


def test_a_killed_scans_temporaries_are_removed_by_the_next_run(tmp_path, logs):
    out = tmp_path / "o.bag"
    p = _stalled_scan(*SCAN, logs["ros1"], "--out", out)
    p.kill()  # SIGKILL: nothing of the process's runs
    p.communicate(timeout=60)
    left = _hidden(tmp_path)
    assert any(n.startswith(".o.bag.") and n.endswith(".tmp") for n in left), left  # the half-written scan
    r = hsr(*SCAN, logs["ros1"], "--out", out)
    assert r.returncode == 0, r.stderr[-800:]
    assert [p.name for p in tmp_path.iterdir()] == ["o.bag"]


# --- a full disk ------------------------------------------------------------------------------------

#: a child whose storage of the format in argv[1] fails its fourth message as a full disk
#: does (sqlite3's own error; the file writes' ENOSPC for a ROS 1 bag and MCAP), then runs
#: the CLI on the rest of argv
_FULL = (
    "import errno, os, sys, sqlite3\n"
    "import rosbags.rosbag1.writer as r1, rosbags.rosbag2.storage_mcap as m, rosbags.rosbag2.storage_sqlite3 as s\n"
    "cls = {'ros2-sqlite3': s.Sqlite3Writer, 'ros1': r1.Writer, 'mcap': m.McapWriter}[sys.argv.pop(1)]\n"
    "_write, n = cls.write, [0]\n"
    "def write(self, *a):\n"
    "    n[0] += 1\n"
    "    if n[0] > 3:\n"
    "        if cls is s.Sqlite3Writer: raise sqlite3.OperationalError('database or disk is full')\n"
    "        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))\n"
    "    return _write(self, *a)\n"
    "cls.write = write\n"
    "import hsr.cli; sys.exit(hsr.cli.main(sys.argv[1:]))"
)


@pytest.mark.parametrize("name,fmt", [("o", "ros2-sqlite3"), ("o.bag", "ros1"), ("o.mcap", "mcap")])
def test_a_full_disk_names_out(tmp_path, logs, name, fmt):
    """ROS 2 sqlite3 storage gave a sqlite3.OperationalError traceback; a ROS 1 bag and MCAP
    a line without --out (a suffixless output of a ROS 1 bag is a ROS 2 sqlite3 folder)."""
    out = tmp_path / name
    r = subprocess.run(
        [sys.executable, "-c", _FULL, fmt, *SCAN, logs["ros1"], "--out", out, "--json", tmp_path / "r.json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    line = refused(r, "--out", str(out), "No space left on device")
    assert line.startswith("hsr scan: --out ")
    assert fmt != "ros2-sqlite3" or line.endswith("(database or disk is full)")
    assert list(tmp_path.iterdir()) == []  # no output, no temporary, no report


def _small_tmpfs_works() -> bool:
    """A private mount namespace with a tmpfs can be made (root with CAP_SYS_ADMIN): the
    mount never shows outside the child."""
    import shutil

    if shutil.which("unshare") is None:
        return False
    cmd = 'd=$(mktemp -d) && mount -t tmpfs -o size=8k tmpfs "$d" && umount "$d"; r=$?; rmdir "$d"; exit $r'
    try:
        r = subprocess.run(["unshare", "--mount", "--propagation", "private", "sh", "-c", cmd], capture_output=True)
    except OSError:
        return False
    return r.returncode == 0


@pytest.mark.skipif(not _small_tmpfs_works(), reason="needs a private mount namespace (unshare, mount tmpfs)")
@pytest.mark.parametrize("name,fmt", [("o", "ros2-sqlite3"), ("o.bag", "ros1"), ("o.mcap", "mcap")])
def test_a_really_full_disk_names_out(tmp_path, logs, name, fmt):
    """--out on an 8 KiB tmpfs (a real ENOSPC) in every output format: one line naming --out,
    and the file system is left empty (the child lists it before its mount goes)."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    script = 'mount -t tmpfs -o size=8k tmpfs "$1" && shift && "$@"; rc=$?; echo "LEFT:$(ls -A "$MNT" | tr "\\n" " ")"; exit $rc'
    out = mnt / name
    r = subprocess.run(
        ["unshare", "--mount", "--propagation", "private", "sh", "-c", script, "sh", mnt]
        + [sys.executable, "-m", "hsr.cli", *SCAN, logs["ros1"], "--out", out],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "MNT": str(mnt)},
    )
    line = refused(r, "--out", str(out), "No space left on device")
    assert line.startswith("hsr scan: --out "), (fmt, line)
    assert r.stdout.strip().endswith("LEFT:"), r.stdout


# --- names, suffixes, leftovers ---------------------------------------------------------------------


@pytest.mark.parametrize("name,magic", [("o.BAG", b"#ROSBAG V2.0\n"), ("o.Mcap", b"\x89MCAP0\r\n")])
def test_output_suffixes_are_case_insensitive(tmp_path, logs, name, magic):
    """o.BAG used to be written as a ROS 2 bag folder; the file's first bytes are the
    format's own magic (ROS 1 bag format 2.0; MCAP's)."""
    r = hsr(*SCAN, logs["ros1"], "--out", tmp_path / name)
    assert r.returncode == 0, r.stderr[-800:]
    assert (tmp_path / name).is_file() and (tmp_path / name).read_bytes()[: len(magic)] == magic


def test_a_244_character_out_is_written(tmp_path, logs):
    """A valid name (up to 255 bytes) failed with the name of its hidden temporary, which
    was 14 characters longer."""
    out = tmp_path / ("x" * 240 + ".bag")
    report = tmp_path / ("y" * 244)
    r = hsr(*SCAN, logs["ros1"], "--out", out, "--json", report)
    assert r.returncode == 0, r.stderr[-800:]
    assert out.read_bytes()[:13] == b"#ROSBAG V2.0\n" and json_of(report)["scans"] == 6
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([out.name, report.name])


def json_of(path: Path) -> dict:
    import json

    return json.loads(path.read_text())


def test_a_non_policy_file_is_named_without_torchs_advice(tmp_path):
    """A pickle of other objects used to print torch's text, which suggests
    weights_only=False (running the file's code)."""
    import pickle

    import numpy as np
    import torch

    torch.save({"x": np.zeros(3)}, tmp_path / "np.pt")  # loads only with weights_only=False
    (tmp_path / "p.pkl").write_bytes(pickle.dumps({"a": 1}))
    (tmp_path / "t.txt").write_text("hello\n")
    for name in ("np.pt", "p.pkl", "t.txt"):
        r = hsr("eval", "--policy", tmp_path / name, "--minutes", "0.5", "--repeats", "1")
        line = refused(r, str(tmp_path / name), "policy file")
        assert "weights_only" not in r.stderr
        assert "not an hsr policy file" in line or "not a readable hsr policy file" in line
        assert len(_errors(r)) == 1, r.stderr


def test_failed_checks_leave_no_folders(tmp_path, logs):
    """The --json check created its folders even when the command was refused after it."""
    new = tmp_path / "new"
    refused(hsr("eval", "--policy", "laser", "--json", new / "a" / "r.json", "--rrd", tmp_path), "--rrd")
    refused(hsr(*TRAIN, "--out", new / "run", "--rrd", new / "x" / "r.rrd", "--set", "lr"), "--set")
    r = hsr(
        "scan", logs["ros1"], "--out", new / "b" / "o.bag", "--depth-topic", "/nope", "--json", new / "c" / "r.json"
    )
    refused(r, "/nope")
    assert not new.exists()


def test_demo_refuses_an_existing_recording(tmp_path):
    out = tmp_path / "demo.rrd"
    out.write_bytes(b"mine")
    refused(hsr("demo", "--out", out, "--steps", "3"), str(out), "exists", "--overwrite")
    assert out.read_bytes() == b"mine"


def test_make_demo_runs_twice(tmp_path):
    """The Makefile's demo recipe (its hsr command, on a short run) succeeds when its
    recording is already there, as on a second `make demo`."""
    import re
    import shlex

    makefile = (Path(__file__).resolve().parent.parent / "Makefile").read_text()
    recipe = re.search(r"^demo:.*\n((?:\t.*\n)+)", makefile, re.M).group(1)
    cmd = next(shlex.split(ln) for ln in recipe.splitlines() if "bin/hsr demo" in ln)
    assert cmd[0] == "$(VENV)/bin/hsr" and cmd[1] == "demo"
    for _ in range(2):
        r = hsr(*cmd[1:], "--steps", "3", cwd=tmp_path)
        assert r.returncode == 0, r.stderr[-800:]
    assert (tmp_path / "demo.rrd").stat().st_size > 0


def test_the_exit_code_table_is_the_clis():
    """docs/robustness.md's table lists exactly the statuses hsr.cli uses."""
    import re

    from hsr import cli

    doc = (Path(__file__).resolve().parent.parent / "docs" / "robustness.md").read_text()
    table = doc[doc.index("## Exit codes") :]
    codes = {int(m) for m in re.findall(r"^\| `?(\d+)`? \|", table, re.M)}
    assert codes == set(cli.EXIT_CODES) == {0, 1, 2, 129, 130, 143}
