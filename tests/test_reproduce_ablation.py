"""The ablation study of issue 12 (hsr.reproduce.ablation): its plan and job keys, the learning
speed, the fidelity split, the homogenizer options reaching the environment, a tiny run."""

from __future__ import annotations

import json
import math
import os
import sys

import numpy as np
import pytest
from hsr import names
from hsr.layout import make_layout
from hsr.names import ESTIMATORS
from hsr.reproduce import Protocol, plan
from hsr.reproduce.ablation import (
    BASELINES,
    Ablation,
    Cell,
    ablation_plan,
    learning_speed,
    reproduce_ablation,
    steps_to_reach,
    versus_baseline,
)
from hsr.reproduce.jobs import cached_result, fidelity_split, run_job
from hsr.reproduce.study import _learning_curve, estimation_job
from hsr.sim import NavEnv

sys.path.insert(0, os.path.dirname(__file__))
from references import exact_bootstrap_ci, iqm_by_hand  # noqa: E402


def test_cells_are_the_four_estimators_then_the_best_one_varied():
    ab = Ablation(best="interpolate")
    assert ab.cells == [Cell("paper", e, None, False) for e in ("paper", "reproject", "none", "interpolate")] + [
        Cell("aligned", "interpolate", None, False),
        Cell("aligned", "interpolate", 1.0, True),
    ]
    pr = ab.protocol(ab.cells[-1])
    assert pr.aperture == pytest.approx(math.radians(1.0)) and pr.seeds == (0, 1, 2, 3, 4)
    assert pr.layout == "aligned" and pr.mark_unseen is True and pr.estimator == "interpolate"
    # one stage at a time: stage 1 the four estimators, stage 2 the variants of best
    assert Ablation(best="interpolate", stages=(1,)).cells == ab.cells[:4]
    assert Ablation(best="interpolate", stages=(2,)).cells == ab.cells[4:]
    # each factor of a variant maps to its own setting; a variant equal to a stage-1 cell is not repeated
    three = Ablation(best="none", aperture_deg=2.0, stage2=("aperture", "unseen", "aperture+unseen", "aligned+unseen"))
    assert three.cells[4:] == [
        Cell("paper", "none", 2.0, False),
        Cell("paper", "none", None, True),
        Cell("paper", "none", 2.0, True),
        Cell("aligned", "none", None, True),
    ]
    assert Ablation(best="none", stage2=("aligned",)).cells[-1] == Cell("aligned", "none", None, False)
    # stage 1 alone: a subset of the full study's jobs; trainings: the laser + 4 cells x 3
    # cameras, x 5 seeds; evaluations: 3 policies on 2 cameras per cell and seed
    full = {j.key for j in ablation_plan(Ablation()).all()}
    one = {j.key for j in ablation_plan(Ablation(stages=(1,))).all(("learning",))}
    assert one < full and len(one) == 5 + 4 * 2 * 5 + 5 + 4 * 2 * 5 * 3


def test_plan_counts_and_keys_shared_with_the_papers_protocol():
    ab = Ablation()
    p = ablation_plan(ab)
    seeds, cams = 5, ("camera90", "camera180")
    # 6 cells x 2 cameras (camera90, camera180) x 5 seeds, the laser's 5, shared, and camera360's:
    # no slot of it is unknown, so the 4 estimators share one training; the aligned layout and
    # aligned + aperture + unseen are 2 more.
    assert len({j.key for j in p.train.values()}) == 6 * 2 * seeds + seeds + (1 + 2) * seeds
    assert len({p.train[c, "camera360", 0].key for c in ab.cells[:4]}) == 1
    # Own, laser and camera360 policies on the two single cameras of every cell.
    assert len({j.key for j in p.transfer.values()}) == 6 * 3 * len(cams) * seeds
    # 2 layouts x 4 estimators x 3 apertures x 2 unseen options x 2 cameras.
    assert len({j.key for j in p.fidelity.values()}) == 2 * 4 * 3 * 2 * 2
    assert len(p.all()) == len({j.key for j in p.all()})
    # The paper's configuration is the paper protocol's jobs (same keys, same cache files).
    paper = plan(Protocol(sensors=ab.sensors))
    cell = Cell("paper", "paper", None, False)
    for s in ab.sensors:
        for seed in range(seeds):
            assert p.train[cell, s, seed].key == paper.train[s, seed].key
    assert p.transfer[cell, "laser", 0, "camera90"].key == paper.transfer["laser", 0, "camera90"].key
    # The laser's training is one job for every cell; a camera's depends on the cell.
    assert len({p.train[c, "laser", 0].key for c in ab.cells}) == 1
    keys = {p.train[c, "camera90", 0].key for c in ab.cells}
    assert len(keys) == len(ab.cells)
    ap = p.train[Cell("aligned", "paper", 1.0, True), "camera90", 0].params
    assert ap["aperture"] == pytest.approx(math.radians(1.0)) and ap["mark_unseen"] is True
    assert "aperture" not in p.train[Cell("aligned", "paper", None, False), "camera90", 0].params
    # Fidelity jobs ask for the medians; without options they are the paper's accuracy job + median.
    f = p.fidelity[Cell("aligned", "none", None, False), "camera180"].params
    assert f["median"] is True and f["layout"] == "aligned" and f["steps"] == ab.fidelity_steps
    assert "aperture" not in f and "mark_unseen" not in f
    pr = Protocol(estimation_steps=ab.fidelity_steps)
    assert estimation_job(pr, "aligned", "none", "camera180").params == {k: v for k, v in f.items() if k != "median"}


def test_ablation_validation():
    with pytest.raises(ValueError, match="sensors"):
        Ablation(sensors=("camera90",))
    with pytest.raises(ValueError, match="estimators"):
        Ablation(best="magic")
    with pytest.raises(ValueError, match="apertures"):
        Ablation(aperture_deg=0.0)
    with pytest.raises(ValueError, match="target"):
        Ablation(target=1.5)
    for bad in ((), (3,), (1, 1)):
        with pytest.raises(ValueError, match="stages"):
            Ablation(stages=bad)
    for bad in ((), ("aligned", "aligned"), ("tilted",), ("aperture+aperture",), ("",), [("aligned")], (1,)):
        with pytest.raises(ValueError, match="stage2"):
            Ablation(stage2=bad)
    with pytest.raises(TypeError, match="base"):
        Ablation(base={"seeds": (0,)})
    with pytest.raises(ValueError, match="aperture"):
        Protocol(aperture=-1.0)
    with pytest.raises(TypeError, match="mark_unseen"):
        Protocol(mark_unseen=1)


def test_versus_baseline_pairs_each_cell_with_the_baseline_run_by_run():
    rng = np.random.default_rng(3)
    base_cell, other = BASELINES["v1"][0].name, "aligned/reproject/1deg/unseen"
    assert base_cell == "paper/reproject/bin"
    assert Cell.of(names.DEFAULT).name == other  # the default is the cell that beat v1
    runs = {c: {p: rng.uniform(0.5, 1.0, size=(5, 5)).tolist() for p in ("own", "laser")} for c in (base_cell, other)}

    def entry(c):
        return {
            "cell": c,
            "sensor": "camera90",
            "own": {"runs": runs[c]["own"]},
            "reuse_runs": {"laser": runs[c]["laser"]},
        }

    learning = [entry(base_cell), entry(other), {"cell": other, "sensor": "laser"}]  # the laser has no "own"
    rows = versus_baseline(learning, base_cell)
    assert [(r["cell"], r["policy"]) for r in rows] == [(other, "own"), (other, "laser")]
    for r in rows:
        d = np.subtract(runs[other][r["policy"]], runs[base_cell][r["policy"]])
        assert r["mean_diff"] == pytest.approx(d.mean())
        # diff: IQM of the cell's 25 runs minus IQM of the baseline's (6 trimmed at each end),
        # which is not the mean of the paired differences on these runs.
        iqm_diff = iqm_by_hand(runs[other][r["policy"]]) - iqm_by_hand(runs[base_cell][r["policy"]])
        assert r["diff"] == pytest.approx(iqm_diff, abs=1e-12) and abs(iqm_diff - d.mean()) > 1e-3
        assert r["n"] == 25 and r["ci"][0] <= r["diff"] <= r["ci"][1]
    assert versus_baseline(learning, "paper/none/bin") == []  # no baseline run: no rows


def _metrics(path, rows):
    path.write_text(
        "episode,step,goals,collisions\n" + "".join(f"{i},{s},{g},{c}\n" for i, (s, g, c) in enumerate(rows))
    )
    return path


def test_steps_to_80_percent_against_a_hand_computation(tmp_path):
    # 100 training steps in 4 bins of 25: an episode counts in the bin its last step falls in.
    a = _metrics(tmp_path / "a.csv", [(10, 1, 1), (25, 0, 0), (40, 4, 1), (90, 1, 0)])  # 50 %, 80 %: reached at 50
    b = _metrics(tmp_path / "b.csv", [(20, 1, 3), (60, 3, 1), (99, 7, 3)])  # 25 %, -, 75 %, 70 %: never
    c = _metrics(tmp_path / "c.csv", [(5, 0, 1), (30, 1, 1), (70, 4, 0)])  # 0, 50 %, 100 %: reached at 75
    d = _metrics(tmp_path / "d.csv", [(1, 9, 1)])  # 90 % in the first bin: 25
    curve = _learning_curve([a, b, c, d], 100, 4)
    assert curve["per_seed"][0] == [0.5, 0.8, None, 1.0]
    assert curve["per_seed"][1] == [0.25, None, 0.75, 0.7]
    assert steps_to_reach(curve, 0.8) == [50.0, None, 75.0, 25.0]
    sp = learning_speed(curve, 0.8)
    assert (sp["reached"], sp["seeds"]) == (3, 4)
    assert sp["mean"] == pytest.approx(50.0)
    # The CI is a 95 % percentile bootstrap of the mean over the seeds that reached the target.
    # Three values: each extreme resample (all 25, all 75) has probability 1/27 > 2.5 %, so the
    # exact percentiles are the extremes themselves.
    assert sp["ci"] == pytest.approx(exact_bootstrap_ci([[50.0, 75.0, 25.0]], np.mean), abs=1e-9)
    assert sp["ci"] == pytest.approx([25.0, 75.0], abs=1e-9)
    # Five values: the exact percentiles of all 5**5 equally likely resamples lie strictly
    # inside the range of the values (an interval of the values' range, or a shifted one, fails).
    five = learning_speed(_learning_curve([a, b, c, d, d, c], 100, 4), 0.8)
    assert five["per_seed"] == [50.0, None, 75.0, 25.0, 25.0, 75.0] and five["reached"] == 5
    exact = exact_bootstrap_ci([[50.0, 75.0, 25.0, 25.0, 75.0]], np.mean)
    assert exact == pytest.approx([30.0, 70.0])
    assert five["ci"] == pytest.approx(exact, abs=1e-9)
    one = learning_speed(_learning_curve([a, b], 100, 4), 0.8)
    assert one["per_seed"] == [50.0, None] and one["mean"] == 50.0 and one["ci"] is None
    none = learning_speed(_learning_curve([b], 100, 4), 0.8)
    assert none["reached"] == 0 and none["mean"] is None


def test_fidelity_split_against_numpy():
    rng = np.random.default_rng(3)
    err = np.abs(rng.normal(0, 0.3, (50, 24)))
    src = rng.integers(0, 5, (50, 24))
    out = fidelity_split(err, src)
    flat_e, flat_s = err.ravel(), src.ravel()
    meas = [e for e, s in zip(flat_e, flat_s) if s == 0]
    est = [e for e, s in zip(flat_e, flat_s) if s != 0]
    assert out["measured"]["count"] == len(meas) and out["estimated"]["count"] == len(est)
    assert out["measured"]["mae"] == pytest.approx(sum(meas) / len(meas))
    assert out["measured"]["median"] == pytest.approx(
        sorted(meas)[len(meas) // 2]
        if len(meas) % 2
        else (sorted(meas)[len(meas) // 2 - 1] + sorted(meas)[len(meas) // 2]) / 2
    )
    assert out["estimated"]["median"] == pytest.approx(np.percentile(est, 50))
    assert out["all"]["mae"] == pytest.approx(flat_e.sum() / flat_e.size)
    none = fidelity_split(err, np.ones_like(src))
    assert none["measured"]["count"] == 0 and math.isnan(none["measured"]["mae"])
    with pytest.raises(ValueError, match="shape"):
        fidelity_split(err, src[:, :3])


def test_camera360_estimator_is_idle_so_its_jobs_are_shared():
    # Why camera360's jobs ignore the estimator: no slot is unknown at 360 degrees in either
    # layout, and the observations of two estimators are equal step by step (random actions)
    # when nothing is marked unseen (the jobs' setting where mark_unseen is off).
    assert all(len(make_layout(k, 360).unknown_slots) == 0 for k in ("paper", "aligned"))
    seqs = []
    for est in ("none", "paper"):
        env = NavEnv("camera360", estimator=est, seed=3, mark_unseen=False)
        rng = np.random.default_rng(0)
        try:
            seq = [env.reset(seed=3)[0]]
            for t in range(200):
                o, _, term, trunc, _ = env.step(int(rng.integers(env.action_space.n)))
                seq.append(o if not (term or trunc) else env.reset(seed=t)[0])
        finally:
            env.close()
        seqs.append(np.array(seq))
    assert np.array_equal(seqs[0], seqs[1]) and np.ptp(seqs[0]) > 0
    keys = {plan(Protocol(sensors=("camera360",), estimator=e)).train["camera360", 0].key for e in ESTIMATORS}
    assert len(keys) == 1
    # with beams outside a camera's view marked unknown the estimator does work: own jobs
    unseen = [plan(Protocol(sensors=("camera360",), estimator=e, mark_unseen=True)) for e in ("none", "paper")]
    assert len({u.train["camera360", 0].key for u in unseen}) == 2


def test_env_passes_the_homogenizer_options_through():
    env = NavEnv("camera90", aperture=math.radians(1.0), mark_unseen=True)
    try:
        h = env.pipeline.homogenizers[0]
        assert h.aperture == pytest.approx(math.radians(1.0)) and h.mark_unseen is True
    finally:
        env.close()
    with pytest.raises(ValueError, match="aperture"):
        NavEnv("camera90", aperture=0.0)
    with pytest.raises(TypeError, match="mark_unseen"):
        NavEnv("camera90", mark_unseen="yes")


def test_fidelity_job_split_agrees_with_its_sums_and_unseen_beams_become_estimated(tmp_path):
    pr = Protocol(estimation_steps=40)
    plain = run_job(estimation_job(pr, "paper", "paper", "camera90", median=True), str(tmp_path))
    unseen = run_job(
        estimation_job(Protocol(estimation_steps=40, mark_unseen=True), "paper", "paper", "camera90", median=True),
        str(tmp_path),
    )
    for r in (plain, unseen):
        split, rows = r["laser_median"], r["laser"]
        # Two computations of one quantity: the per-source sums and the stored errors.
        assert split["measured"]["count"] == rows["measured"]["count"]
        assert split["measured"]["mae"] == pytest.approx(rows["measured"]["mae"])
        assert split["estimated"]["count"] == rows["all unknown"]["count"]
        assert split["all"]["count"] == 40 * 24
    # The 90-degree camera's last paper-layout beam (50.7 degrees) is mostly outside the view:
    # marked unseen, it is estimated instead of "measured" on every step.
    assert unseen["laser_median"]["measured"]["count"] <= plain["laser_median"]["measured"]["count"] - 40


def test_tiny_ablation_end_to_end(tmp_path):
    base = Protocol.quick(
        train_steps=300,
        checkpoint_every=300,
        repeats=2,
        eval_minutes=0.1,
        ddqn={"learning_starts": 100, "eps_decay_steps": 200, "buffer_size": 1_000},
    )
    ab = Ablation.quick(
        base=base,
        sensors=("laser", "camera90", "camera360"),
        estimators=("none", "paper"),
        best="none",
        fidelity_steps=20,
    )
    out = tmp_path / "ablation"
    (out).mkdir()
    (out / "discussion.md").write_text("## Discussion\n\nhand-written words\n")
    res = reproduce_ablation(out, ab, workers=2)
    for name in (
        "results.json",
        "fidelity.md",
        "fidelity.csv",
        "fidelity.png",
        "learning.md",
        "learning_curves.png",
        "README.md",
    ):
        assert (out / name).stat().st_size > 100, name
    readme = (out / "README.md").read_text()
    assert "hand-written words" in readme and "tiny-budget" in readme
    assert json.loads((out / "results.json").read_text())["study"] == "ablation"
    # One learning entry per cell and camera (the laser once); the reuse differences are the
    # paired IQM differences of the cached runs.
    p = ablation_plan(ab)
    entries = {(e["cell"], e["sensor"]) for e in res["learning"]}
    # camera360 has no unknown slot: the paper layout's two estimators train it once, one entry
    assert len(entries) == len(ab.cells) * 2 + 1 - 1
    c360 = next(e for e in res["learning"] if e["sensor"] == "camera360" and e["cell"] == "paper/none/bin")
    assert c360["shared_with"] == ["paper/paper/bin"]
    assert next(e for e in res["learning"] if e["sensor"] == "laser")["shared_with"] == [c.name for c in ab.cells[1:]]
    assert "paper/none/bin (one training for 2 cells) | camera360" in (out / "learning.md").read_text()
    e = next(e for e in res["learning"] if e["sensor"] == "camera90" and e["cell"] == ab.cells[0].name)
    cache = out / "cache"

    def runs(ps):
        return [
            [r["success"] for r in cached_result(cache, p.transfer[ab.cells[0], ps, s, "camera90"])["repeats"]]
            for s in base.seeds
        ]

    own, laser = np.concatenate(runs("camera90")), np.concatenate(runs("laser"))
    assert e["reuse"]["laser"]["mean_diff"] == pytest.approx(np.mean(laser - own))
    # Against no estimation: each other cell's own runs minus the none cell's, pair by pair.
    other = np.concatenate(
        [
            [r["success"] for r in cached_result(cache, p.transfer[ab.cells[1], "camera90", s, "camera90"])["repeats"]]
            for s in base.seeds
        ]
    )
    v = next(
        r for r in res["versus_none"] if (r["cell"], r["sensor"], r["policy"]) == (ab.cells[1].name, "camera90", "own")
    )
    assert v["mean_diff"] == pytest.approx(np.mean(other - own))
    assert {r["cell"] for r in res["versus_none"]} == {c.name for c in ab.cells[1:]}
    assert "Against no estimation" in (out / "README.md").read_text()
    # The v1 cell (paper/reproject/bin) was not run: nothing to compare with, no table.
    assert res["versus_v1"] == [] and not (out / "versus_v1.md").exists()
    assert len(e["speed"]["per_seed"]) == 2
    # The fidelity rows: every configuration x camera x split.
    assert len(res["fidelity"]) == len(ab.fidelity_cells) * 3
    # A second call only rewrites the outputs (every job cached).
    lines = []
    reproduce_ablation(out, ab, workers=1, log=lines.append)
    assert lines == []


def test_unseen_beams_of_one_sub_camera_do_not_blank_the_merged_scan():
    # camera150/180 are two pinholes merged, camera360 four: a beam outside one pinhole's view
    # (NaN) but inside another's keeps that one's reading. The measured slots are exactly those
    # with more than half of their aperture inside some pinhole's view, computed here in closed
    # form from each pinhole's intrinsics and yaw (a beam on a seam is half in each: estimated).
    a = math.radians(1.0)
    for sensor in ("camera90", "camera150", "camera180", "camera360"):
        env = NavEnv(sensor, layout="aligned", aperture=a, mark_unseen=True)
        try:
            env.reset(seed=4)
            src = np.asarray(env.step(0)[4]["source"])
            ang = np.asarray(env.slot_angles)
            seen = np.zeros(len(ang), bool)
            for sc in env.sub_cameras:
                axis = sc.extrinsic[:3, :3] @ [0.0, 0.0, 1.0]
                az = math.atan2(axis[1], axis[0])
                left, right = math.atan((sc.cx + 0.5) / sc.fx), math.atan((sc.width - 0.5 - sc.cx) / sc.fx)
                off = (ang - az + math.pi) % (2 * math.pi) - math.pi
                inside = np.clip(np.minimum(left, off + a) - np.maximum(-right, off - a), 0, None)
                seen |= inside > a + 1e-9
        finally:
            env.close()
        assert seen.any() and not seen.all()
        np.testing.assert_array_equal(src == 0, seen, err_msg=sensor)


def test_fidelity_table_rows_have_a_total_order():
    # whole bin, then apertures wide to thin, whatever order the rows come in (the key once tied
    # the whole bin with 1 degree, so the table's order followed a set's)
    from hsr.reproduce.ablation import _fidelity_md

    def rows(ap, unseen):
        base = {"layout": "aligned", "estimator": "reproject", "aperture_deg": ap, "mark_unseen": unseen}
        return [
            {**base, "sensor": "camera90", "slots": split, "count": 1, "mae": 0.1, "median": 0.1}
            for split in ("measured", "estimated", "all")
        ]

    cells = [(ap, u) for ap in (None, 2.0, 1.0) for u in (False, True)]
    want = ["bin | no", "bin | yes", "2° | no", "2° | yes", "1° | no", "1° | yes"]
    rng = np.random.default_rng(0)
    for _ in range(5):
        order = rng.permutation(len(cells))
        lines = _fidelity_md([r for i in order for r in rows(*cells[i])]).splitlines()
        got = [ln.split(" | ", 3)[2] + " | " + ln.split(" | ")[3] for ln in lines if ln.startswith("| aligned")]
        assert got == want
