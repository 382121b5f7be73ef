"""Keeping the best greedy policy of a training (hsr.rl.SelectConfig, ``--select-every``):
what is selected, against the protocol written out; that training itself is untouched; resume;
refusals; the Protocol's jobs."""

from __future__ import annotations

import csv
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from hsr.rl import DDQNAgent, SelectConfig, train
from hsr.rl.config import SELECT_SEED
from hsr.rl.policy import load_policy_file
from hsr.rl.train import CHECKPOINT_NAME, load_checkpoint

sys.path.insert(0, str(Path(__file__).parent))
from test_rl import SMALL, Corridor  # noqa: E402
from test_rl_engine import VEC, _plain_repeat, _rows, _same_weights  # noqa: E402

#: 1 simulated minute (300 steps of the default 0.2 s) x 2 repeats every 300 steps
SEL = SelectConfig(every=300, repeats=2, minutes=1.0)


def _capture(store: dict):
    """on_step: the online weights after each step (every lane of a batched step is called
    after its learning: at the batch's last lane, step is the batch's end)."""

    def on_step(s):
        store[s["step"]] = {k: v.clone() for k, v in s["agent"].online.state_dict().items()}

    return on_step


def _sabotage(at: int, store: dict):
    """on_step: at step ``at`` (a selection step, the end of its batch) the greedy policy is
    broken: +1000 on the output bias of action 0 (left, into the Corridor's wall), so that the
    selection there scores 0; undone at the next step. Then the online weights are captured
    into ``store`` (see _capture). Both runs get it, so their training stays identical."""
    capture = _capture(store)

    def on_step(s):
        if s["step"] in (at, at + 1):
            with torch.no_grad():
                list(s["agent"].online.parameters())[-1][0] += 1000.0 if s["step"] == at else -1000.0
        capture(s)

    return on_step


def _selection_rows(run: Path) -> list[dict]:
    with open(run / "selection.csv", newline="") as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


@pytest.mark.parametrize("config,steps", [(SMALL, 1_200), (VEC, 1_201)])
def test_selection_keeps_the_best_greedy_weights(tmp_path, config, steps):
    """The selected run: every select.every steps (a batched step passing a multiple) and at the
    end, the greedy policy's goals and collisions equal the protocol written out on those
    weights (the reference run's, captured); policy.pt holds the weights of the highest pooled
    success (the first of a tie); and the training is the run without selection, bit for bit.
    The first selection's policy is sabotaged (_sabotage), so the best is not the first."""
    ref, sel = tmp_path / "ref", tmp_path / "sel"
    weights: dict = {}
    train(Corridor, steps, ref, config, checkpoint_every=400, progress=False, on_step=_sabotage(SEL.every, weights))
    res = train(
        Corridor, steps, sel, config, checkpoint_every=400, progress=False, select=SEL, on_step=_sabotage(SEL.every, {})
    )
    assert _rows(ref / "metrics.csv") == _rows(sel / "metrics.csv")
    assert _same_weights(
        load_checkpoint(ref / CHECKPOINT_NAME)["agent"]["online"],
        load_checkpoint(sel / CHECKPOINT_NAME)["agent"]["online"],
    )

    n = config.n_envs
    ends = [t for t in range(n, steps + n, n) if t <= steps] + ([steps] if steps % n else [])
    due = [t for i, t in enumerate(ends) if t // SEL.every > (ends[i - 1] if i else 0) // SEL.every or t == steps]
    rows = _selection_rows(sel)
    assert [int(r["step"]) for r in rows] == due == [r["step"] for r in res.selection]
    successes = []
    for r in rows:
        agent = DDQNAgent(3, 3, config)
        agent.online.load_state_dict(weights[int(r["step"])])
        counts = [_plain_repeat(agent, Corridor, 300, SELECT_SEED, rep, "select") for rep in range(SEL.repeats)]
        goals, collisions = sum(g for g, _ in counts), sum(c for _, c in counts)
        assert (r["goals"], r["collisions"]) == (goals, collisions)
        successes.append(goals / (goals + collisions) if goals + collisions else 0.0)
    # the sabotaged first selection scores 0, later ones more: "the best" is a real choice
    assert successes[0] == 0.0 and max(successes) > 0.0, successes
    best = int(np.argmax(successes))  # argmax: the first of the highest
    assert best > 0
    assert res.policy_step == due[best]
    assert [int(r["best"]) for r in rows] == [int(s > max(successes[:i], default=-1)) for i, s in enumerate(successes)]
    saved = load_policy_file(sel / "policy.pt")
    assert _same_weights(saved["weights"], weights[due[best]])
    assert saved["meta"]["steps"] == due[best] and saved["meta"]["select"] == SEL.to_dict()
    # without selection, policy.pt is the last weights
    assert _same_weights(load_policy_file(ref / "policy.pt")["weights"], weights[steps])


class Crash(Exception):
    pass


def test_selection_resume_equals_uninterrupted(tmp_path):
    """Killed after a selection but before the next checkpoint, resumed: the same selections,
    the same policy.pt and the same training as the run that never stopped."""
    full, part = tmp_path / "full", tmp_path / "part"
    train(Corridor, 1_500, full, SMALL, checkpoint_every=400, progress=False, select=SEL)

    def crash(s):
        if s["step"] == 1_000:  # selections at 300, 600 and 900 done; checkpoint at 800
            raise Crash

    with pytest.raises(Crash):
        train(Corridor, 1_500, part, SMALL, checkpoint_every=400, progress=False, select=SEL, on_step=crash)
    assert [int(r["step"]) for r in _selection_rows(part)] == [300, 600, 900]
    assert [r["step"] for r in load_checkpoint(part / CHECKPOINT_NAME)["selection"]["history"]] == [300, 600]
    res = train(Corridor, 1_500, part, SMALL, checkpoint_every=400, resume=True, progress=False, select=SEL)
    assert _selection_rows(part) == _selection_rows(full)
    assert res.policy_step == max(int(r["step"]) for r in _selection_rows(full) if r["best"])  # the last new best
    assert _same_weights(
        load_policy_file(part / "policy.pt")["weights"], load_policy_file(full / "policy.pt")["weights"]
    )
    assert _same_weights(
        load_checkpoint(part / CHECKPOINT_NAME)["agent"]["online"],
        load_checkpoint(full / CHECKPOINT_NAME)["agent"]["online"],
    )
    # the selection is part of the run: resuming without it, or with another, is refused
    with pytest.raises(ValueError, match="select"):
        train(Corridor, 1_800, part, SMALL, resume=True, progress=False)
    with pytest.raises(ValueError, match="select"):
        train(Corridor, 1_800, part, SMALL, resume=True, progress=False, select=replace(SEL, every=600))


@pytest.mark.parametrize(
    "kw,error,word",
    [
        ({"every": -1}, ValueError, "select_every"),
        ({"every": 1.5}, TypeError, "select_every"),
        ({"every": True}, TypeError, "select_every"),
        ({"repeats": 0}, ValueError, "select_repeats"),
        ({"repeats": 10**6}, ValueError, "select_repeats"),
        ({"minutes": 0.0}, ValueError, "select_minutes"),
        ({"minutes": float("nan")}, ValueError, "select_minutes"),
        ({"minutes": "5"}, TypeError, "select_minutes"),
        ({"seed": -1}, ValueError, "select_seed"),
    ],
)
def test_select_config_refuses_bad_values(kw, error, word):
    with pytest.raises(error, match=word):
        SelectConfig(**kw)


def test_select_config_dict_round_trip_and_refusals(tmp_path):
    c = SelectConfig(every=5_000, repeats=3, minutes=2.5, seed=7)
    assert SelectConfig.from_dict(c.to_dict()) == c
    assert not SelectConfig().enabled and c.enabled
    with pytest.raises(ValueError, match="unknown SelectConfig fields: \\['often'\\]"):
        SelectConfig.from_dict({"often": 3})
    with pytest.raises(TypeError, match="from a dict"):
        SelectConfig.from_dict([("every", 3)])
    with pytest.raises(TypeError, match="select must be a SelectConfig"):
        train(Corridor, 100, tmp_path / "run", SMALL, progress=False, select={"every": 50})
    # off (every 0) is the run without selection: no selection.csv, no "select" in the run
    train(Corridor, 300, tmp_path / "off", SMALL, progress=False, select=SelectConfig())
    assert not (tmp_path / "off" / "selection.csv").exists()
    assert "select" not in load_checkpoint(tmp_path / "off" / CHECKPOINT_NAME)["meta"]


def test_protocol_selection_jobs_and_refusals(tmp_path, capsys):
    """Protocol.select_every (--select-every): a selecting training is another job (its own
    key; "select" in its parameters), the evaluations follow it; left at 0 nothing changes, so
    the committed jobs keep their keys."""
    from hsr.cli import main
    from hsr.reproduce import Protocol
    from hsr.reproduce.study import plan

    base = plan(Protocol(sensors=("laser",), seeds=(0,)))
    assert all("select" not in j.params for j in base.all())
    assert {j.key for j in base.all()} == {
        j.key for j in plan(Protocol(sensors=("laser",), seeds=(0,), select_every=0)).all()
    }
    sel = plan(Protocol(sensors=("laser",), seeds=(0,), select_every=10_000))
    assert sel.train["laser", 0].params["select"] == SelectConfig(every=10_000).to_dict()
    assert "best of every 10000 steps" in sel.train["laser", 0].describe()
    assert not {j.key for j in sel.all()} & {j.key for j in base.all()}
    assert all(j.params["policy_job"] == sel.train["laser", 0].key for j in sel.transfer.values())
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="select_every"):
            Protocol(select_every=bad)
    # On the legacy stream the selection's goal sequences are evaluation seed 1000's: refused;
    # on stream 2 the selection has a stream of its own, and the same seed is another sequence.
    with pytest.raises(ValueError, match="selection's seed"):
        Protocol(select_every=100, eval_seed=SELECT_SEED, streams=1)
    assert Protocol(select_every=100, eval_seed=SELECT_SEED).eval_seed == SELECT_SEED
    assert main(["reproduce", "--plan", "--sensors", "laser", "--select-every", "10000", "--out", str(tmp_path)]) == 0
    assert "0 cached" in capsys.readouterr().out
    with pytest.raises(SystemExit) as info:
        main(["reproduce", "--plan", "--select-every", "0", "--out", str(tmp_path)])
    assert info.value.code == 2
    assert "--select-every" in capsys.readouterr().err


def test_cli_train_select_every(tmp_path, capsys):
    from hsr.cli import main

    out = tmp_path / "run"
    args = ["train", "--sensor", "laser", "--steps", "300", "--out", str(out), "--quiet"]
    args += ["--set", "learning_starts=100", "--set", "hidden=[16]", "--select-every", "150"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "selected the policy of step" in text and "selection.csv" in text
    with open(out / "selection.csv", newline="") as f:
        assert [int(r["step"]) for r in csv.DictReader(f)] == [150, 300]
    assert torch.isfinite(next(iter(load_policy_file(out / "policy.pt")["weights"].values()))).all()
