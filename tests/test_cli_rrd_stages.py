"""--rrd-stages on the commands that record (hsr eval, hsr demo, hsr train), each in a subprocess
(``python -m hsr.cli``): a list that names no stage ("" or ",") is refused before anything is
written, with one line on stderr naming --rrd-stages and the stages it takes (hsr.viz.STAGES),
exit status 2, no traceback and no .rrd left behind."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import hsr
import pytest
from hsr.viz import STAGES

# the child runs in tmp_path: it imports this hsr, not one a relative PYTHONPATH would miss
ENV = {
    **os.environ,
    "PYTHONPATH": os.pathsep.join([str(Path(hsr.__file__).resolve().parents[1]), os.environ.get("PYTHONPATH", "")]),
}

COMMANDS = {
    "eval": ("eval", "--policy", "laser", "--minutes", "0.05", "--rrd", "run.rrd"),
    "demo": ("demo", "--out", "run.rrd", "--steps", "5"),
    "train": ("train", "--steps", "50", "--quiet", "--out", "run", "--rrd", "run.rrd"),
}


@pytest.mark.parametrize("command,value", [("eval", ""), ("eval", ","), ("demo", ""), ("demo", " , "), ("train", "")])
def test_a_list_of_no_stage_is_refused_before_anything_is_recorded(tmp_path, command, value):
    r = subprocess.run(
        [sys.executable, "-m", "hsr.cli", *COMMANDS[command], "--rrd-stages", value],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
        env=ENV,
    )
    assert r.returncode == 2, (r.returncode, r.stderr[-800:])
    assert "Traceback" not in r.stderr, r.stderr[-800:]
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and "pybullet build time" not in ln]
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"hsr {command}: ") and "--rrd-stages" in lines[0], lines[0]
    assert ", ".join(STAGES) in lines[0], lines[0]
    assert not list(tmp_path.rglob("*.rrd"))
