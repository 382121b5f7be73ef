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
    assert names.SOURCE_NAMES == ("measured", "geometric", "back value", "interpolated", "prior")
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
    assert Protocol().estimation_layouts == names.LAYOUTS
    assert Protocol().estimation_estimators == names.ESTIMATORS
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


def test_names_imports_nothing_heavy():
    code = (
        "import sys; import hsr.names; print(sorted(m for m in ('numpy', 'pybullet', 'hsr._core') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "pybullet" not in out.stdout
