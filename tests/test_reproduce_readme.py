"""The README that ``hsr reproduce`` writes names only files the same run wrote (issue 11):
every markdown link and every backticked file name in it is a file in the output folder.
A laser-only run has no camera, so no estimation tables or figures and no paired
comparisons: its README says so instead of linking them. Rendered with the real writer
(hsr.reproduce.study.write_outputs) from fabricated results; runs in seconds."""

from __future__ import annotations

import copy
import re
from pathlib import Path

import pytest
from hsr.reproduce import Protocol
from hsr.reproduce.study import write_outputs

pytest.importorskip("matplotlib.pyplot")
from test_reproduce_report import make_results  # noqa: E402  the report tests' fabricated results

# [text](target) with a relative target (no scheme, no anchor-only link)
LINK = re.compile(r"\[[^\]]*\]\(([^)#\s]+)[^)]*\)")
# a file name in backticks, e.g. `estimation.md` (paths with a folder, such as the cache, are not)
NAMED_FILE = re.compile(r"`([\w.-]+\.(?:md|png|csv|json))`")


def results_for(sensors: list[str]) -> dict:
    """What a reproduction run collects, for ``sensors``: the report tests' cells, with the
    protocol, compute, training and, for cameras, both estimation references."""
    results = make_results(sensors)
    cameras = [s for s in sensors if s != "laser"]
    results["estimation"] = [e for e in results["estimation"] if e["sensor"] in cameras]
    results["estimation_slot_angles"] = copy.deepcopy(results["estimation"])
    results["protocol"] = Protocol.quick(sensors=tuple(sensors)).to_dict()
    results["compute"] = {"machine": "test", "job_cpu_s": {"train": 60.0}, "jobs": 3, "sessions": []}
    for t in results["training"].values():
        t["policies"] = ["cache/train-0/policy.pt", "cache/train-1/policy.pt"]
    if len(sensors) > 1:
        a, b = sensors[1], sensors[0]
        results["comparisons"] = [
            {
                "a": {"policy": a, "sensor": b, "test": "5min"},
                "b": {"policy": b, "sensor": b, "test": "5min"},
                "diff": -0.05,
                "mean_diff": -0.04,
                "ci": [-0.1, 0.01],
                "n": 10,
            }
        ]
    return results


def referenced(readme: str) -> tuple[set[str], set[str]]:
    links = {t for t in LINK.findall(readme) if "://" not in t}
    return links, set(NAMED_FILE.findall(readme))


def test_laser_only_readme_links_only_files_it_wrote(tmp_path):
    written = {p.name for p in write_outputs(tmp_path, results_for(["laser"]))}
    readme = (tmp_path / "README.md").read_text()
    links, names = referenced(readme)
    assert links and names  # the figures and results.json are still named
    for target in links | names:
        assert (tmp_path / target).is_file(), f"README.md names {target}, which the run did not write"
        assert Path(target).name in written, target
    # No camera: no estimation files, and the README says so in one line, not with a link.
    assert not list(tmp_path.glob("estimation*"))
    assert "## Estimation accuracy" not in readme
    assert "- Estimation accuracy: not measured (no camera in this run)." in readme.splitlines()
    assert "(not written)" not in readme
    comparisons = readme.split("## Paired comparisons\n\n", 1)[1].split("\n\n", 1)[0]
    assert comparisons.startswith("None: ") and "\n" not in comparisons


def test_readme_with_cameras_links_the_estimation_it_wrote(tmp_path):
    write_outputs(tmp_path, results_for(["laser", "camera90", "camera360"]))
    readme = (tmp_path / "README.md").read_text()
    links, names = referenced(readme)
    # The camera run's own files are named: the check above is not vacuous.
    assert {"estimation_slot_angles.md", "estimation_mae.png", "fig11c_load360_5min.png"} <= links
    assert {"estimation.md", "comparisons.md"} <= names
    for target in links | names:
        assert (tmp_path / target).is_file(), f"README.md names {target}, which the run did not write"
    assert "## Estimation accuracy" in readme and "(not written)" not in readme


def test_readme_says_which_policy_of_training_was_evaluated(tmp_path):
    """The last one, or (--select-every) the best greedy one of every N steps."""
    last = results_for(["laser"])
    write_outputs(tmp_path / "last", last)
    assert "the one at the end of training (no checkpoint selection)" in (tmp_path / "last" / "README.md").read_text()
    best = copy.deepcopy(last)
    best["protocol"]["select_every"] = 10_000
    write_outputs(tmp_path / "best", best)
    text = (tmp_path / "best" / "README.md").read_text()
    assert "best greedy policy of every 10,000 steps" in text and "no checkpoint selection" not in text


def test_readme_says_which_seed_stream_the_evaluations_used(tmp_path):
    """A run on the legacy seed stream (protocol ``streams`` 1, or absent: made before it) says
    first that its evaluations replayed training's episodes; one on version 2 says they are
    apart. The families of comparisons are summed up with their sizes."""
    from hsr.reproduce.study import LEGACY_STREAMS_NOTE, families

    new = results_for(["laser", "camera90"])
    new["families"] = families(new)
    write_outputs(tmp_path / "new", new)
    text = (tmp_path / "new" / "README.md").read_text()
    assert LEGACY_STREAMS_NOTE not in text and "seed-stream version 2" in text
    section = text.split("## Families of comparisons (Holm)")[1].split("\n## ")[0]
    assert "| loaded policy vs own | 1 | " in section and "[families.md](families.md)" in section
    assert (tmp_path / "new" / "families.md").is_file()
    for legacy in ({**new["protocol"], "streams": 1}, {k: v for k, v in new["protocol"].items() if k != "streams"}):
        old = {**copy.deepcopy(new), "protocol": legacy}
        write_outputs(tmp_path / "old", old)
        text = (tmp_path / "old" / "README.md").read_text()
        assert text.index(LEGACY_STREAMS_NOTE) < text.index("## Protocol")
        assert "**legacy stream (version 1)**" in text
