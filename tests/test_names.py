"""hsr.names, the one vocabulary: every list elsewhere is read from it, and its codes match
what the C++ core produces."""

from __future__ import annotations

import math
import subprocess
import sys

import hsr
import numpy as np
from hsr import names


def test_source_codes_are_the_cores():
    # hsr.Source is the C++ core's enum; names.SOURCES gives each code its label and colour.
    assert [(s.name, s.value) for s in hsr.Source] == [
        (n.name.upper().replace(" ", "_"), n.code) for n in names.SOURCES
    ]
    assert names.SOURCE_NAMES == ("measured", "geometric", "back value", "interpolated", "prior", "mapped")
    assert names.PRIOR == 4
    # What the estimator emits: a fresh estimator knows nothing of an unseen slot (prior), and
    # a slot the camera measured is measured.
    layout = hsr.PaperLayout(90)
    est = hsr.Estimator(layout, "paper")
    y = np.full(layout.n_total, np.nan, np.float32)
    y[layout.known_slots] = 2.0
    _, src = est.step(y, 0.0, 0.0, 0.0)
    assert set(src[layout.known_slots]) == {names.SOURCES[0].code}
    _, src = hsr.Estimator(layout, "reproject").step(np.full(layout.n_total, np.nan, np.float32), 0, 0, 0)
    assert set(src) == {names.PRIOR}


def test_colours_are_shared_by_the_recorder_and_the_report():
    from hsr.reproduce.report import SOURCE_COLORS
    from hsr.viz import SOURCE_CLASSES

    for s in names.SOURCES:
        assert SOURCE_COLORS[s.name] == "#{:02x}{:02x}{:02x}".format(*s.color)
        assert (s.code, s.name, s.color) in SOURCE_CLASSES


def test_everything_reads_the_one_list():
    import hsr.cli
    import hsr.sim
    from hsr.reproduce.study import Protocol

    assert hsr.sim.SENSORS is names.SENSORS
    assert Protocol().estimation_layouts is names.LAYOUTS  # the defaults are the same tuples
    assert Protocol().estimation_estimators is names.STUDY_ESTIMATORS
    assert set(names.STUDY_ESTIMATORS) <= set(names.ESTIMATORS)
    from hsr.estimator import _STRATEGIES

    assert tuple(_STRATEGIES) == names.ESTIMATORS  # every named method has a C++ strategy
    args = hsr.cli.build_parser().parse_args(["eval", "--policy", "laser"])
    hsr.cli.resolve_setup(args)
    assert args.setup == names.DEFAULT and names.DEFAULT[:2] == names.DEFAULT_VARIANT
    from hsr.layout import DEFAULT_PLANNER, LAYOUTS

    assert LAYOUTS is names.LAYOUTS
    cfg = hsr.sim.NavEnvConfig()
    assert (cfg.layout, cfg.estimator, cfg.aperture, cfg.mark_unseen) == names.DEFAULT
    # The planner's band: the layout's PlannerSpec, also the simulated laser's default.
    assert (cfg.laser.range_min, cfg.laser.range_max) == (DEFAULT_PLANNER.range_min, DEFAULT_PLANNER.range_max)
    assert hsr.sim.N_BEAMS == DEFAULT_PLANNER.n_total == hsr.PaperLayout(90).n_total
    assert math.isclose(hsr.ScanSpec.laser(24).range_max, DEFAULT_PLANNER.range_max)


HEAVY = ("pybullet", "torch", "rerun", "rosbags", "scipy", "matplotlib", "yaml", "hsr.sim", "hsr.rl", "hsr.viz")


def test_names_imports_nothing_heavy():
    # ``import hsr.names`` runs hsr/__init__ first (numpy, the C++ core, and gymnasium to
    # register hsr/Nav-v0, by design): none of the heavy packages may come with it.
    code = f"import sys; import hsr.names; print(sorted(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]", out.stdout
    # names.py itself, loaded alone in a fresh interpreter (hsr/__init__ not run): it brings
    # the standard library only (whatever it imports on top of what the interpreter had).
    code = (
        "import importlib.util, os, sys; "
        "path = os.path.join(os.path.dirname(importlib.util.find_spec('hsr').origin), 'names.py'); "
        "before = set(sys.modules); "
        "spec = importlib.util.spec_from_file_location('names_alone', path); "
        "m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m); "
        "new = {k.split('.')[0] for k in set(sys.modules) - before}; "
        "print(' '.join(sorted(new))); print(' '.join(sorted(new - sys.stdlib_module_names)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    loaded, outside = (out.stdout + "\n").split("\n")[:2]
    assert "math" in loaded.split(), out.stdout  # it did load names.py (its one real import)
    assert outside == "", out.stdout  # nothing outside the standard library
