"""hsr reproduce: job keys and cache, the runner's backends, repeat splitting, the estimation
job, and the whole --quick pipeline end to end (and resumed)."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hsr.layout import PaperLayout
from hsr.reproduce import Job, Protocol, plan, reproduce, run_job, run_jobs
from hsr.reproduce.jobs import cached_result, result_path
from hsr.rl import DDQNConfig, evaluate, train
from hsr.sim import NavEnv

sys.path.insert(0, os.path.dirname(__file__))
from references import exact_bootstrap_ci, iqm_by_hand, wilson  # noqa: E402

TINY = dict(hidden=(16, 16), learning_starts=20, batch_size=8, buffer_size=500, eps_decay_steps=100, n_step=3)


@pytest.fixture(scope="module")
def tiny_policy(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny")
    train(lambda: NavEnv("camera90"), 150, out, config=DDQNConfig(**TINY), progress=False)
    return out / "policy.pt"


def test_job_key_is_a_hash_of_kind_and_params():
    p = {"sensor": "camera90", "layout": "paper", "estimator": "reproject", "steps": 10, "seed": 0}
    a, b = Job("estimation", dict(p)), Job("estimation", dict(reversed(list(p.items()))))
    assert a.key == b.key and a.key.startswith("estimation-") and len(a.key) == len("estimation-") + 16
    for k, v in (("steps", 11), ("seed", 1), ("layout", "aligned")):
        assert Job("estimation", {**p, k: v}).key != a.key, k
    assert Job("train", dict(p)).key != a.key
    with pytest.raises(ValueError, match="kind"):
        Job("bogus", p)
    with pytest.raises(TypeError, match="params"):
        Job("eval", [1, 2])
    with pytest.raises(TypeError):
        Job("eval", {"x": object()})


def test_evaluate_first_repeat_equals_the_same_repeat_of_a_longer_call(tiny_policy):
    make = lambda: NavEnv("camera90")  # noqa: E731
    for finetune in (False, True):
        full = evaluate(str(tiny_policy), make, minutes=0.2, repeats=3, finetune=finetune, seed=4)
        for r in (1, 2):
            one = evaluate(str(tiny_policy), make, minutes=0.2, repeats=1, finetune=finetune, seed=4, first_repeat=r)
            assert one["repeats"] == [full["repeats"][r]], (finetune, r)
    with pytest.raises(ValueError, match="first_repeat"):
        evaluate(str(tiny_policy), make, minutes=0.2, repeats=1, first_repeat=-1)


def _estimation_job(sensor="camera90", layout="paper", estimator="reproject", steps=40):
    return Job(
        "estimation",
        {
            "sensor": sensor,
            "layout": layout,
            "estimator": estimator,
            "world": "stage",
            "steps": steps,
            "seed": 0,
            "references": ["laser", "slot"],
        },
    )


def _same(a: dict, b: dict, *ignore: str) -> bool:
    """Equal as JSON (NaN equals NaN), ignoring some top-level keys."""
    drop = lambda d: {k: v for k, v in d.items() if k not in ignore}  # noqa: E731
    return json.dumps(drop(a), sort_keys=True) == json.dumps(drop(b), sort_keys=True)


SOURCES = ("measured", "geometric", "back value", "interpolated", "prior")


@pytest.mark.parametrize("layout", ["paper", "aligned"])
def test_estimation_job_counts_and_measured_accuracy(tmp_path, layout):
    res = run_job(_estimation_job(layout=layout, steps=60), str(tmp_path))
    n_known = len(PaperLayout(90).known_slots) if layout == "paper" else None
    for ref in ("laser", "slot"):
        src = res[ref]
        # Every step scores all 24 slots; the measured ones are the layout's known slots.
        assert sum(src[k]["count"] for k in SOURCES) == 24 * 60
        if n_known is not None:
            assert src["measured"]["count"] == n_known * 60
        assert src["all unknown"]["count"] == 24 * 60 - src["measured"]["count"]
        tot = sum(src[k]["sum_abs"] for k in SOURCES[1:])
        assert math.isclose(src["all unknown"]["sum_abs"], tot, rel_tol=1e-12)
        for row in src.values():
            assert row["count"] == 0 or row["mae"] >= abs(row["bias"]) - 1e-12
    if layout == "aligned":
        # Aligned: measured slots sit on the laser's rays (both references agree) and hold the
        # nearest return of a 15-degree bin around that ray, so never much more than the ray's
        # own range: the mean signed error is at most the noise (sigma 0.01 m, 0.015 m steps).
        m = res["laser"]["measured"]
        # (pybullet meshes against exact 2-D geometry: within a millimetre)
        assert abs(m["mae"] - res["slot"]["measured"]["mae"]) < 1e-3
        assert m["bias"] < 0.03 and m["mae"] < 0.5
    assert res["fov"] == 90


def test_estimation_job_rejects_unknown_references(tmp_path):
    job = Job("estimation", {**_estimation_job(steps=2).params, "references": ["sonar"]})
    with pytest.raises(ValueError, match="references"):
        run_job(job, str(tmp_path))


def test_run_job_caches_and_redoes_a_damaged_result(tmp_path):
    job = _estimation_job(steps=10)
    first = run_job(job, str(tmp_path))
    path = result_path(tmp_path, job)
    stamp = path.stat().st_mtime_ns
    assert _same(run_job(job, str(tmp_path)), first) and path.stat().st_mtime_ns == stamp
    path.write_text("{ not json")
    assert cached_result(tmp_path, job) is None
    again = run_job(job, str(tmp_path))
    assert _same(again["laser"], first["laser"])
    path.write_text(json.dumps({**first, "key": "estimation-0000000000000000"}))  # someone else's
    assert cached_result(tmp_path, job) is None


def test_a_job_listed_twice_runs_once(tmp_path):
    a, b = _estimation_job(steps=10), _estimation_job(steps=11)
    lines = []
    res = run_jobs([a, b, a], tmp_path, workers=1, log=lines.append)
    assert len(lines) == 2 and res[0] is res[2] and _same(res[0], run_job(a, str(tmp_path)))


def test_local_pool_and_inline_runs_give_identical_results(tmp_path, tiny_policy):
    train_dir = tmp_path / "a" / "train-0123456789abcdef"
    train_dir.mkdir(parents=True)
    (train_dir / "policy.pt").write_bytes(tiny_policy.read_bytes())
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "train-0123456789abcdef").symlink_to(train_dir)
    evals = [
        Job(
            "eval",
            {
                "policy_job": "train-0123456789abcdef",
                "policy_sensor": "camera90",
                "policy_seed": 0,
                "sensor": s,
                "layout": "paper",
                "estimator": "reproject",
                "world": "stage",
                "minutes": 0.2,
                "finetune": ft,
                "seed": 0,
                "repeats": r,
            },
        )
        for s, ft, r in (("camera90", False, 1), ("laser", True, 2), ("camera360", False, 1))
    ]
    jobs = evals + [_estimation_job(steps=15)]
    lines = []
    inline = run_jobs(jobs, tmp_path / "a", workers=1, log=lines.append)
    pooled = run_jobs(jobs, tmp_path / "b", workers=2, log=lambda _: None)
    assert all(_same(a, b, "wall_s") for a, b in zip(inline, pooled))
    assert len(lines) == len(jobs)
    lines.clear()
    cached = run_jobs(jobs, tmp_path / "a", workers=2, log=lines.append)
    assert all(_same(a, b) for a, b in zip(cached, inline)) and not lines
    with pytest.raises(ValueError, match="backend"):
        run_jobs(jobs, tmp_path, backend="slurm")
    with pytest.raises(ValueError, match="workers"):
        run_jobs(jobs, tmp_path, workers=0)


def test_a_failing_job_stops_the_run_with_its_error(tmp_path):
    bad = Job(
        "eval",
        {
            "policy_job": "train-ffffffffffffffff",
            "policy_sensor": "camera90",
            "policy_seed": 0,
            "sensor": "laser",
            "layout": "paper",
            "estimator": "reproject",
            "world": "stage",
            "minutes": 0.2,
            "finetune": False,
            "seed": 0,
            "repeats": 1,
        },
    )
    with pytest.raises(FileNotFoundError, match="policy"):
        run_jobs([bad], tmp_path, workers=1, log=lambda _: None)


def test_ray_backend_matches_local(tmp_path, tiny_policy):
    # CI sets HSR_REQUIRE_RAY (.ci/run installs hsr[ray]): there a missing Ray fails the test.
    if os.environ.get("HSR_REQUIRE_RAY"):
        import ray  # noqa: F401
    else:
        pytest.importorskip("ray")
    jobs = [_estimation_job(steps=12), _estimation_job(sensor="camera150", estimator="paper", steps=12)]
    local = run_jobs(jobs, tmp_path / "local", workers=1, log=lambda _: None)
    ray_res = run_jobs(jobs, tmp_path / "ray", backend="ray", log=lambda _: None)
    assert all(_same(a, b, "wall_s") for a, b in zip(local, ray_res))


def test_protocol_validation():
    for kw, match in (
        ({"sensors": ("sonar",)}, "sensors"),
        ({"sensors": ()}, "sensors"),
        ({"train_steps": 0}, "train_steps"),
        ({"repeats": 1.5}, "repeats"),
        ({"layout": "x"}, "layout"),
        ({"estimator": "x"}, "estimator"),
        ({"eval_minutes": -1.0}, "eval_minutes"),
        ({"seeds": ()}, "seeds"),
        ({"seeds": (0, 0)}, "seeds"),
        ({"precision_minutes": 0}, "precision_minutes"),
        ({"curve_bins": 0}, "curve_bins"),
        ({"recipe": "nope"}, "recipe"),
        ({"ddqn": {"lr": -1}}, "lr"),
        ({"sensors": ("laser", "laser")}, "twice"),
        ({"streams": 3}, "streams"),
    ):
        with pytest.raises(ValueError, match=match):
            Protocol(**kw)


def test_protocol_defaults_are_the_papers_method_over_five_seeds():
    from hsr.reproduce.study import recipes

    pr = Protocol()
    assert pr.seeds == (0, 1, 2, 3, 4) and pr.layout == "paper" and pr.estimator == "paper"
    assert pr.recipe == "reproduce-v1" and "reproduce-v1" in recipes()
    # The recipe's fields reach the training config; ddqn overrides them.
    cfg = pr.config(3)
    for k, v in recipes()["reproduce-v1"].items():
        assert cfg[k] == (list(v) if isinstance(v, tuple) else v), k
    assert cfg["seed"] == 3
    assert Protocol(ddqn={"lr": 5e-4}).config(0)["lr"] == 5e-4


def test_plan_has_every_test_of_the_paper():
    pr = Protocol(seeds=(0, 1))
    p = plan(pr)
    assert len(p.train) == 6 * 2
    assert len(p.transfer) == 6 * 2 * 6  # every policy x seed x sensor, all repeats in one job
    assert all(j.params["repeats"] == 5 and j.params["minutes"] == 5.0 for j in p.transfer.values())
    assert len(p.finetune) == 2 * 2 * 6  # the camera90 and camera360 policies
    assert {k[0] for k in p.finetune} == {"camera90", "camera360"}
    assert all(j.params["minutes"] == 60.0 and j.params["finetune"] for j in p.finetune.values())
    # Precision: Table 3's greedy cells (own policy; camera90/camera360 on every other sensor),
    # one 60-minute greedy run each.
    assert len(p.precision) == (6 + 2 * 5) * 2
    assert all(
        j.params["repeats"] == 1 and j.params["minutes"] == 60.0 and not j.params["finetune"]
        for j in p.precision.values()
    )
    assert ("camera120", 0, "laser") not in p.precision and ("camera120", 0, "camera120") in p.precision
    assert len(p.estimation) == 2 * 4 * 5  # 2 layouts x 4 estimator methods x 5 cameras
    # ... of which camera360's are one per layout: no slot of it is unknown, its estimator idle
    assert len({j.key for j in p.estimation.values()}) == 2 * 4 * 4 + 2
    # Eval jobs name the exact train job they load: its key changes with the training config.
    job = p.transfer["camera90", 1, "laser"]
    assert job.params["policy_job"] == p.train["camera90", 1].key
    other = plan(Protocol(seeds=(0, 1), train_steps=50_000))
    assert other.transfer["camera90", 1, "laser"].key != job.key
    assert len({j.key for j in p.all()}) == len(p.all())
    # The laser has no layout or estimator: another camera layout reuses its training.
    aligned = plan(Protocol(seeds=(0, 1), layout="aligned"))
    assert aligned.train["laser", 0].key == p.train["laser", 0].key
    assert aligned.train["camera90", 0].key != p.train["camera90", 0].key
    assert aligned.transfer["laser", 0, "laser"].key == p.transfer["laser", 0, "laser"].key


def test_reward_overrides_are_other_jobs_and_reach_the_environment(tmp_path, capsys):
    """Protocol.reward (--reward): a changed reward is in every job's parameters (other cache
    keys); ROBOTIS's reward, left alone, adds nothing, so the committed jobs keep their keys."""
    from hsr.cli import main
    from hsr.reproduce.jobs import _make_env
    from hsr.sim import RewardConfig

    base = plan(Protocol(sensors=("laser", "camera90"), seeds=(0,)))
    assert all("reward" not in j.params for j in base.all())
    flat = plan(Protocol(sensors=("laser", "camera90"), seeds=(0,), reward={"distance_base": 1}))
    trainings_and_evals = [j for j in flat.all() if j.kind != "estimation"]
    assert all(j.params["reward"] == {"distance_base": 1.0} for j in trainings_and_evals)
    assert not {j.key for j in trainings_and_evals} & {j.key for j in base.all()}
    assert "reward distance_base=1" in flat.train["laser", 0].describe()
    env = _make_env(flat.train["camera90", 0].params)
    try:
        assert env.reward_config == RewardConfig(distance_base=1.0)
    finally:
        env.close()
    for bad in ({"nonsense": 1}, {"distance_base": 0}, [("distance_base", 1)]):
        with pytest.raises(ValueError):
            Protocol(reward=bad)
    # through the CLI: checked when parsed (exit 2 naming the flag and the field)
    assert (
        main(["reproduce", "--plan", "--sensors", "laser", "--reward", "distance_base=1", "--out", str(tmp_path)]) == 0
    )
    assert f"{len(plan(Protocol(sensors=('laser',))).all())} jobs" in capsys.readouterr().out
    for bad, word in (
        ("distance_base=-1", "distance_base"),
        ("nonsense=1", "nonsense"),
        ("distance_base", "KEY=VALUE"),
    ):
        with pytest.raises(SystemExit) as info:
            main(["reproduce", "--plan", "--reward", bad, "--out", str(tmp_path)])
        err = capsys.readouterr().err
        assert info.value.code == 2 and "--reward" in err and word in err


def test_versus_names_every_protocol_difference(tmp_path):
    """versus.md says what differs: a --set or --reward override too, and a field an older
    results.json lacks counts as the Protocol's default, not as a difference."""
    from hsr.reproduce import report
    from hsr.reproduce.study import versus_comparisons

    base = Protocol(sensors=("laser",)).to_dict()
    older = {k: v for k, v in base.items() if k != "reward"}  # written before Protocol.reward
    mine = {**base, "ddqn": {"reward_scale": 0.01}, "reward": {"distance_base": 1.0}}
    v = versus_comparisons({"protocol": mine, "transfer": {}}, {"protocol": older, "transfer": {}}, "../other")
    assert v["differs"] == {"ddqn": [{"reward_scale": 0.01}, {}], "reward": [{"distance_base": 1.0}, {}]}
    assert (
        versus_comparisons({"protocol": base, "transfer": {}}, {"protocol": older, "transfer": {}}, "x")["differs"]
        == {}
    )
    v["cells"] = [{"test": "5min", "policy": "laser", "sensor": "laser", "diff": 0.01, "ci": [-0.02, 0.04]}]
    (path,) = report.write_versus({"versus": v}, tmp_path)
    text = path.read_text()
    assert 'ddqn `{"reward_scale": 0.01}` against `{}`' in text and 'reward `{"distance_base": 1.0}`' in text


def test_versus_refuses_runs_on_other_seed_streams():
    """Runs on other seed streams met other goal sequences: they cannot be paired. A protocol
    without ``streams`` (a results.json made before it) ran on the legacy stream 1."""
    from hsr.reproduce.study import versus_comparisons

    new = {"protocol": Protocol(sensors=("laser",)).to_dict(), "transfer": {}}
    old = {"protocol": {k: v for k, v in new["protocol"].items() if k != "streams"}, "transfer": {}}
    with pytest.raises(ValueError, match="seed-stream versions differ .2 against 1."):
        versus_comparisons(new, old, "x")
    legacy = {"protocol": Protocol(sensors=("laser",), streams=1).to_dict(), "transfer": {}}
    assert versus_comparisons(legacy, old, "x")["differs"] == {}


def test_results_schema_is_checked_and_old_files_upgrade(tmp_path):
    """results.json carries its schema; a reader refuses a version it does not know (naming the
    file), reads a file without one as 1 and recomputes its statistics (the seed-level ones
    included) from the runs it holds, on the legacy stream."""
    from hsr import stats
    from hsr.reproduce.study import RESULTS_SCHEMA, read_results, upgrade

    runs = [[0.9, 0.8, 0.85], [0.6, 0.7, 0.65], [0.75, 0.8, 0.7]]
    old = {
        "protocol": {k: v for k, v in Protocol(sensors=("laser",)).to_dict().items() if k != "streams"},
        "sensors": ["laser"],
        "transfer": {"laser": {"laser": {"seeds": [0, 1, 2], "runs": runs, "iqm": 0.0, "ci": None}}},
        "precision": {"laser": {"laser": {"seeds": [0, 1], "goals": [9, 0], "collisions": [1, 0]}}},
    }
    path = tmp_path / "results.json"
    for bad in (RESULTS_SCHEMA + 1, "2", 0):
        path.write_text(json.dumps({**old, "schema": bad}))
        with pytest.raises(ValueError, match=f"{path}: results schema"):
            read_results(path)
    path.write_text(json.dumps({"transfer": {}}))
    with pytest.raises(ValueError, match="not the results.json"):
        read_results(path)
    path.write_text(json.dumps(old))
    got = upgrade(read_results(path))
    assert got["schema"] == RESULTS_SCHEMA and got["protocol"]["streams"] == 1
    cell = got["transfer"]["laser"]["laser"]
    assert cell["iqm"] == pytest.approx(iqm_by_hand(runs)) and cell["ci"] == list(stats.stratified_ci(runs))
    assert cell["seed_level"] == stats.seed_level_ci(runs)
    prec = got["precision"]["laser"]["laser"]
    assert prec["success"] == [0.9, 0.0] and prec["ci"][1] == [0.0, 1.0]
    assert prec["pooled"]["success"] == pytest.approx(0.9)
    assert "seed_level" not in old["transfer"]["laser"]["laser"]  # the input is left as it was


def test_versus_pairs_only_runs_of_the_same_length():
    """A fine-tuning of 1 minute is not paired with one of 60 (nor 5-minute tests with 2-minute
    ones); the cells of the same length still are."""
    from hsr.reproduce.study import versus_comparisons

    cell = {"seeds": [0, 1], "runs": [[0.9, 0.8], [1.0, 0.7]]}
    other = {"seeds": [0, 1], "runs": [[0.8, 0.8], [0.9, 0.6]]}

    def results(**protocol):
        runs = {"camera360": {"camera360": cell}}
        return {"protocol": Protocol(sensors=("camera360",), **protocol).to_dict(), "transfer": runs, "finetune": runs}

    base = {
        **results(),
        "transfer": {"camera360": {"camera360": other}},
        "finetune": {"camera360": {"camera360": other}},
    }
    same = versus_comparisons(results(), base, "x")["cells"]
    assert [c["test"] for c in same] == ["5min", "60min"]
    short = versus_comparisons(results(finetune_minutes=1.0), base, "x")
    assert [c["test"] for c in short["cells"]] == ["5min"] and short["differs"]["finetune_minutes"] == [1.0, 60.0]
    assert versus_comparisons(results(eval_minutes=2.0), base, "x")["cells"][0]["test"] == "60min"


def test_budget_counts_cached_jobs_and_uses_measured_rates(tmp_path):
    from hsr.reproduce.jobs import result_path
    from hsr.reproduce.study import DEFAULT_RATES, budget

    pr = Protocol(sensors=("laser", "camera90"), seeds=(0,), repeats=2)
    p = plan(pr)
    b = budget(p, tmp_path)
    assert b["jobs"] == len(p.all()) and b["cached"] == 0
    train = p.train["laser", 0]
    expect = pr.train_steps / DEFAULT_RATES["train", "laser"]
    assert b["kinds"]["train"]["cpu_s"] == pytest.approx(expect + pr.train_steps / DEFAULT_RATES["train", "camera"])
    # A finished laser eval that took 10 s for its 2 x 5 minutes (3,000 steps): 300 steps/s.
    done = p.transfer["laser", 0, "laser"]
    result_path(tmp_path, done).write_text(json.dumps({"key": done.key, "wall_s": 10.0}))
    b2 = budget(p, tmp_path)
    assert b2["cached"] == 1 and b2["measured_rates"] == [("eval", "laser")]

    # Every other eval job: its steps over its class's rate (greedy on the laser: measured).
    def rate(j):
        cls = "laser" if j.params["sensor"] == "laser" else "camera"
        if j.params["finetune"]:
            return DEFAULT_RATES["finetune", cls]
        return 300.0 if cls == "laser" else DEFAULT_RATES["eval", cls]

    evals = [j for j in (*p.transfer.values(), *p.finetune.values(), *p.precision.values()) if j.key != done.key]
    assert len(evals) == 3 + 2 + 3
    want = sum(j.params["minutes"] * 300 * j.params["repeats"] / rate(j) for j in evals)
    assert b2["kinds"]["eval"]["cpu_s"] == pytest.approx(want)
    assert train.key  # (the training's estimate is unchanged by an eval's rate)
    assert b2["kinds"]["train"]["cpu_s"] == pytest.approx(b["kinds"]["train"]["cpu_s"])


def test_quick_pipeline_end_to_end_and_resumed(tmp_path):
    pr = Protocol.quick(
        sensors=("laser", "camera90", "camera360"),
        train_steps=400,
        repeats=2,
        eval_minutes=0.2,
        finetune_minutes=0.3,
        precision_minutes=0.3,
        estimation_steps=20,
    )
    assert pr.seeds == (0, 1)
    out = tmp_path / "results"
    lines = []
    res = reproduce(out, pr, workers=2, log=lines.append)
    assert len(lines) == len(plan(pr).all())
    for name in (
        "results.json",
        "table3.csv",
        "table3.md",
        "estimation.csv",
        "README.md",
        "fig9_training.png",
        "fig10_own.png",
        "fig11a_load90_5min.png",
        "fig11d_load360_60min.png",
        "transfer_heatmap.png",
        "estimation_mae.png",
    ):
        assert (out / name).stat().st_size > 100, name
    with open(out / "table3.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["sensor"] for r in rows] == ["laser", "camera90", "camera360"]
    # Table 3's cells: per training seed the median of its repeats (read from the per-job
    # results), then the median over the seeds; the IQM over all runs (by hand: 4 runs, the
    # middle two) and its CI: the stratified bootstrap of 2 seeds x 2 repeats has 16 equally
    # likely resamples, each 1/16 > 2.5 %, so its percentiles are exact (enumerated here). At
    # this budget the own cells score 0 on every run; the fine-tuned cells carry the check.
    p = plan(pr)
    cache = out / "cache"

    def runs(jobs, ps, s):
        return [[r["success"] for r in cached_result(cache, jobs[ps, seed, s])["repeats"]] for seed in pr.seeds]

    widths = []
    for s in pr.sensors:
        own = runs(p.transfer, s, s)
        assert float(rows[pr.sensors.index(s)]["own_5min_median"]) == pytest.approx(
            np.median([np.median(r) for r in own]), abs=1e-4
        )
        cell = res["transfer"][s][s]
        flat = np.sort(np.concatenate(own))
        assert len(flat) == 4 and cell["iqm"] == pytest.approx(flat[1:3].mean())
        assert cell["ci"] == pytest.approx(exact_bootstrap_ci(own, iqm_by_hand), abs=1e-9), s
        assert cell["ci"][0] <= cell["iqm"] <= cell["ci"][1]
        ft = runs(p.finetune, "camera90", s)
        assert res["finetune"]["camera90"][s]["median"] == pytest.approx(np.median([np.median(r) for r in ft]))
        assert res["finetune"]["camera90"][s]["per_seed"] == pytest.approx([np.median(r) for r in ft])
        ft_ci = res["finetune"]["camera90"][s]["ci"]
        assert ft_ci == pytest.approx(exact_bootstrap_ci(ft, iqm_by_hand), abs=1e-9), s
        widths.append(ft_ci[1] - ft_ci[0])
    assert max(widths) > 0  # at least one interval that is not a point
    # Precision: one long greedy run per seed; pooled goals and collisions with a Wilson CI.
    prec = res["precision"]["camera90"]["camera90"]
    one = [cached_result(cache, p.precision["camera90", seed, "camera90"])["repeats"] for seed in pr.seeds]
    assert [len(x) for x in one] == [1, 1] and prec["goals"] == [x[0]["goals"] for x in one]
    g, c = sum(prec["goals"]), sum(prec["collisions"])
    # This configuration's greedy runs end goal attempts (deterministic seeds): the pooled
    # success and its Wilson interval are defined, and checked against the closed form.
    assert g + c > 0, (prec["goals"], prec["collisions"])
    assert (prec["pooled"]["goals"], prec["pooled"]["collisions"]) == (g, c)
    assert prec["pooled"]["success"] == pytest.approx(g / (g + c))
    assert prec["pooled"]["ci"] == pytest.approx(wilson(g, g + c), abs=1e-9)
    for gs, cs, ci in zip(prec["goals"], prec["collisions"], prec["ci"]):
        if gs + cs == 0:
            assert ci == [0.0, 1.0]  # no attempt: nothing known (hsr.stats.success_rate's rule)
        else:
            assert ci == pytest.approx(wilson(gs, gs + cs), abs=1e-9)
    assert ("camera360", "laser") in {(k, s) for k, v in res["precision"].items() for s in v}
    # Paired comparisons: every loaded policy against the own policy of each other sensor.
    pairs = {(c["a"]["policy"], c["a"]["sensor"], c["a"]["test"]) for c in res["comparisons"]}
    assert ("camera90", "laser", "5min") in pairs and ("laser", "camera360", "5min") in pairs
    assert ("camera360", "camera90", "60min") in pairs and ("camera90", "camera90", "5min") not in pairs
    comp = next(
        c
        for c in res["comparisons"]
        if (c["a"]["policy"], c["a"]["sensor"], c["a"]["test"]) == ("camera90", "laser", "5min")
    )
    a, b = np.concatenate(runs(p.transfer, "camera90", "laser")), np.concatenate(runs(p.transfer, "laser", "laser"))
    assert comp["mean_diff"] == pytest.approx(np.mean(a - b)) and comp["n"] == 4
    # Learning curves: per seed, goals / (goals + collisions) of the episodes ending in each bin.
    curve = res["training"]["laser"]["curve"]
    assert len(curve["steps"]) == pr.curve_bins and len(curve["per_seed"]) == 2
    with open(cache / res["training"]["laser"]["metrics"][0].removeprefix("cache/"), newline="") as f:
        episodes = [(int(r["step"]), int(r["goals"]), int(r["collisions"])) for r in csv.DictReader(f)]
    width = pr.train_steps / pr.curve_bins
    for k in range(pr.curve_bins):
        inside = [(g, c) for st, g, c in episodes if k * width < st <= (k + 1) * width]
        g, c = sum(x[0] for x in inside), sum(x[1] for x in inside)
        assert curve["per_seed"][0][k] == (pytest.approx(g / (g + c)) if g + c else None), k
    for name in ("precision.md", "comparisons.md", "fig9_goals.png", "families.md", "rliable_scores.json"):
        assert (out / name).stat().st_size > 100, name
    # Schema 2: every cell has its seed-level interval (2 seeds), the families their Holm
    # decisions; the paper family counts each distinct cell once (laser 1, camera90 5 columns
    # of which its own and its 90-degree policy are one cell, camera360 likewise: 1 + 4 + 4).
    assert res["schema"] == 2 and res["protocol"]["streams"] == 2
    assert all(c["seed_level"]["seeds"] == 2 for row in res["transfer"].values() for c in row.values())
    fams = {f["key"]: f for f in res["families"]}
    assert fams["paper"]["size"] == 9 and fams["transfer"]["size"] == len(res["comparisons"])
    assert all("holm" in c for c in res["comparisons"])
    # the fine-tunings are on their own stream: compared unpaired with the 5-minute runs
    assert {c["paired"] for c in res["comparisons"] if c["a"]["test"] == "60min"} == {False}
    assert {c["paired"] for c in res["comparisons"] if c["a"]["test"] == "5min"} == {True}
    # rliable's layout: runs (seed, repeat) x tasks (sensors), the cells' runs as columns.
    scores = json.loads((out / "rliable_scores.json").read_text())["matrices"]
    m = scores["transfer/camera90"]
    assert m["tasks"] == list(pr.sensors) and m["runs"] == [[0, 0], [0, 1], [1, 0], [1, 1]]
    for j, s in enumerate(pr.sensors):
        assert [row[j] for row in m["scores"]] == np.concatenate(runs(p.transfer, "camera90", s)).tolist()
    assert np.asarray(scores["own/5min"]["scores"]).shape == (4, 3)
    # Rendering again from results.json alone (no cache, no job) gives the same pages.
    pages = ("table3.md", "comparisons.md", "families.md", "precision.md", "README.md", "rliable_scores.json")
    before = {n: (out / n).read_text() for n in pages}
    from hsr.reproduce.study import rerender

    rerender(out)
    assert {n: (out / n).read_text() for n in pages} == before
    # A stage alone (the greedy evaluations of another evaluation seed): those jobs run, the
    # fine-tunings wait; nothing is written.
    from dataclasses import replace

    from hsr.reproduce.study import run_roles

    later = replace(pr, eval_seed=1)
    assert run_roles(later, cache, ("transfer",), workers=1, log=lambda line: None) == len(plan(later).transfer)
    assert all(cached_result(cache, j) for j in plan(later).transfer.values())
    assert not any(cached_result(cache, j) for j in plan(later).finetune.values())
    assert run_roles(later, cache, ("transfer",), workers=1) == 0
    with pytest.raises(ValueError, match="roles"):
        run_roles(later, cache, ("greedy",))
    assert not list((out / "cache").glob("*/checkpoint.pt"))  # replay buffers are not kept
    readme = (out / "README.md").read_text()
    assert "--quick" in readme and "Table 3" in readme
    # Resumed: everything is cached, nothing runs, the outputs are rewritten.
    lines.clear()
    (out / "table3.md").unlink()
    again = reproduce(out, pr, workers=2, log=lines.append)
    assert not lines and (out / "table3.md").exists()
    assert again["transfer"] == res["transfer"]
    sessions = json.loads((out / "sessions.json").read_text())  # the rewrite ran nothing: not logged
    assert len(sessions) == 1 and sessions[0]["jobs_run"] == len(plan(pr).all())
    # A variant sharing the cache runs only the jobs it does not share (not the laser's
    # training and own evaluations, nor the estimation runs).
    variant = Protocol.quick(
        **{
            **{
                k: getattr(pr, k)
                for k in (
                    "sensors",
                    "train_steps",
                    "repeats",
                    "eval_minutes",
                    "finetune_minutes",
                    "precision_minutes",
                    "estimation_steps",
                )
            },
            "layout": "aligned",
        }
    )
    shared = {j.key for j in plan(pr).all()}
    new = [j for j in plan(variant).all() if j.key not in shared]
    assert 0 < len(new) < len(plan(variant).all())
    lines.clear()
    with pytest.raises(ValueError, match="versus"):
        reproduce(tmp_path / "aligned", variant, workers=2, cache=out / "cache", versus=tmp_path / "nothing")
    res2 = reproduce(tmp_path / "aligned", variant, workers=2, log=lines.append, cache=out / "cache", versus=out)
    assert len(lines) == len(new)
    # Versus: this variant minus the first run, paired cell by cell; the laser's own cell is
    # the same jobs in both and is left out.
    v = res2["versus"]
    assert v["differs"] == {"layout": ["aligned", "paper"]}
    cells = {(c["test"], c["policy"], c["sensor"]): c for c in v["cells"]}
    assert ("5min", "laser", "laser") not in cells
    got = cells["5min", "camera90", "camera90"]
    mid = lambda x: float(np.mean(np.sort(np.concatenate(x))[1:3]))  # noqa: E731  IQM of 4 runs
    assert got["diff"] == pytest.approx(
        mid(res2["transfer"]["camera90"]["camera90"]["runs"]) - mid(res["transfer"]["camera90"]["camera90"]["runs"])
    )
    assert (tmp_path / "aligned" / "versus.md").exists()
    assert res2["transfer"]["laser"]["laser"]["runs"] == res["transfer"]["laser"]["laser"]["runs"]
    assert res2["training"]["laser"]["metrics"][0].startswith("../results/cache/")


def test_cli_plan_and_bad_arguments(tmp_path, capsys):
    from hsr.cli import main

    assert main(["reproduce", "--plan", "--out", str(tmp_path)]) == 0
    # 6 sensors x 5 seeds: 30 trainings, 180 transfer cells, 2 x 6 x 5 fine-tuning cells,
    # (6 own + 2 x 5 loaded) x 5 precision runs, 2 layouts x 4 estimators x 4 single cameras
    # estimation runs, and camera360's, one per layout (its estimator is idle).
    printed = capsys.readouterr().out
    assert f"{30 + 180 + 60 + 80 + 2 * 4 * 4 + 2} jobs" in printed and "estimated CPU time" in printed
    assert main(["reproduce", "--quick", "--sensors", "laser,sonar", "--out", str(tmp_path)]) == 2
    assert "sensors" in capsys.readouterr().err
    # --set and --eval-seed reach the Protocol: other settings are other jobs (cache keys)
    from hsr.reproduce import Protocol, plan

    keys = lambda pr: {j.key for j in plan(pr).all()}  # noqa: E731
    base = keys(Protocol(sensors=("laser",)))
    assert not base & keys(Protocol(sensors=("laser",), ddqn={"target_every": 2000}))
    evals = {j.key for j in plan(Protocol(sensors=("laser",))).all() if j.kind == "eval"}
    other = keys(Protocol(sensors=("laser",), eval_seed=1))
    assert base - evals <= other and not evals & other  # the trainings are shared, the evaluations not
    capsys.readouterr()
    assert (
        main(
            [
                "reproduce",
                "--plan",
                "--sensors",
                "laser",
                "--set",
                "target_every=2000",
                "--eval-seed",
                "1",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    assert f"{len(plan(Protocol(sensors=('laser',))).all())} jobs" in capsys.readouterr().out
    assert main(["reproduce", "--plan", "--set", "lr=-1", "--out", str(tmp_path)]) == 2
    assert "lr" in capsys.readouterr().err
    assert main(["reproduce", "--plan", "--set", "nonsense=1", "--out", str(tmp_path)]) == 2
    assert "nonsense" in capsys.readouterr().err
    # --steps 0 is refused by argparse now (the flag is typed, issue 16): exit 2 naming --steps
    with pytest.raises(SystemExit) as info:
        main(["reproduce", "--quick", "--steps", "0", "--out", str(tmp_path)])
    assert info.value.code == 2 and "--steps" in capsys.readouterr().err
    # --quick through the CLI, end to end (the camera90 policy only: no camera360 columns).
    out = tmp_path / "cli"
    assert (
        main(
            [
                "reproduce",
                "--quick",
                "--sensors",
                "laser,camera90",
                "--steps",
                "300",
                "--repeats",
                "1",
                "--eval-minutes",
                "0.1",
                "--finetune-minutes",
                "0.1",
                "--precision-minutes",
                "0.1",
                "--workers",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "README.md" in printed and "camera90" in printed
    with open(out / "table3.csv", newline="") as f:
        rows = {r["sensor"]: r for r in csv.DictReader(f)}
    assert set(rows) == {"laser", "camera90"} and rows["camera90"]["load360_5min_median"] == ""
    assert rows["laser"]["paper_own_5min_median"] == "0.9300"


def _proc_state(pid: int) -> tuple[int, str] | None:
    """(parent pid, state letter) of a live process, from /proc; None when it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return int(fields[1]), fields[0]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_stop_when_the_runner_is_killed(tmp_path):
    # SIGKILL leaves the pool no time to shut down: the workers must not go on with jobs
    # nobody waits for (each resumes from its checkpoint on the next run).
    script = tmp_path / "runner.py"
    script.write_text(
        "import sys\n"
        "from hsr.reproduce import Protocol, plan, run_jobs\n"
        "if __name__ == '__main__':\n"
        "    p = plan(Protocol.quick(sensors=('laser',), train_steps=10**7))\n"
        "    run_jobs(list(p.train.values()), sys.argv[1], workers=2, log=lambda _: None)\n"
    )
    proc = subprocess.Popen([sys.executable, str(script), str(tmp_path / "cache")])

    def workers() -> list[int]:
        pids = [int(d.name) for d in Path("/proc").iterdir() if d.name.isdigit()]
        return [p for p in pids if (st := _proc_state(p)) is not None and st[0] == proc.pid]

    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(workers()) < 2:
            time.sleep(0.2)
        time.sleep(3.0)  # inside their jobs
        started = workers()
        assert len(started) >= 2, f"the pool did not start: {started}"
    finally:
        proc.kill()
        proc.wait()
    deadline = time.monotonic() + 15
    alive = started
    while alive and time.monotonic() < deadline:
        time.sleep(0.2)
        alive = [p for p in alive if (st := _proc_state(p)) is not None and st[1] != "Z"]
    assert not alive, f"workers {alive} outlived their runner"
