"""Where one gradient step's time goes: the torch profiler over DDQNAgent.update calls on a
[256, 256] network, then the floor its arithmetic sets (docs/benchmarks.md, "the speed-quality
trade").

    python tools/profile_update.py [--batch 64] [--hidden 256,256] [--updates 100]

The floor: the 14 matrix products one update makes (the target and online networks on s',
the online network on s, and the backward pass), called alone on the same operands, the same
kernels and transposes, timed in CPU seconds in this process beside the whole update. With
``--env-rate`` (environment steps per second of the environment alone, from
tools/bench_train.py) it prints the training speed no implementation of this recipe's update
can pass on this CPU with one thread: one update's matrix products plus one environment step
per step, per replay ratio.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from hsr.rl import DDQNConfig
from hsr.rl.agent import DDQNAgent, _forward, _transposed
from hsr.rl.replay import ReplayBuffer
from torch.profiler import ProfilerActivity, profile


def matrix_products(agent: DDQNAgent, batch: tuple[torch.Tensor, ...]):
    """A function making the matrix products of ``agent.update(batch)`` and nothing else (the
    addmm of every layer of the three forward passes, then per layer, last first, the weight
    gradient and, but for the first layer, the product back through the weights), on operands
    of update's shapes and strides: the activations of a real forward pass, a gradient of the
    output's shape. Also returns the multiply-adds it makes."""
    obs, _, _, next_obs, _, _ = batch
    w = list(agent.online.parameters())
    # the transposed views update's forward passes multiply (agent._transposed)
    wt_online, wt_target = _transposed(agent.online), _transposed(agent.target)
    with torch.inference_mode():
        acts = [obs]
        q_all = _forward(wt_online, obs, acts)
        g_out = torch.ones_like(q_all)
        layers = len(w) // 2
        # the gradient entering layer i (its output's shape), as update's backward has it
        g_in = [torch.ones(len(obs), w[2 * i].shape[0]) for i in range(layers)]
    macs = 0
    for x in (next_obs, next_obs, obs):
        for i in range(layers):
            macs += x.shape[0] * w[2 * i].shape[1] * w[2 * i].shape[0]
    for i in range(layers):
        macs += w[2 * i].numel() * len(obs) * (2 if i else 1)

    def run() -> None:
        with torch.inference_mode():
            _forward(wt_target, next_obs)
            _forward(wt_online, next_obs)
            _forward(wt_online, obs)
            for i in range(layers - 1, -1, -1):
                g = g_out if i == layers - 1 else g_in[i]
                g.t().mm(acts[i])
                if i:
                    g.mm(w[2 * i])

    return run, macs


def cpu_time(fn, n: int) -> float:
    """Seconds of CPU per call: the best of three runs of ``n`` calls (after a warm-up)."""
    for _ in range(10):
        fn()
    best = float("inf")
    for _ in range(3):
        t = time.process_time()
        for _ in range(n):
            fn()
        best = min(best, (time.process_time() - t) / n)
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--hidden", default="256,256")
    ap.add_argument("--updates", type=int, default=100)
    ap.add_argument("--replay-ratio", type=float, default=1.0, help="gradient steps per environment step (floor)")
    ap.add_argument("--env-rate", type=float, default=None, help="environment alone, steps/s (floor)")
    args = ap.parse_args()
    if args.batch < 1 or args.updates < 1:
        ap.error("--batch and --updates must be positive")
    if args.replay_ratio <= 0 or (args.env_rate is not None and args.env_rate <= 0):
        ap.error("--replay-ratio and --env-rate must be positive")
    torch.set_num_threads(1)
    hidden = tuple(int(h) for h in args.hidden.split(","))
    obs_dim, n_actions = 26, 5  # the planner's 24 slots + goal heading and distance; 5 actions
    agent = DDQNAgent(obs_dim, n_actions, DDQNConfig(hidden=hidden, batch_size=args.batch))
    replay = ReplayBuffer(10_000, obs_dim)
    rng = np.random.default_rng(0)
    for _ in range(5_000):
        o, o2 = rng.random(obs_dim, dtype=np.float32), rng.random(obs_dim, dtype=np.float32)
        replay.add(o, int(rng.integers(n_actions)), float(rng.random()), o2, False, 0.99)
    batch = replay.sample(args.batch, rng)
    for _ in range(20):  # warm up
        agent.update(batch)
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(args.updates):
            agent.update(batch)
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=15))

    products, macs = matrix_products(agent, batch)
    t_update = cpu_time(lambda: agent.update(batch), args.updates)
    t_mm = cpu_time(products, args.updates)
    print(f"hidden {list(hidden)}, batch {args.batch}, 1 torch thread, best of 3 x {args.updates} calls, CPU time")
    print(f"  one update               {t_update * 1e6:8.0f} us")
    print(
        f"  its matrix products alone {t_mm * 1e6:7.0f} us  ({macs / 1e6:.1f} M multiply-adds, {macs / t_mm / 1e9:.1f} G/s)"
    )
    print(
        f"  the rest                 {(t_update - t_mm) * 1e6:8.0f} us  ({(t_update - t_mm) / t_update:.0%} of the update)"
    )
    per_step = args.replay_ratio * t_mm
    line = f"  floor at replay ratio {args.replay_ratio:g}: {1 / per_step:,.0f} steps/s with a free environment"
    if args.env_rate is not None:
        line += f", {1 / (per_step + 1 / args.env_rate):,.0f} with the environment at {args.env_rate:,.0f} steps/s"
    print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
