"""DDQNAgent.update (a hand-written forward/backward, clip and fused Adam) against an
independent reference written here: torch autograd, nn.utils.clip_grad_norm_ and
torch.optim.Adam(fused=True), the agent's update before it was written out."""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np
import pytest
import torch
from hsr.rl import DDQNAgent, DDQNConfig, ReplayBuffer
from torch import nn

OBS, ACTIONS = 26, 5
BASE = DDQNConfig(hidden=(64, 32), lr=1e-3, batch_size=48, n_step=5)


def autograd_update(online, target, optimizer, cfg: DDQNConfig, batch) -> tuple[float, float]:
    """The reference gradient step: returns (loss, gradient norm before clipping).
    (tools/bench_train.py times training with it too, as the baseline.)"""
    obs, actions, rewards, next_obs, terminated, discounts = batch
    with torch.no_grad():
        best = online(next_obs).argmax(dim=1, keepdim=True)
        value = target(next_obs).gather(1, best).squeeze(1)
        y = rewards + discounts * (1.0 - terminated) * value
    q = online(obs).gather(1, actions.reshape(-1, 1)).squeeze(1)
    loss = nn.functional.huber_loss(q, y, delta=cfg.huber_delta)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    norm = nn.utils.clip_grad_norm_(online.parameters(), cfg.grad_clip, foreach=True)
    optimizer.step()
    if cfg.target_update == "polyak":
        with torch.no_grad():
            for t, o in zip(target.parameters(), online.parameters()):
                t.mul_(1.0 - cfg.tau).add_(o, alpha=cfg.tau)
    return loss.item(), float(norm)


class Reference:
    """The autograd update on its own copies of an agent's networks, with its own Adam."""

    def __init__(self, agent: DDQNAgent) -> None:
        self.cfg = agent.config
        self.online = copy.deepcopy(agent.online)
        self.target = copy.deepcopy(agent.target)
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=self.cfg.lr, fused=True)
        self.pre_clip_norms = []

    def update(self, batch) -> float:
        loss, norm = autograd_update(self.online, self.target, self.optimizer, self.cfg, batch)
        self.pre_clip_norms.append(norm)
        return loss

    def sync_target(self) -> None:
        self.target.load_state_dict(self.online.state_dict())


def _batches(n: int, size: int, seed: int = 0, terminal_fraction: float = 0.2):
    """Random batches with n-step discounts (gamma**k, k in 1..5: episode ends inside the
    n steps) and terminated transitions; rewards on the environment's scale (+-200 terminals)."""
    g = torch.Generator().manual_seed(seed)
    for _ in range(n):
        k = torch.randint(1, 6, (size,), generator=g)
        term = (torch.rand(size, generator=g) < terminal_fraction).float()
        rewards = torch.randn(size, generator=g) * 5 + term * 200 * torch.sign(torch.randn(size, generator=g))
        yield (
            torch.randn(size, OBS, generator=g),
            torch.randint(0, ACTIONS, (size,), generator=g),
            rewards,
            torch.randn(size, OBS, generator=g),
            term,
            (0.99**k).float(),
        )


def _pair(cfg: DDQNConfig, seed: int = 0):
    torch.manual_seed(seed)
    agent = DDQNAgent(OBS, ACTIONS, cfg)
    return agent, Reference(agent)


def _assert_close(agent, ref, rtol):
    for (name, a), b in zip(agent.online.named_parameters(), ref.online.parameters()):
        np.testing.assert_allclose(a.detach().numpy(), b.detach().numpy(), rtol=rtol, atol=0, err_msg=name)
    for a, b in zip(agent.target.parameters(), ref.target.parameters()):
        np.testing.assert_allclose(a.detach().numpy(), b.detach().numpy(), rtol=rtol, atol=0)


def _identical(agent, ref) -> bool:
    nets = [(agent.online, ref.online), (agent.target, ref.target)]
    same = all(torch.equal(a, b) for x, y in nets for a, b in zip(x.parameters(), y.parameters()))
    for p, r in zip(agent.online.parameters(), ref.online.parameters()):
        sa, sr = agent.optimizer.state[p], ref.optimizer.state[r]
        same &= all(torch.equal(sa[k], sr[k]) for k in ("step", "exp_avg", "exp_avg_sq"))
    return same


@pytest.mark.parametrize("hidden", [(64, 32), (8,), (32, 16, 16)])
def test_one_update_equals_autograd(hidden):
    agent, ref = _pair(replace(BASE, hidden=hidden))
    (batch,) = _batches(1, BASE.batch_size)
    la, lr = agent.update(batch), ref.update(batch)
    assert la == pytest.approx(lr, rel=1e-6)
    _assert_close(agent, ref, rtol=1e-6)
    assert agent.updates == 1
    # the step moved the weights: the comparison is not of two untouched copies
    assert not torch.equal(next(agent.online.parameters()), next(ref.target.parameters()))


@pytest.mark.parametrize(
    "grad_clip,clipped",
    [(1e-3, True), (1e6, False)],
    ids=["clipping", "no-clipping"],
)
def test_200_updates_with_target_syncs_are_bit_identical(grad_clip, clipped):
    """Same weights and batches: after 200 updates with a hard target copy every 50, the
    online and target weights and Adam's state are bit for bit the reference's (the update
    calls the kernels autograd calls, in its order), losses included."""
    agent, ref = _pair(replace(BASE, grad_clip=grad_clip))
    for i, batch in enumerate(_batches(200, BASE.batch_size, seed=1)):
        assert agent.update(batch) == ref.update(batch)
        if i % 50 == 49:
            agent.sync_target()
            ref.sync_target()
    norms = np.array(ref.pre_clip_norms)
    assert (norms > grad_clip).all() if clipped else (norms < grad_clip).all()
    assert _identical(agent, ref)
    assert agent.updates == 200


def test_polyak_target_updates_equal_autograd():
    agent, ref = _pair(replace(BASE, target_update="polyak", tau=0.05))
    for batch in _batches(30, BASE.batch_size, seed=2):
        agent.update(batch)
        ref.update(batch)
    assert _identical(agent, ref)
    assert not torch.equal(next(agent.target.parameters()), next(agent.online.parameters()))


def test_terminated_transitions_do_not_bootstrap():
    """The target network only enters through non-terminal transitions: on an all-terminal
    batch, scaling its weights changes neither the loss nor the step; on a batch without
    terminals it changes the loss."""
    (done,) = _batches(1, BASE.batch_size, seed=3, terminal_fraction=1.1)
    assert bool(done[4].all())
    live = (*done[:4], torch.zeros_like(done[4]), done[5])
    out = {}
    for name, batch in (("done", done), ("live", live)):
        for scale in (1.0, 3.0):
            agent, _ = _pair(BASE)
            with torch.no_grad():
                for t in agent.target.parameters():
                    t.mul_(scale)
            out[name, scale] = (agent.update(batch), [p.clone() for p in agent.online.parameters()])
    assert out["done", 1.0][0] == out["done", 3.0][0]
    assert all(torch.equal(a, b) for a, b in zip(out["done", 1.0][1], out["done", 3.0][1]))
    assert out["live", 1.0][0] != out["live", 3.0][0]


def test_checkpoints_move_both_ways_between_update_and_autograd():
    """An autograd run's agent state (old checkpoints) resumes here bit for bit, and this
    agent's state_dict loads into torch's Adam: same layout."""
    agent, ref = _pair(BASE)
    batches = list(_batches(40, BASE.batch_size, seed=4))
    for b in batches[:20]:
        ref.update(b)
    old = {
        "online": ref.online.state_dict(),
        "target": ref.target.state_dict(),
        "optimizer": ref.optimizer.state_dict(),
        "updates": 20,
    }
    agent.load_state_dict(copy.deepcopy(old))
    for b in batches[20:]:
        agent.update(b)
        ref.update(b)
    assert _identical(agent, ref) and agent.updates == 40
    back = Reference(agent)
    back.optimizer.load_state_dict(copy.deepcopy(agent.state_dict()["optimizer"]))  # as a file would
    for b in _batches(10, BASE.batch_size, seed=5):
        agent.update(b)
        back.update(b)
    assert _identical(agent, back)


def test_checkpoint_before_the_first_update_resumes():
    """torch's Adam saves an empty state before its first step: such a checkpoint loads,
    and the first update is the reference's."""
    agent, ref = _pair(BASE)
    fresh = {
        "online": ref.online.state_dict(),
        "target": ref.target.state_dict(),
        "optimizer": torch.optim.Adam(ref.online.parameters(), lr=BASE.lr, fused=True).state_dict(),
        "updates": 0,
    }
    assert fresh["optimizer"]["state"] == {}
    agent.load_state_dict(fresh)
    for b in _batches(3, BASE.batch_size, seed=6):
        assert agent.update(b) == ref.update(b)
    assert _identical(agent, ref)


def test_learn_from_replay_equals_autograd():
    """Through the schedule (learn -> replay.sample -> update) as training calls it, and the
    schedule against its rule (docs/rl.md) written out: replay_ratio 0.5 gradient steps per
    environment step from learning_starts (10) on, so one every second step from step 11;
    a hard target copy at every multiple of target_every (7)."""
    cfg = replace(BASE, learning_starts=10, target_every=7, replay_ratio=0.5)
    agent, ref = _pair(cfg)
    rb = ReplayBuffer(500, OBS)
    rng = np.random.default_rng(0)
    for s in range(300):
        rb.add(
            rng.normal(size=OBS),
            int(rng.integers(ACTIONS)),
            float(rng.normal()),
            rng.normal(size=OBS),
            s % 17 == 0,
            0.99,
        )
    rng_a, rng_b = np.random.default_rng(1), np.random.default_rng(1)
    ref_agent = DDQNAgent(OBS, ACTIONS, cfg)
    ref_agent.update = ref.update
    synced = []

    def sync_target():
        synced.append(steps)
        ref.sync_target()

    ref_agent.sync_target = sync_target
    for steps in range(1, 120):
        la = agent.learn(rb, steps, rng_a)
        lb = ref_agent.learn(rb, steps, rng_b)
        assert la == lb
        assert len(la) == (1 if steps >= 10 and (steps - 10) % 2 == 1 else 0), steps
    assert agent.updates == 55 == len(range(11, 120, 2))
    assert synced == list(range(7, 120, 7))
    assert _identical(agent, ref)


@pytest.mark.parametrize("hidden", [(256, 256), (64, 32, 16)])
def test_bench_floor_makes_the_updates_matrix_products(hidden):
    """tools/bench_train.py's floor (docs/benchmarks.md) times the update's matrix products
    alone: its multiply-add count, and the products it makes, equal torch's FLOP counter on the
    autograd reference update (2 FLOPs per multiply-add)."""
    import runpy
    from pathlib import Path

    from torch.utils.flop_counter import FlopCounterMode

    tool = runpy.run_path(str(Path(__file__).resolve().parents[1] / "tools" / "bench_train.py"))
    cfg = replace(BASE, hidden=hidden, batch_size=64)
    agent, ref = _pair(cfg)
    batch = next(_batches(1, cfg.batch_size))
    with FlopCounterMode(display=False) as counter:
        ref.update(batch)
    reference = counter.get_total_flops()
    products, macs = tool["matrix_products"](agent, batch)
    with FlopCounterMode(display=False) as counter:
        products()
    assert 2 * macs == reference
    assert counter.get_total_flops() == reference


def test_bench_peak_makes_the_multiply_adds_it_counts():
    """tools/bench_train.py's bound at the core's peak divides the products' multiply-adds by
    hsr._core._bench.multiply_add_peak's rate: each of its 12 x 8 lanes must count up by one
    per round (x <- x * 1 + 1 from x = its chain's index), so the checksum is closed-form."""
    from hsr._core import _bench

    for iterations in (1, 1000, 2**24 - 12):
        try:
            rate, checksum = _bench.multiply_add_peak(iterations)
        except RuntimeError as e:  # not an x86-64 CPU with AVX2 and FMA
            pytest.skip(str(e))
        assert checksum == 8 * sum(i + iterations for i in range(12))
        assert np.isfinite(rate) and rate > 0
    for bad in (0, -5, 2**24 - 11, 2**40):
        with pytest.raises(ValueError, match="iterations must be in"):
            _bench.multiply_add_peak(bad)
