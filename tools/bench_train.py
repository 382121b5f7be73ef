"""Training and evaluation throughput, against baselines run in the same process.

    python tools/bench_train.py                          # laser and camera90, every figure
    python tools/bench_train.py --sensors laser --steps 5000 --no-sb3
    python tools/bench_train.py --recipes fast --set fast:replay_ratio=0.125
    python tools/bench_train.py --updates       # only the gradient step, against autograd

For each sensor, one after the other in this process, on one torch thread:

- ``update``: CPU microseconds of one gradient step (``DDQNAgent.update``) for each recipe's
  network and batch, beside its autograd reference (tests/test_agent_update.py) and beside
  the step's matrix products alone (:func:`matrix_products`), alternating in this
  process (``--updates``: only these lines);
- ``env``: the environment alone (``gymnasium.make("hsr/Nav-v0")``), random actions;
- one line per recipe (``hsr.rl.config.RECIPES``): ``hsr.rl.train`` with learning, timed over
  ``--steps`` environment steps after ``learning_starts`` (set to 500 for all, so the timing
  covers learning, not warm-up);
- ``--autograd``: below each recipe, the same training with the autograd gradient step
  (tests/test_agent_update.py's reference: the baseline);
- ``sb3``: stable-baselines3's DQN (net [256, 256], train_freq 1, batch 64, one gradient step
  per environment step, target copies every 500 steps) on the same environment, timed the
  same way (``pip install 'hsr[bench]'``; skipped with a note when it is not installed);
- for the first sensor, the paper's evaluation: 5 repeats x 5 simulated minutes of the
  shipped laser policy, greedy: wall time batched (the repeats side by side) and one repeat
  after the other, the best of two alternated runs of each.

Below each sensor's recipes, the floor each one's arithmetic sets on this CPU with one
thread: an environment step (the ``env`` line) plus ``replay_ratio`` times the matrix products
of one gradient step, per environment step. No implementation of the same update (the same
kernels, any overhead removed) trains faster. And the bound at the core's peak: the same with
the products' multiply-adds at the CPU's peak rate (``peak``: fused multiply-adds in
independent AVX2 chains, ``hsr._core._bench.multiply_add_peak``, the best of 7 runs), which no
matrix product reaches: no implementation of the same arithmetic, with any kernel, passes it.

Prints steps/s by the wall clock and per CPU second of this process (in parentheses: less
sensitive to other jobs on a shared machine), and ratios: each recipe against SB3 and against
the first recipe. A loaded machine slows every line; compare ratios, not absolute figures,
across runs. ``--json PATH`` also writes every figure there (atomically).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/_bench.py, under runpy too
import _bench  # noqa: E402

LEARNING_STARTS = 500
#: observation size of the laser and camera sensors (24 beams, heading, distance)
OBS_DIM = 26


def env_only(make_env, steps: int) -> float:
    """The environment's steps per second alone, random actions (seeded)."""
    env = make_env()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    t = time.perf_counter()
    _bench.drive(env, (rng.integers(env.action_space.n) for _ in range(steps)))
    dt = time.perf_counter() - t
    env.close()
    return steps / dt


def _mark(marks: dict, step: int) -> None:
    """Clock marks: wall and this process's CPU time at the first learning step and the last."""
    if step >= LEARNING_STARTS and "t0" not in marks:
        marks["t0"], marks["c0"], marks["s0"] = time.perf_counter(), time.process_time(), step
    marks["t1"], marks["c1"], marks["s1"] = time.perf_counter(), time.process_time(), step


def _rates(m: dict) -> tuple[float, float]:
    """(steps per wall second, steps per CPU second of this process)."""
    n = m["s1"] - m["s0"]
    return n / (m["t1"] - m["t0"]), n / (m["c1"] - m["c0"])


def _reference():
    """tests/test_agent_update.py's autograd reference of DDQNAgent.update."""
    tests = str(Path(__file__).resolve().parents[1] / "tests")
    if tests not in sys.path:
        sys.path.insert(0, tests)
    import test_agent_update

    return test_agent_update


def hsr_train(make_env, steps: int, config, autograd: bool = False) -> tuple[float, float]:
    """hsr's environment steps per second during learning (after learning_starts); with
    ``autograd``, each gradient step is the autograd reference's (the baseline)."""
    from hsr.rl import DDQNAgent, train

    marks = {}
    original = DDQNAgent.update
    if autograd:
        step = _reference().autograd_update

        def update(self, batch):
            self.updates += 1
            return step(self.online, self.target, self.optimizer, self.config, batch)[0]

        DDQNAgent.update = update
    try:
        with tempfile.TemporaryDirectory() as out:
            train(
                make_env,
                config.learning_starts + steps,
                out,
                config,
                checkpoint_every=10**9,
                progress=False,
                on_step=lambda s: _mark(marks, s["step"]),
            )
    finally:
        DDQNAgent.update = original
    return _rates(marks)


def sb3_train(make_env, steps: int) -> tuple[float, float] | None:
    """SB3 DQN's environment steps per second during learning, or None if not installed."""
    try:
        from stable_baselines3 import DQN
        from stable_baselines3.common.callbacks import BaseCallback
    except ImportError:
        return None

    class Clock(BaseCallback):
        def __init__(self):
            super().__init__()
            self.marks = {}

        def _on_step(self) -> bool:
            _mark(self.marks, self.num_timesteps)
            return True

    env = make_env()
    model = DQN(
        "MlpPolicy",
        env,
        policy_kwargs={"net_arch": [256, 256]},
        learning_rate=1e-3,
        buffer_size=200_000,
        learning_starts=LEARNING_STARTS,
        batch_size=64,
        train_freq=1,
        gradient_steps=1,
        target_update_interval=500,
        seed=0,
        device="cpu",
        verbose=0,
    )
    clock = Clock()
    model.learn(total_timesteps=LEARNING_STARTS + steps, callback=clock)
    env.close()
    return _rates(clock.marks)


def matrix_products(agent, batch):
    """A function making the matrix products of ``agent.update(batch)`` and nothing else: the
    addmm of every layer of the three forward passes (the target and online networks on s',
    the online network on s), then per layer, last first, the weight gradient and, but for the
    first layer, the product back through the weights; on operands of update's shapes and
    strides (the activations of a real forward pass, gradients of each layer's output shape).
    Also returns the multiply-adds it makes (tested against torch's FLOP counter)."""
    import torch
    from hsr.rl.agent import _forward, _transposed

    obs, _, _, next_obs, _, _ = batch
    w = list(agent.online.parameters())
    wt_online, wt_target = _transposed(agent.online), _transposed(agent.target)
    layers = len(w) // 2
    with torch.inference_mode():
        acts = [obs]
        _forward(wt_online, obs, acts)
        # the gradient entering layer i has its output's shape, as in update's backward pass
        grads = [torch.ones(len(obs), w[2 * i].shape[0]) for i in range(layers)]
    macs = sum(len(x) * w[2 * i].numel() for x in (next_obs, next_obs, obs) for i in range(layers))
    macs += sum(len(obs) * w[2 * i].numel() * (2 if i else 1) for i in range(layers))

    def run() -> None:
        with torch.inference_mode():
            _forward(wt_target, next_obs)
            _forward(wt_online, next_obs)
            _forward(wt_online, obs)
            for i in range(layers - 1, -1, -1):
                grads[i].t().mm(acts[i])
                if i:
                    grads[i].mm(w[2 * i])

    return run, macs


def multiply_add_peak(runs: int = 7) -> float:
    """The core's peak rate, float multiply-adds per second on one thread: the best of
    ``runs`` runs of 2**24 - 12 rounds of 96 fused multiply-adds (tests/test_agent_update.py
    checks the count through its checksum)."""
    from hsr._core import _bench

    return max(_bench.multiply_add_peak(2**24 - 12)[0] for _ in range(runs))


def update_cost(config, rounds: int = 7, calls: int = 100) -> tuple[float, float, float, int]:
    """CPU microseconds per gradient step of (``DDQNAgent.update``, the autograd reference of
    tests/test_agent_update.py, the update's matrix products alone) for the config's network
    and batch: from the same weights, on the same batch, alternating rounds of ``calls`` steps
    (so a change in load hits all three), each round after one untimed step; the median round
    of each. Last, the multiply-adds of those products."""
    import torch
    from hsr.rl import DDQNAgent

    torch.manual_seed(0)
    agent = DDQNAgent(OBS_DIM, 5, config)
    ref = _reference().Reference(agent)
    g = torch.Generator().manual_seed(0)
    n = config.batch_size
    batch = (
        torch.randn(n, OBS_DIM, generator=g),
        torch.randint(0, 5, (n,), generator=g),
        torch.randn(n, generator=g),
        torch.randn(n, OBS_DIM, generator=g),
        (torch.rand(n, generator=g) < 0.1).float(),
        torch.full((n,), 0.99**5),
    )
    products, macs = matrix_products(agent, batch)
    steps = {"new": lambda: agent.update(batch), "ref": lambda: ref.update(batch), "mm": products}
    times = _bench.alternated(steps, rounds, calls=calls, clock=time.process_time, setup=lambda name: steps[name]())
    return (*(float(np.median(times[name])) * 1e6 for name in steps), macs)


def evaluation_wall(make_env, rounds: int = 2) -> tuple[float, float]:
    """Wall seconds (batched, one repeat at a time) of one 5 x 5-minute greedy evaluation of
    the shipped laser policy, the best of ``rounds`` alternated runs of each: the first call in
    a process pays for loading the policy and warming torch, so one run each would charge it
    to whichever goes first. ``on_step`` makes the repeats run
    one after the other: the unbatched baseline."""
    from hsr.rl import evaluate

    def run(batched: bool) -> None:
        evaluate("laser", make_env, minutes=5.0, repeats=5, seed=0, on_step=None if batched else (lambda d: None))

    times = _bench.alternated({True: lambda: run(True), False: lambda: run(False)}, rounds)
    return min(times[True]), min(times[False])


def parse_args(argv=None) -> argparse.Namespace:
    """The command line; ``configs`` is added: {recipe name: its DDQNConfig}, learning from
    LEARNING_STARTS on."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sensors", default="laser,camera90")
    ap.add_argument(
        "--recipes",
        default="reproduce-v1,fast",
        help="comma-separated RECIPES names (a name not in RECIPES starts from the defaults: --set its fields)",
    )
    ap.add_argument("--steps", type=int, default=3000, help="learning steps timed per line")
    ap.add_argument(
        "--set", action="append", default=[], metavar="RECIPE:KEY=VALUE", help="override a recipe's DDQNConfig field"
    )
    ap.add_argument("--no-sb3", action="store_true", help="skip the stable-baselines3 line")
    ap.add_argument("--updates", action="store_true", help="only the gradient-step cost per recipe, against autograd")
    ap.add_argument(
        "--autograd", action="store_true", help="also train each recipe with the autograd update (the baseline)"
    )
    ap.add_argument("--no-eval", action="store_true", help="skip the evaluation timing")
    ap.add_argument("--json", default=None, help="write every figure to this path")
    args = ap.parse_args(argv)
    from hsr.rl import DDQNConfig
    from hsr.rl.config import RECIPES

    args.recipes = [r.strip() for r in args.recipes.split(",") if r.strip()]
    args.configs = {}
    for name in args.recipes:
        if name not in RECIPES and not any(item.startswith(name + ":") for item in args.set):
            ap.error(
                f"unknown recipe {name!r} (RECIPES: {', '.join(RECIPES)}; or define it with --set {name}:KEY=VALUE)"
            )
        over = dict(RECIPES.get(name, {}))
        for item in args.set:
            target, _, kv = item.partition(":")
            k, _, v = kv.partition("=")
            if target == name:
                over[k] = json.loads(v)
        args.configs[name] = DDQNConfig.from_dict(
            {**DDQNConfig().to_dict(), **over, "learning_starts": LEARNING_STARTS}
        )
    if args.updates:
        args.sensors = ""
    return args


def print_setup(args) -> None:
    import torch

    print(
        f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, torch "
        f"{torch.__version__}, 1 torch thread, load average {os.getloadavg()[0]:.1f}, "
        f"{args.steps} learning steps per line"
    )
    for name, c in args.configs.items():
        print(
            f"  {name}: n_envs {c.n_envs}, replay_ratio {c.replay_ratio}, batch {c.batch_size}, "
            f"hidden {list(c.hidden)}, n_step {c.n_step}"
        )


def bench_updates(configs: dict, results: dict) -> float:
    """The gradient step's lines: each recipe's update against autograd and its matrix
    products, and the core's peak, printed and put in ``results``; returns the peak."""
    print(
        "\none gradient step, CPU us (DDQNAgent.update; the autograd reference, same process; "
        "its matrix products alone)"
    )
    peak = results["multiply_add_peak"] = multiply_add_peak()
    for name, c in configs.items():
        new, ref, mm, macs = update_cost(c)
        results["updates"][name] = {
            "update_us": new,
            "autograd_us": ref,
            "matrix_products_us": mm,
            "multiply_adds": macs,
        }
        print(
            f"  {name + ' ' + str(list(c.hidden)) + ' b' + str(c.batch_size):<26}{new:>7.0f} {ref:>7.0f}   "
            f"x{ref / new:.2f}   {mm:>7.0f} ({mm / new:.0%} of the update; {macs / 1e6:.1f} M multiply-adds "
            f"at {macs / mm / 1e3:.1f} G/s, {macs / mm * 1e6 / peak:.0%} of the peak)"
        )
    print(f"  peak: {peak / 1e9:.1f} G multiply-adds/s (AVX2 FMA chains, one thread, best of 7)")
    return peak


def measure_training(make, args) -> dict:
    """Steps per second of the environment alone and of each training line (hsr's recipes,
    with --autograd their autograd twins, SB3 unless --no-sb3)."""
    r = {"env": env_only(make, args.steps)}
    for name, c in args.configs.items():
        r[name] = hsr_train(make, args.steps, c)
        if args.autograd:
            r[name + " autograd"] = hsr_train(make, args.steps, c, autograd=True)
    if not args.no_sb3:
        r["sb3"] = sb3_train(make, args.steps)
    return r


def print_training(sensor: str, r: dict, args) -> None:
    """Each recipe's rates, against SB3 and against the first recipe."""
    print(f"\n{sensor}: environment steps per second (wall clock; per CPU second of this process)")
    print(f"  {'env alone':<16}{r['env']:>9.0f}")
    first = args.recipes[0] if args.recipes else None
    for name in args.recipes:
        (w, c) = r[name]
        line = f"  {'hsr ' + name:<16}{w:>9.0f} ({c:.0f})"
        if r.get("sb3"):
            line += f"   x{w / r['sb3'][0]:.2f} SB3 (x{c / r['sb3'][1]:.2f})"
        if name != first:
            line += f"   x{w / r[first][0]:.2f} {first} (x{c / r[first][1]:.2f})"
        print(line)
        if args.autograd:
            (wa, ca) = r[name + " autograd"]
            print(
                f"  {'  autograd':<16}{wa:>9.0f} ({ca:.0f})   the update {w / wa:.2f}x faster ({c / ca:.2f}x per CPU s)"
            )


def floors(r: dict, args, updates: dict, peak: float) -> None:
    """Each recipe's floor, put in ``r`` and printed: one environment step plus replay_ratio
    updates' matrix products per step, as timed and as their multiply-adds would take at the
    core's peak rate."""
    for name in args.recipes:
        u, ratio = updates[name], args.configs[name].replay_ratio
        r[name + " floor"] = 1.0 / (1.0 / r["env"] + ratio * u["matrix_products_us"] * 1e-6)
        r[name + " peak floor"] = 1.0 / (1.0 / r["env"] + ratio * u["multiply_adds"] / peak)
        print(
            f"  {'floor ' + name:<16}{r[name + ' floor']:>9.0f}   (the environment + the matrix products); "
            f"at the peak {r[name + ' peak floor']:.0f}"
        )


def print_sb3(r: dict) -> None:
    print(
        f"  {'sb3 DQN':<16}{r['sb3'][0]:>9.0f} ({r['sb3'][1]:.0f})"
        if r["sb3"]
        else "  sb3 DQN         not installed (pip install 'hsr[bench]')"
    )


def bench_evaluation(make, r: dict) -> None:
    r["eval_batched_s"], r["eval_sequential_s"] = evaluation_wall(make)
    print(
        f"  evaluation 5 x 5 min, shipped laser policy: {r['eval_batched_s']:.1f} s batched, "
        f"{r['eval_sequential_s']:.1f} s one repeat at a time "
        f"(x{r['eval_sequential_s'] / r['eval_batched_s']:.2f})"
    )


def bench_sensor(sensor: str, args, results: dict, peak: float) -> dict:
    """One sensor's lines, printed; returns its entry of the JSON result."""
    import gymnasium as gym

    def make(sensor=sensor):
        return gym.make("hsr/Nav-v0", sensor=sensor)

    r = measure_training(make, args)
    print_training(sensor, r, args)
    floors(r, args, results["updates"], peak)
    if not args.no_sb3:
        print_sb3(r)
    if not args.no_eval and sensor == args.sensors.split(",")[0]:
        bench_evaluation(make, r)
    return r


def main(argv=None) -> int:
    args = parse_args(argv)
    import hsr.sim  # noqa: F401  (registers hsr/Nav-v0; pybullet's banner comes before the figures)
    import torch

    torch.set_num_threads(1)
    print_setup(args)
    results = {"load_average": os.getloadavg()[0], "steps": args.steps, "sensors": {}, "updates": {}}
    peak = bench_updates(args.configs, results)
    for sensor in filter(None, args.sensors.split(",")):
        results["sensors"][sensor] = bench_sensor(sensor, args, results, peak)
    if args.json:
        _bench.write_json(args.json, results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
