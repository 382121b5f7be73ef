"""Where one gradient step's time goes: the torch profiler over 100 DDQNAgent.update calls
on a [256, 256] network (docs/benchmarks.md, "the speed-quality trade").

    python tools/profile_update.py [--batch 64] [--hidden 256,256] [--updates 100]

One torch thread, a batch sampled from a replay buffer of 5,000 random transitions, 20
untimed updates first. Prints the profiler's table of the 15 operators with the most CPU time
of their own; writes nothing.
"""

from __future__ import annotations

import argparse

#: the planner's 24 slots + goal heading and distance; 5 actions
OBS_DIM, N_ACTIONS = 26, 5


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--hidden", default="256,256")
    ap.add_argument("--updates", type=int, default=100)
    return ap.parse_args(argv)


def random_batch(batch_size: int):
    """A replay batch of ``batch_size`` from 5,000 random transitions (seed 0)."""
    import numpy as np
    from hsr.rl.replay import ReplayBuffer

    replay = ReplayBuffer(10_000, OBS_DIM)
    rng = np.random.default_rng(0)
    for _ in range(5_000):
        o, o2 = rng.random(OBS_DIM, dtype=np.float32), rng.random(OBS_DIM, dtype=np.float32)
        replay.add(o, int(rng.integers(N_ACTIONS)), float(rng.random()), o2, False, 0.99)
    return replay.sample(batch_size, rng)


def main(argv=None) -> int:
    args = parse_args(argv)
    import torch
    from hsr.rl import DDQNConfig
    from hsr.rl.agent import DDQNAgent
    from torch.profiler import ProfilerActivity, profile

    torch.set_num_threads(1)
    hidden = tuple(int(h) for h in args.hidden.split(","))
    agent = DDQNAgent(OBS_DIM, N_ACTIONS, DDQNConfig(hidden=hidden, batch_size=args.batch))
    batch = random_batch(args.batch)
    for _ in range(20):  # warm up
        agent.update(batch)
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(args.updates):
            agent.update(batch)
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=15))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
