"""The hsr demo: the shipped policies drive the robot on the laser and on a camera, and every
stage is recorded to one Rerun file.

    hsr demo                                   # laser, then camera90; writes demo.rrd
    hsr demo --out run.rrd --sensor camera180 camera360 --steps 500
    hsr demo --overwrite                       # again: replaces demo.rrd
    rerun demo.rrd                             # open the recording

Each sensor runs the paper's evaluation protocol (:func:`hsr.rl.evaluate`) for ``--steps``
control steps (0.2 s each) with the shipped policy of that sensor
(``python/hsr/policies/<sensor>.pt``). A sensor without a shipped policy is driven by the
``laser`` policy, which is the paper's transfer test (a camera, homogenized, standing in for
the laser the policy was trained on); without any policy, by random actions. The runs follow
one another on the recording's timelines. ``make demo`` runs it.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from hsr.names import SENSORS

DEFAULT_SENSORS = ("laser", "camera90")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out",
        "--rrd",
        dest="rrd",
        type=Path,
        default=Path("demo.rrd"),
        metavar="PATH",
        help="the Rerun recording to write (default demo.rrd); an existing one only with --overwrite",
    )
    p.add_argument("--overwrite", action="store_true", help="replace the recording if it exists")
    p.add_argument(
        "--sensor",
        nargs="+",
        choices=SENSORS,
        default=list(DEFAULT_SENSORS),
        help="sensors to run, one after another (default: laser camera90)",
    )
    from hsr.cli import int_at_least, seed_type

    p.add_argument("--steps", type=int_at_least(1), default=300, help="control steps per sensor (default 300 = 1 min)")
    p.add_argument(
        "--policy", default=None, help="drive every sensor with this policy (a file or a shipped name) instead"
    )
    from hsr.cli import WORLD_HELP, add_setup_args, world_arg

    add_setup_args(p)

    p.add_argument("--world", type=world_arg, default="stage", metavar="NAME|PATH", help=WORLD_HELP)
    p.add_argument("--seed", type=seed_type, default=0)
    p.add_argument("--rrd-every", type=int_at_least(1), default=1, metavar="K", help="record one step in K")
    p.add_argument(
        "--rrd-stages",
        default=None,
        metavar="LIST",
        help="comma-separated entity families (default all: world,sensors,stages,sync,rl,eval)",
    )


def choose_policy(sensor: str, override: str | None, shipped: dict) -> tuple[str | None, str]:
    """(policy to load or None for random actions, why)."""
    if override is not None:
        return override, "--policy"
    if sensor in shipped:
        return sensor, f"shipped policy '{sensor}'"
    if "laser" in shipped:
        return "laser", (
            f"no shipped '{sensor}' policy (python/hsr/policies/{sensor}.pt): the laser "
            "policy drives it (the paper's transfer test)"
        )
    return None, "no shipped policy at all: random actions"


def _random_run(make_env, steps: int, seed: int, recorder) -> dict:
    import numpy as np

    env = make_env()
    rng = np.random.default_rng(seed)
    goals = collisions = 0
    env.reset(seed=seed)
    for t in range(steps):
        _, _, terminated, truncated, info = env.step(int(rng.integers(env.action_space.n)))
        goals += bool(info.get("goal_reached"))
        collisions += bool(info.get("collision"))
        recorder.on_eval_step({"repeat": 0, "step": t, "goals": goals, "collisions": collisions})
        if terminated or truncated:
            env.reset()
    env.close()
    success = goals / (goals + collisions) if goals + collisions else 0.0
    return {
        "policy": "random",
        "repeats": [{"repeat": 0, "goals": goals, "collisions": collisions, "success": success, "steps": steps}],
        "median_success": success,
        "minutes": steps * 0.2 / 60.0,
        "finetune": False,
    }


def run(args: argparse.Namespace) -> int:
    if args.steps < 1:
        print("hsr demo: --steps must be >= 1", file=sys.stderr)
        return 2
    from hsr.cli import setup_note
    from hsr.rl import evaluate, shipped_policies
    from hsr.rl.policy import resolve_policy
    from hsr.sim import NavEnv, World
    from hsr.viz import Recorder, parse_stages

    shipped = shipped_policies()
    if args.policy is not None:
        try:
            resolve_policy(args.policy)
        except FileNotFoundError as e:
            print(f"hsr demo: {e}", file=sys.stderr)
            return 2
    try:
        rec = Recorder(args.rrd, every=args.rrd_every, stages=parse_stages(args.rrd_stages), application_id="hsr demo")
    except (TypeError, ValueError) as e:
        print(f"hsr demo: bad recording option: {e}", file=sys.stderr)
        return 2

    print(
        f"hsr demo: {len(args.sensor)} run(s) of {args.steps} steps ({args.steps * 0.2:g} s simulated), "
        f"world '{args.world}', every stage recorded"
        + (f" (one step in {args.rrd_every})" if args.rrd_every > 1 else "")
    )
    rows = []
    with rec:
        for i, sensor in enumerate(args.sensor):
            policy, why = choose_policy(sensor, args.policy, shipped)
            print(f"  {sensor}: {why}", flush=True)
            note = None if policy is None else setup_note(policy, sensor, args.setup)
            if note:
                print(f"  note: {note}", flush=True)

            def make_env(sensor=sensor):
                return rec.wrap(NavEnv(sensor=sensor, world=World.load(args.world), **args.setup._asdict()))

            first = rec.step + 1
            t0 = time.perf_counter()
            try:
                if policy is None:
                    report = _random_run(make_env, args.steps, args.seed + i, rec)
                else:
                    report = evaluate(
                        policy,
                        make_env,
                        minutes=args.steps * 0.2 / 60.0,
                        repeats=1,
                        seed=args.seed + i,
                        on_step=rec.on_eval_step,
                    )
            except (ValueError, FileNotFoundError) as e:
                print(f"hsr demo: {sensor}: {e}", file=sys.stderr)
                return 2
            wall = time.perf_counter() - t0
            rec.log_eval_report({**report, "policy": f"{report.get('policy')} on {sensor}"})
            r = report["repeats"][0]
            rows.append((sensor, policy or "random", r["goals"], r["collisions"], r["success"], first, rec.step, wall))
    print()
    print(
        f"{'sensor':<10} {'policy':<10} {'goals':>5} {'collisions':>10} {'success':>8} "
        f"{'steps on the timeline':>22} {'wall':>7}"
    )
    for sensor, policy, g, c, s, a, b, wall in rows:
        label = Path(policy).stem if policy != "random" else policy
        print(f"{sensor:<10} {label:<10} {g:>5d} {c:>10d} {s:>8.0%} {f'{a}-{b}':>22} {wall:>6.1f}s")
    families = {}
    for path in rec.counts:
        top = "sensors" if path.startswith("world/robot/sensors") else path.split("/")[0]
        families[top] = families.get(top, 0) + 1
    size = args.rrd.stat().st_size / 1e6 if args.rrd.exists() else 0.0
    print()
    print(
        f"recording: {args.rrd.resolve()} ({size:.1f} MB; entities with data: "
        + ", ".join(f"{k} {v}" for k, v in sorted(families.items()))
        + ")"
    )
    print(f"open it with: rerun {args.rrd}")
    print("  timelines: step, sim_time, episode; the entity tree is in docs/recording.md")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m hsr.demo ARGS`` is ``hsr demo ARGS`` (its output checks and lock included)."""
    from hsr.cli import main as hsr_main

    return hsr_main(["demo", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    raise SystemExit(main())
