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
    return subprocess.run(
        [sys.executable, "-m", "hsr.cli", *map(str, args)], capture_output=True, text=True, timeout=timeout, cwd=cwd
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
