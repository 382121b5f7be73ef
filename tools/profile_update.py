"""Where one gradient step's time goes: the torch profiler over 100 DDQNAgent.update calls
on a [256, 256] network (docs/benchmarks.md, "the speed-quality trade").

    python tools/profile_update.py [--batch 64] [--hidden 256,256]
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from hsr.rl import DDQNConfig
from hsr.rl.agent import DDQNAgent
from hsr.rl.replay import ReplayBuffer
from torch.profiler import ProfilerActivity, profile


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--hidden", default="256,256")
    ap.add_argument("--updates", type=int, default=100)
    args = ap.parse_args()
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
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
