"""Every script under tools/ answers ``--help``: exit status 0 and a usage line naming the
script, before any heavy import (torch is not loaded to print the help).

The scripts are found by listing tools/, so a new one is checked without being added here;
the mkdocs extension (griffe_comments.py) and the shared modules (a leading underscore) are
not scripts."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TOOLS = ROOT / "tools"
NOT_SCRIPTS = {"griffe_comments.py"}
SCRIPTS = sorted(p.name for p in TOOLS.glob("*.py") if not p.name.startswith("_") and p.name not in NOT_SCRIPTS)

#: Runs a script as ``python tools/NAME.py --help`` would (tools/ first on sys.path, run as
#: __main__), then reports on stderr's last line whether torch got imported.
_RUN = """
import os, runpy, sys
path = sys.argv[1]
sys.argv = [path, "--help"]
sys.path[0] = os.path.dirname(path)
try:
    runpy.run_path(path, run_name="__main__")
    code = 0
except SystemExit as e:
    code = e.code or 0
sys.stderr.write("\\ntorch imported: %s\\n" % ("torch" in sys.modules))
sys.exit(code)
"""


@pytest.fixture(scope="module")
def helps() -> dict[str, subprocess.CompletedProcess]:
    """Every script's ``--help``, the processes started together (2 cores: they overlap)."""
    procs = {
        name: subprocess.Popen(
            [sys.executable, "-c", _RUN, str(TOOLS / name)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        for name in SCRIPTS
    }
    out = {}
    for name, p in procs.items():
        stdout, stderr = p.communicate(timeout=120)
        out[name] = subprocess.CompletedProcess(p.args, p.returncode, stdout, stderr)
    return out


def test_the_scripts_are_found():
    # The benchmarks the docs run, and the two scripts with argparse of their own making.
    assert {"bench_homogenize.py", "bench_train.py", "callgrind_homogenize.py", "resave_policies.py"} <= set(SCRIPTS)
    assert "_bench.py" not in SCRIPTS and "griffe_comments.py" not in SCRIPTS


@pytest.mark.parametrize("name", SCRIPTS)
def test_help_names_the_script_and_exits_0(helps, name):
    p = helps[name]
    assert p.returncode == 0, p.stderr
    usage = p.stdout.lstrip()
    assert usage.startswith(f"usage: {name} "), p.stdout[:200]
    assert "-h, --help" in usage
    # argparse's layout: the usage, a blank line, the description (the script's purpose), a
    # blank line, the options.
    blocks = [b.strip() for b in usage.split("\n\n")]
    assert len(blocks) >= 3 and blocks[2].startswith(("options:", "positional arguments:")), usage
    assert blocks[1] and not blocks[1].startswith(("options:", "positional arguments:")), usage


@pytest.mark.parametrize("name", SCRIPTS)
def test_help_does_not_import_torch(helps, name):
    last = helps[name].stderr.strip().splitlines()[-1]
    assert last == "torch imported: False", f"{name} imports torch before parsing its arguments"
