"""hsr reproduce: job keys and cache, the runner's backends, repeat splitting, the estimation
job, and the whole --quick pipeline end to end (and resumed)."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from hsr.layout import PaperLayout
from hsr.reproduce import Job, Protocol, plan, reproduce, run_job, run_jobs
from hsr.reproduce.jobs import cached_result, result_path
from hsr.rl import DDQNConfig, evaluate, train
from hsr.sim import NavEnv

TINY = dict(hidden=(16, 16), learning_starts=20, batch_size=8, buffer_size=500, eps_decay_steps=100,
            n_step=3)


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
            one = evaluate(str(tiny_policy), make, minutes=0.2, repeats=1, finetune=finetune, seed=4,
                           first_repeat=r)
            assert one["repeats"] == [full["repeats"][r]], (finetune, r)
    with pytest.raises(ValueError, match="first_repeat"):
        evaluate(str(tiny_policy), make, minutes=0.2, repeats=1, first_repeat=-1)


def _estimation_job(sensor="camera90", layout="paper", estimator="reproject", steps=40):
    return Job("estimation", {"sensor": sensor, "layout": layout, "estimator": estimator,
                              "world": "stage", "steps": steps, "seed": 0, "references": ["laser", "slot"]})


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


def test_local_pool_and_inline_runs_give_identical_results(tmp_path, tiny_policy):
    train_dir = tmp_path / "a" / "train-0123456789abcdef"
    train_dir.mkdir(parents=True)
    (train_dir / "policy.pt").write_bytes(tiny_policy.read_bytes())
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "train-0123456789abcdef").symlink_to(train_dir)
    evals = [Job("eval", {"policy_job": "train-0123456789abcdef", "policy_sensor": "camera90",
                          "policy_seed": 0, "sensor": s, "layout": "paper", "estimator": "reproject",
                          "world": "stage", "minutes": 0.2, "finetune": ft, "seed": 0, "repeat": r})
             for s, ft, r in (("camera90", False, 0), ("laser", True, 1), ("camera360", False, 1))]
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
    bad = Job("eval", {"policy_job": "train-ffffffffffffffff", "policy_sensor": "camera90", "policy_seed": 0,
                       "sensor": "laser", "layout": "paper", "estimator": "reproject", "world": "stage",
                       "minutes": 0.2, "finetune": False, "seed": 0, "repeat": 0})
    with pytest.raises(FileNotFoundError, match="policy"):
        run_jobs([bad], tmp_path, workers=1, log=lambda _: None)


def test_ray_backend_matches_local(tmp_path, tiny_policy):
    pytest.importorskip("ray")
    jobs = [_estimation_job(steps=12), _estimation_job(sensor="camera150", estimator="paper", steps=12)]
    local = run_jobs(jobs, tmp_path / "local", workers=1, log=lambda _: None)
    ray_res = run_jobs(jobs, tmp_path / "ray", backend="ray", log=lambda _: None)
    assert all(_same(a, b, "wall_s") for a, b in zip(local, ray_res))


def test_protocol_validation():
    for kw, match in (({"sensors": ("sonar",)}, "sensors"), ({"sensors": ()}, "sensors"),
                      ({"train_steps": 0}, "train_steps"), ({"repeats": 1.5}, "repeats"),
                      ({"layout": "x"}, "layout"), ({"estimator": "x"}, "estimator"),
                      ({"eval_minutes": -1.0}, "eval_minutes"), ({"seeds": ()}, "seeds"),
                      ({"ddqn": {"lr": -1}}, "lr"), ({"sensors": ("laser", "laser")}, "twice")):
        with pytest.raises(ValueError, match=match):
            Protocol(**kw)


def test_plan_has_every_test_of_the_paper():
    pr = Protocol(seeds=(0, 1))
    p = plan(pr)
    assert len(p.train) == 6 * 2
    assert len(p.transfer) == 6 * 2 * 6 * 5  # every policy x seed x sensor x repeat
    assert len(p.finetune) == 2 * 2 * 6 * 5  # the camera90 and camera360 policies
    assert {k[0] for k in p.finetune} == {"camera90", "camera360"}
    assert all(j.params["minutes"] == 60.0 and j.params["finetune"] for j in p.finetune.values())
    assert len(p.estimation) == 2 * 2 * 5
    # Eval jobs name the exact train job they load: its key changes with the training config.
    job = p.transfer["camera90", 1, "laser", 3]
    assert job.params["policy_job"] == p.train["camera90", 1].key
    other = plan(Protocol(seeds=(0, 1), train_steps=50_000))
    assert other.transfer["camera90", 1, "laser", 3].key != job.key
    assert len({j.key for j in p.all()}) == len(p.all())
    # The laser has no layout or estimator: another camera layout reuses its training.
    aligned = plan(Protocol(seeds=(0, 1), layout="aligned"))
    assert aligned.train["laser", 0].key == p.train["laser", 0].key
    assert aligned.train["camera90", 0].key != p.train["camera90", 0].key
    assert aligned.transfer["laser", 0, "laser", 0].key == p.transfer["laser", 0, "laser", 0].key


def test_quick_pipeline_end_to_end_and_resumed(tmp_path):
    pr = Protocol.quick(sensors=("laser", "camera90", "camera360"), train_steps=400, repeats=2,
                        eval_minutes=0.2, finetune_minutes=0.3, estimation_steps=20)
    out = tmp_path / "results"
    lines = []
    res = reproduce(out, pr, workers=2, log=lines.append)
    assert len(lines) == len(plan(pr).all())
    for name in ("results.json", "table3.csv", "table3.md", "estimation.csv", "README.md",
                 "fig9_training.png", "fig10_own.png", "fig11a_load90_5min.png", "fig11d_load360_60min.png",
                 "transfer_heatmap.png", "estimation_mae.png"):
        assert (out / name).stat().st_size > 100, name
    with open(out / "table3.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["sensor"] for r in rows] == ["laser", "camera90", "camera360"]
    # Table 3's cells are the medians of the right repeats, read from the per-job results.
    p = plan(pr)
    for s in pr.sensors:
        own = [cached_result(out / "cache", p.transfer[s, 0, s, r])["success"] for r in range(2)]
        assert float(rows[pr.sensors.index(s)]["own_5min_median"]) == pytest.approx(np.median(own), abs=1e-4)
        ft = [cached_result(out / "cache", p.finetune["camera90", 0, s, r])["success"] for r in range(2)]
        assert res["finetune"]["camera90"][s]["median"] == pytest.approx(np.median(ft))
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
    variant = Protocol.quick(**{**{k: getattr(pr, k) for k in ("sensors", "train_steps", "repeats",
                                                                "eval_minutes", "finetune_minutes",
                                                                "estimation_steps")},
                                "layout": "aligned"})
    shared = {j.key for j in plan(pr).all()}
    new = [j for j in plan(variant).all() if j.key not in shared]
    assert 0 < len(new) < len(plan(variant).all())
    lines.clear()
    res2 = reproduce(tmp_path / "aligned", variant, workers=2, log=lines.append, cache=out / "cache")
    assert len(lines) == len(new)
    assert res2["transfer"]["laser"]["laser"] == res["transfer"]["laser"]["laser"]
    assert res2["training"]["laser"]["metrics"][0].startswith("../results/cache/")


def test_cli_plan_and_bad_arguments(tmp_path, capsys):
    from hsr.cli import main

    assert main(["reproduce", "--plan", "--out", str(tmp_path)]) == 0
    assert "266 jobs" in capsys.readouterr().out
    assert main(["reproduce", "--quick", "--sensors", "laser,sonar", "--out", str(tmp_path)]) == 2
    assert "sensors" in capsys.readouterr().err
    assert main(["reproduce", "--quick", "--steps", "0", "--out", str(tmp_path)]) == 2
    assert "train_steps" in capsys.readouterr().err
    # --quick through the CLI, end to end (the camera90 policy only: no camera360 columns).
    out = tmp_path / "cli"
    assert main(["reproduce", "--quick", "--sensors", "laser,camera90", "--steps", "300", "--repeats", "1",
                 "--eval-minutes", "0.1", "--finetune-minutes", "0.1", "--workers", "1", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "README.md" in printed and "camera90" in printed
    with open(out / "table3.csv", newline="") as f:
        rows = {r["sensor"]: r for r in csv.DictReader(f)}
    assert set(rows) == {"laser", "camera90"} and rows["camera90"]["load360_5min_median"] == ""
    assert rows["laser"]["paper_own_5min_median"] == "0.9300"
