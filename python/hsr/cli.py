"""The ``hsr`` command: train and evaluate policies, regenerate results.

    hsr train --sensor laser --steps 60000 --out runs/laser
    hsr eval --policy laser --sensor camera90 --minutes 5 --repeats 5 --json out.json
    hsr demo --out demo.rrd                  # shipped policies, every stage recorded; rerun demo.rrd
    hsr reproduce --out docs/results [--quick]   # the paper's Tests 1-5, Table 3, figures
    hsr scan run.bag --out scan.bag --depth-topic /camera/depth/image_raw --odom-topic /odom

``--rrd PATH`` (train, eval, demo) records every stage to a Rerun file (docs/recording.md); ``hsr scan
--rrd PATH`` records a log's conversion (docs/io.md).

Errors a user can cause (bad flags, unwritable output paths, bad files, an output another
process is writing) print one line naming the argument and exit with status 2; output paths
are checked before any work starts, and each is locked while the command runs; Ctrl-C,
SIGTERM and SIGHUP print one line and exit with 128 + the signal's number, after removing
what the command had half written (the exit codes: :data:`EXIT_CODES`, docs/robustness.md).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import sys
from pathlib import Path
from typing import NamedTuple

from hsr._io import (
    OutputInUse,
    atomic_write,
    check_apart,
    check_output_dir,
    check_output_file,
    check_output_path,
    is_temporary_of,
    output_lock,
)
from hsr.names import DEFAULT_SETUP, ESTIMATORS, LAYOUTS, SENSORS, SETUPS, WORLDS

#: the largest seed (numpy, python and torch.manual_seed all take it); = DDQNConfig's MAX_SEED
MAX_SEED = 2**63 - 1

#: the exit statuses of ``hsr`` (docs/robustness.md has the table)
EXIT_OK = 0
#: an error hsr did not foresee: a traceback, a defect to report (Python's own status)
EXIT_BUG = 1
#: an error the user can cause: a bad flag or file, an output that cannot be written or is in
#: use by another process, a file-system error during the work (argparse's status too)
EXIT_USAGE = 2
#: stopped by a signal: 128 + its number (SIGHUP 129, SIGINT 130, SIGTERM 143)
EXIT_SIGNAL_BASE = 128
#: the signals that stop a command cleanly (half-written outputs removed, locks released)
STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))
EXIT_CODES = {
    EXIT_OK: "success",
    EXIT_BUG: "an unforeseen error (a traceback): a defect of hsr",
    EXIT_USAGE: "bad input or output: one line on stderr names the argument",
    **{EXIT_SIGNAL_BASE + s: f"stopped by {signal.Signals(s).name}" for s in STOP_SIGNALS},
}


class Output(NamedTuple):
    """An output path of a command (``set_defaults(outputs={dest: Output(...)})``).

    ``kind``: "file" (a file written whole), "dir" (a folder files are written into) or
    "log" (``hsr scan --out``: a log file or a ROS 2 bag folder, replaced whole).
    ``overwrite``: the dest of the flag that allows replacing an existing output (None: an
    existing file is replaced). ``lock``: held while the command runs (a job cache that
    variants share is not).
    """

    flag: str
    kind: str = "file"
    overwrite: str | None = None
    lock: bool = True


def int_at_least(minimum: int, maximum: int | None = None):
    """An argparse ``type``: an integer in [minimum, maximum] (argparse names the flag)."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < minimum or (maximum is not None and v > maximum):
            bound = f"in [{minimum}, {maximum}]" if maximum is not None else f">= {minimum}"
            raise argparse.ArgumentTypeError(f"must be {bound}, got {text}")
        return v

    parse.__name__ = "integer"
    return parse


def positive_float(text: str) -> float:
    """An argparse ``type``: a finite number > 0 (``inf``, ``nan`` and 0 refused)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return v


seed_type = int_at_least(0, MAX_SEED)


def parse_overrides(items: list[str]) -> dict:
    """``--set KEY=VALUE`` items as a dict of DDQNConfig fields; ValueError naming the item.

    VALUE is JSON (``lr=1e-3``, ``hidden=[256,256]``, ``target_update="polyak"``); a field
    that takes a string also takes the bare word (``target_update=polyak``). Types and ranges
    (``batch_size=1.5``, ``lr=1e400``, ``lr=NaN``) are checked by DDQNConfig itself."""
    from dataclasses import fields

    from hsr.rl import DDQNConfig

    kinds = {f.name: f.type for f in fields(DDQNConfig)}
    kinds["train_every"] = "int"  # DDQNConfig's legacy alias of replay_ratio (an InitVar)
    out = {}
    for item in items:
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or not key:
            raise ValueError(f"--set {item!r}: expected KEY=VALUE")
        if key not in kinds:
            raise ValueError(f"--set {item!r}: unknown field {key!r} (DDQNConfig fields: {', '.join(kinds)})")
        try:
            out[key] = json.loads(value)
        except ValueError:
            if kinds[key] not in (str, "str"):
                raise ValueError(f"--set {item!r}: {value!r} is not a JSON value") from None
            out[key] = value
    return out


def reward_item(text: str) -> tuple[str, float]:
    """``--reward KEY=VALUE``: one RewardConfig field (docs/sim.md), checked when parsed."""
    from hsr.sim import RewardConfig

    key, eq, value = text.partition("=")
    key = key.strip()
    if not eq or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        v = float(value)
        RewardConfig.from_dict({key: v})  # the field exists; its own checks (finite, distance_base > 0)
    except (TypeError, ValueError) as e:
        raise argparse.ArgumentTypeError(f"{text!r}: {e}") from None
    return key, v


def reward_overrides(args: argparse.Namespace) -> dict:
    """The --reward items as a dict of RewardConfig fields (the last of a repeated key wins)."""
    return dict(getattr(args, "reward", None) or [])


def _add_reward_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--reward",
        type=reward_item,
        action="append",
        metavar="KEY=VALUE",
        help="override a field of the ROBOTIS reward (hsr.sim.RewardConfig, docs/sim.md), e.g. "
        "distance_base=1 (no distance factor)",
    )


def _add_select_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--select-every",
        type=int_at_least(1),
        default=None,
        metavar="STEPS",
        help="keep each training's best greedy policy, evaluated every STEPS steps and at the end on "
        "the selection seed (hsr.rl.SelectConfig; default: the last policy, as the paper)",
    )


def _env_factory(args: argparse.Namespace):
    from hsr.sim import NavEnv, RewardConfig, World

    reward = RewardConfig.from_dict(reward_overrides(args))

    def make():
        return NavEnv(
            sensor=args.sensor,
            world=World.load(args.world),
            camera_model=getattr(args, "camera_model", "ideal"),
            too_close=not getattr(args, "no_too_close", False),
            reward=reward,
            **args.setup._asdict(),
        )

    return make


def world_arg(value: str) -> str:
    """--world NAME|PATH: a built-in world, or a world file checked when the flag is parsed
    (a bad file is reported with the field it names, exit code 2)."""
    if value in WORLDS:
        return value
    from hsr.sim.world import World

    try:
        World.load(value)
    except (TypeError, ValueError, FileNotFoundError) as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return value


WORLD_HELP = f"arena: one of {', '.join(WORLDS)}, or a .json/.yaml world file (docs/sim.md)"


def _add_rrd_args(p: argparse.ArgumentParser, default: Path | None = None) -> None:
    p.add_argument(
        "--rrd",
        type=Path,
        default=default,
        metavar="PATH",
        help="record every stage to this Rerun file (open it with: rerun PATH)"
        + (f"; default {default}" if default else ""),
    )
    p.add_argument("--rrd-every", type=int_at_least(1), default=1, metavar="K", help="record one step in K")
    p.add_argument(
        "--rrd-stages",
        default=None,
        metavar="LIST",
        help="comma-separated entity families to record (default all: world,sensors,stages,sync,rl,eval)",
    )


def _recorder(args: argparse.Namespace, command: str):
    """The Recorder of --rrd, or None; ValueError (bad --rrd-* value) is reported by the caller."""
    if args.rrd is None:
        return None
    from hsr.viz import Recorder, parse_stages

    stages = parse_stages(args.rrd_stages)
    return Recorder(args.rrd, every=args.rrd_every, stages=stages, application_id=f"hsr {command}")


#: "bin" for --aperture: the nearest return of the whole bin (the paper's beams)
WHOLE_BIN = "bin"


def _aperture_deg(text: str) -> float | str:
    if text.strip().lower() == WHOLE_BIN:
        return WHOLE_BIN
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a number of degrees or {WHOLE_BIN!r}, got {text!r}") from None
    if not (math.isfinite(v) and 0 < v <= 180):
        raise argparse.ArgumentTypeError(f"degrees in (0, 180], got {text!r}")
    return v


def add_setup_args(p: argparse.ArgumentParser, preset: str = DEFAULT_SETUP) -> None:
    """The camera setup (hsr.names.Setup): ``--preset NAME`` and the four choices it names,
    each of which overrides the preset. ``preset``: this command's default preset. The
    parsed arguments become ``args.setup`` (:func:`resolve_setup`, run by :class:`Parser`)."""
    p.set_defaults(default_preset=preset)
    p.add_argument(
        "--preset",
        choices=SETUPS,
        default=None,
        help=f"cameras: a named setup (hsr.names.SETUPS; default {preset}): paper = the paper's "
        "reading (Table 1, whole-bin beams, Algorithms 1-3); v1 = hsr's default before the ablation; "
        "recommended = docs/results/ablation's pick (aligned, reproject, 1 deg, --mark-unseen)",
    )
    p.add_argument("--layout", choices=LAYOUTS, default=None, help="cameras: slot layout (default: the preset's)")
    p.add_argument(
        "--estimator",
        choices=ESTIMATORS,
        default=None,
        help="cameras: how unseen slots are estimated (default: the preset's)",
    )
    p.add_argument(
        "--aperture",
        type=_aperture_deg,
        default=None,
        metavar="DEG|bin",
        help="cameras: ray-like beams, the nearest return within +-DEG of each beam's centre; "
        f"{WHOLE_BIN} = the nearest of the whole bin (the paper's) (default: the preset's)",
    )
    p.add_argument(
        "--mark-unseen",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="cameras: a beam mostly outside the camera's view is unknown (estimated), not a "
        "measured range_max (default: the preset's)",
    )


def resolve_setup(args: argparse.Namespace) -> None:
    """``args.setup``: the preset's Setup with every flag the user gave put over it
    (--aperture in degrees becomes radians; ``bin`` becomes None, the whole bin)."""
    given = {k: getattr(args, k) for k in ("layout", "estimator", "mark_unseen") if getattr(args, k) is not None}
    if args.aperture is not None:
        given["aperture"] = None if args.aperture == WHOLE_BIN else math.radians(args.aperture)
    args.setup = SETUPS[args.preset or args.default_preset]._replace(**given)


def _add_env_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sensor", choices=SENSORS, default="laser", help="sensor the robot carries")
    add_setup_args(p)
    p.add_argument("--world", type=world_arg, default="stage", metavar="NAME|PATH", help=WORLD_HELP)
    from hsr.sim.sensors import CAMERA_MODELS

    p.add_argument(
        "--camera-model",
        choices=CAMERA_MODELS,
        default="ideal",
        help="cameras: ideal (the training camera) or realsense (D435 noise, holes, drops, Min-Z)",
    )
    p.add_argument(
        "--no-too-close",
        action="store_true",
        help="cameras: read pixels nearer than Min-Z as no return (range_max), not range_min",
    )
    _add_reward_arg(p)


def _train_config(args: argparse.Namespace) -> None:
    """``args.config``: the DDQNConfig that --recipe/--set/--seed/--envs ask for (None: the
    defaults), checked before any output path is touched (ValueError naming the flag)."""
    from hsr.rl import DDQNConfig
    from hsr.rl.config import RECIPES

    if args.recipe is not None and args.recipe not in RECIPES:
        raise ValueError(f"--recipe must be one of {', '.join(RECIPES)}, got {args.recipe!r}")
    overrides = dict(RECIPES[args.recipe]) if args.recipe else {}
    overrides.update(parse_overrides(args.set or []))
    if args.envs is not None:
        overrides["n_envs"] = args.envs
    config = None
    try:
        if overrides or args.seed is not None:
            config = DDQNConfig.from_dict(
                {**DDQNConfig().to_dict(), **overrides, **({"seed": args.seed} if args.seed is not None else {})}
            )
    except (TypeError, ValueError) as e:
        raise ValueError(f"bad --recipe/--set/--seed/--envs: {e}") from e
    if args.rrd is not None and config is not None and config.n_envs > 1:
        raise ValueError("--rrd records one environment: use it with --envs 1")
    args.config = config


def cmd_train(args: argparse.Namespace) -> int:
    from hsr.rl import SelectConfig, train

    config = args.config
    meta = {"sensor": args.sensor, **args.setup._asdict(), "world": args.world}
    if reward_overrides(args):
        meta["reward"] = reward_overrides(args)
    try:
        rec = _recorder(args, "train")
    except (TypeError, ValueError) as e:
        print(f"hsr train: bad --rrd option: {e}", file=sys.stderr)
        return EXIT_USAGE
    make_env = _env_factory(args)
    try:
        result = train(
            (lambda: rec.wrap(make_env())) if rec else make_env,
            args.steps,
            args.out,
            config=config,
            checkpoint_every=args.checkpoint_every,
            resume=args.resume,
            progress=not args.quiet,
            meta=meta,
            on_step=rec.on_train_step if rec else None,
            overwrite=args.force,
            select=SelectConfig(every=args.select_every) if args.select_every else None,
        )
    except (ValueError, FileExistsError) as e:
        print(f"hsr train: {e}", file=sys.stderr)
        return EXIT_USAGE
    finally:
        if rec:
            rec.close()
    print(
        f"trained {result.steps} steps, {result.episodes} episodes in {result.wall_s:.0f} s -> "
        f"{result.out_dir / 'policy.pt'} (metrics: {result.out_dir / 'metrics.csv'})"
    )
    if result.selection:
        best = next(r for r in result.selection if r["step"] == result.policy_step)
        print(
            f"selected the policy of step {result.policy_step} ({best['success']:.1%} greedy on the "
            f"selection seed; every evaluation: {result.out_dir / 'selection.csv'})"
        )
    if rec:
        print(f"recording: {args.rrd} (open it with: rerun {args.rrd})")
    return 0


def setup_note(policy: str, sensor: str, setup) -> str | None:
    """A note when a camera policy is run with another camera setup than it was trained
    with (a policy reads its slots as trained: another layout or beam is another input).
    None when they agree, or when the policy or the sensor is the laser."""
    from hsr.names import CAMERAS
    from hsr.rl.policy import load_policy_file, policy_setup

    try:
        trained = policy_setup(load_policy_file(policy)["meta"])
    except (ValueError, FileNotFoundError):
        return None  # the evaluation reports the bad file itself
    if trained is None or sensor not in CAMERAS or trained == setup:
        return None
    named = next((k for k, v in SETUPS.items() if v == trained), None)
    return (
        f"policy {policy} was trained with {_describe(trained)}, this run uses {_describe(setup)}; "
        + (f"--preset {named}" if named else "the flags --layout/--estimator/--aperture/--mark-unseen")
        + " matches its training"
    )


def _describe(s) -> str:
    ap = "whole-bin beams" if s.aperture is None else f"+-{math.degrees(s.aperture):g} deg beams"
    return f"layout {s.layout}, estimator {s.estimator}, {ap}" + (", unseen beams estimated" if s.mark_unseen else "")


def cmd_eval(args: argparse.Namespace) -> int:
    from hsr.rl import evaluate

    try:
        rec = _recorder(args, "eval")
    except (TypeError, ValueError) as e:
        print(f"hsr eval: bad --rrd option: {e}", file=sys.stderr)
        return EXIT_USAGE
    note = setup_note(args.policy, args.sensor, args.setup)
    if note:
        print(f"hsr eval: note: {note}", file=sys.stderr)
    make_env = _env_factory(args)
    try:
        report = evaluate(
            args.policy,
            (lambda: rec.wrap(make_env())) if rec else make_env,
            minutes=args.minutes,
            repeats=args.repeats,
            finetune=args.finetune,
            seed=args.seed or 0,
            on_step=rec.on_eval_step if rec else None,
        )
        if rec:
            rec.log_eval_report(report)
    except (ValueError, FileNotFoundError) as e:
        # evaluate() names its own arguments (minutes=..., repeats=...): say the flag instead.
        msg = str(e)
        for name in ("minutes", "repeats"):
            if msg.startswith(f"{name}="):
                msg = f"--{msg}"
        print(f"hsr eval: {msg}", file=sys.stderr)
        return EXIT_USAGE
    finally:
        if rec:
            rec.close()
    report.update(
        sensor=args.sensor,
        **args.setup._asdict(),
        world=args.world,
        camera_model=args.camera_model,
        too_close=not args.no_too_close,
    )
    for r in report["repeats"]:
        print(
            f"repeat {r['repeat']}: goals {r['goals']:3d}  collisions {r['collisions']:3d}  success {r['success']:.1%}"
        )
    print(
        f"median success: {report['median_success']:.1%} ({args.repeats} x {args.minutes:g} min, "
        f"policy {args.policy} on {args.sensor}{', fine-tuning' if args.finetune else ''})"
    )
    if args.json:
        atomic_write(args.json, lambda tmp: Path(tmp).write_text(json.dumps(report, indent=2)))
    if rec:
        print(f"recording: {args.rrd} (open it with: rerun {args.rrd})")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from hsr.demo import run

    return run(args)


def _camera_pose(text: str) -> tuple[float, ...]:
    """--camera-pose "x y z roll pitch yaw": metres and radians (numbers or pi expressions
    such as -pi/2)."""
    import math
    import re

    out = []
    for tok in text.replace(",", " ").split():
        m = re.fullmatch(r"([+-]?)(?:(\d+(?:\.\d*)?)\*?)?pi(?:/(\d+(?:\.\d*)?))?", tok)
        try:
            v = (
                (-1 if m.group(1) == "-" else 1) * float(m.group(2) or 1) * math.pi / float(m.group(3) or 1)
                if m
                else float(tok)
            )
        except (ValueError, ZeroDivisionError):
            raise argparse.ArgumentTypeError(f"--camera-pose: {tok!r} is not a number") from None
        out.append(v)
    if len(out) != 6 or not all(math.isfinite(v) for v in out):
        raise argparse.ArgumentTypeError(f'--camera-pose must be 6 finite numbers "x y z roll pitch yaw", got {text!r}')
    return tuple(out)


def _goal_xy(text: str) -> tuple[float, float]:
    """--goal X,Y: two finite numbers, metres in the odometry frame."""
    try:
        xy = tuple(float(v) for v in text.replace(",", " ").split())
    except ValueError:
        xy = ()
    if len(xy) != 2 or not all(math.isfinite(v) for v in xy):
        raise argparse.ArgumentTypeError(f"must be two finite numbers X,Y (metres, odometry frame), got {text!r}")
    return xy


def cmd_scan(args: argparse.Namespace) -> int:
    try:
        from hsr.io import BagError, ScanConfig, convert
    except ImportError as e:
        print(f"hsr scan: {e}", file=sys.stderr)
        return EXIT_USAGE
    try:
        config = ScanConfig(
            depth_topics=tuple(args.depth_topic or ()),
            info_topics=tuple(args.info_topic) if args.info_topic else None,
            cloud_topics=tuple(args.cloud_topic or ()),
            odom_topic=args.odom_topic,
            laser_topic=args.laser_topic,
            camera_poses=tuple(args.camera_pose) if args.camera_pose else None,
            base_frame=args.base_frame,
            fov_deg=args.fov,
            **args.setup._asdict(),
            min_height=args.min_height,
            max_height=args.max_height,
            max_interval=args.max_interval,
            too_close=not args.no_too_close,
            min_depth=args.min_depth,
            footprint=not args.no_footprint,
            policy=args.policy,
            goal=args.goal,
            goal_topic=args.goal_topic,
            check_slots=not args.no_slot_check,
        )
        report = convert(args.input, args.out, config, progress=not args.quiet, overwrite=args.overwrite, rrd=args.rrd)
    except (BagError, TypeError, ValueError, FileExistsError, FileNotFoundError, ImportError) as e:
        print(f"hsr scan: {str(e).splitlines()[0] if str(e) else type(e).__name__}", file=sys.stderr)
        return EXIT_USAGE
    print(
        f"{report.scans} scans from {report.frames} frames -> {report.output} ({report.format}; "
        f"/hsr/scan LaserScan, /hsr/scan_source UInt8MultiArray)"
    )
    if args.rrd is not None:
        print(f"recording: {args.rrd} (open it with: rerun {args.rrd})")
    if report.fidelity is not None:
        for group, f in report.fidelity.items():
            if f["n"]:
                print(
                    f"fidelity vs {args.laser_topic}, {group} slots: MAE {f['mae']:.3f} m, "
                    f"median {f['median']:.3f} m ({f['n']} slot readings, {report.compared} scans)"
                )
            else:
                print(f"fidelity vs {args.laser_topic}, {group} slots: none compared")
    a = report.agreement
    if a is not None:
        stops = ", ".join(f"{n} {k}" for k, n in a["stops"].items())
        print(
            f"planner ({args.policy}): {a['actions']} scans acted on -> {config.cmd_topic}"
            + (f" ({stops} stops)" if stops else "")
            + (f", {a['no_goal']} before the first goal" if a["no_goal"] else "")
        )
        if a["compared"]:
            print(
                f"action agreement vs {args.laser_topic}: {100 * a['agreement']:.1f} %, within one action "
                f"{100 * a['within_one']:.1f} % ({a['compared']} scans; {len(a['disagreements'])} disagree "
                f"-> {config.disagreement_topic})"
            )
        elif args.laser_topic:
            print(f"action agreement vs {args.laser_topic}: no scan compared")
    for note in report.notes:
        print(f"note: {note}")
    if args.json:
        atomic_write(args.json, lambda tmp: Path(tmp).write_text(json.dumps(report.to_dict(), indent=2)))
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from hsr.reproduce import Protocol, plan, reproduce
    from hsr.reproduce.study import budget

    kw = args.setup._asdict()
    if args.recipe is not None:
        kw["recipe"] = args.recipe
    if args.sensors:
        kw["sensors"] = tuple(s.strip() for s in args.sensors.split(",") if s.strip())
    if args.seeds is not None:
        kw["seeds"] = tuple(range(args.seeds))
    if args.world not in WORLDS:  # a file: its content goes into the jobs (and their cache keys)
        from hsr.sim.world import World

        kw["world"] = World.load(args.world).to_dict()
    else:
        kw["world"] = args.world
    if args.steps is not None:
        kw["train_steps"] = args.steps
    if args.set:
        try:
            kw["ddqn"] = parse_overrides(args.set)
        except ValueError as e:
            print(f"hsr reproduce: --set: {e}", file=sys.stderr)
            return EXIT_USAGE
    if args.reward:
        kw["reward"] = reward_overrides(args)
    for name in ("repeats", "finetune_minutes", "eval_minutes", "precision_minutes", "eval_seed", "select_every"):
        if getattr(args, name) is not None:
            kw[name] = getattr(args, name)
    if args.ablation:  # the ablation varies the cameras' settings itself; --sensors is its own
        for k in ("layout", "estimator", "sensors"):
            kw.pop(k, None)
        if args.out == Path("docs/results"):
            args.out = Path("docs/results/ablation")
    try:
        protocol = Protocol.quick(**kw) if args.quick else Protocol(**kw)
    except (TypeError, ValueError) as e:
        print(f"hsr reproduce: {e}", file=sys.stderr)
        return EXIT_USAGE
    if args.ablation:
        return _reproduce_ablation(args, protocol)
    if args.plan:
        _print_budget(budget(plan(protocol), args.cache or args.out / "cache"), args)
        return 0
    try:
        results = reproduce(
            args.out, protocol, backend=args.backend, workers=args.workers, cache=args.cache, versus=args.versus
        )
    except (RuntimeError, ValueError, FileNotFoundError) as e:
        print(f"hsr reproduce: {e}", file=sys.stderr)
        return EXIT_USAGE
    print(f"results: {args.out / 'README.md'} (table3.md, figures, results.json)")
    for row in _table3_lines(results):
        print(row)
    return 0


def _reproduce_ablation(args: argparse.Namespace, protocol) -> int:
    """``hsr reproduce --ablation``: the ablation study (hsr.reproduce.ablation) on ``protocol``'s budget."""
    import types

    from hsr.reproduce.ablation import PARTS, Ablation, ablation_plan, reproduce_ablation
    from hsr.reproduce.study import budget

    parts = tuple(x.strip() for x in (args.part or ",".join(PARTS)).split(",") if x.strip())
    kw = {"base": protocol}
    if args.best is not None:
        kw["best"] = args.best
    if args.stages is not None:
        try:
            kw["stages"] = tuple(int(x) for x in args.stages.split(",") if x.strip())
        except ValueError:
            print(f"hsr reproduce: --stages: a comma-separated list of 1 and 2, got {args.stages!r}", file=sys.stderr)
            return EXIT_USAGE
    if args.stage2 is not None:
        kw["stage2"] = tuple(x.strip() for x in args.stage2.split(",") if x.strip())
    if args.sensors:
        kw["sensors"] = tuple(s.strip() for s in args.sensors.split(",") if s.strip())
    try:
        if set(parts) - set(PARTS) or not parts:
            raise ValueError(f"--part: choose from {PARTS}, got {parts}")
        ab = Ablation.quick(**kw) if args.quick else Ablation(**kw)
    except (TypeError, ValueError) as e:
        print(f"hsr reproduce: {e}", file=sys.stderr)
        return EXIT_USAGE
    if args.plan:
        p = ablation_plan(ab)
        _print_budget(budget(types.SimpleNamespace(all=lambda: p.all(parts)), args.cache or args.out / "cache"), args)
        return 0
    try:
        reproduce_ablation(args.out, ab, parts, backend=args.backend, workers=args.workers, cache=args.cache)
    except (RuntimeError, ValueError, FileNotFoundError) as e:
        print(f"hsr reproduce: {e}", file=sys.stderr)
        return EXIT_USAGE
    print(f"results: {args.out / 'README.md'} (fidelity.md, learning.md, figures, results.json)")
    return 0


def _print_budget(b: dict, args: argparse.Namespace) -> None:
    """What ``--plan`` prints: jobs by kind, how many are cached, the CPU time of the rest."""
    cache = args.cache or args.out / "cache"
    workers = args.workers or os.cpu_count() or 1
    kinds = ", ".join(f"{v['jobs']} {k}" for k, v in b["kinds"].items())
    print(f"{b['jobs']} jobs ({kinds}); {b['cached']} cached in {cache}, {b['jobs'] - b['cached']} to run")
    for k, v in b["kinds"].items():
        print(f"  {k:>10}: {v['jobs']:5d} jobs, {v['cached']:5d} cached, ~{v['cpu_s'] / 3600:.2f} h CPU to run")
    print(
        f"estimated CPU time: {b['cpu_s'] / 3600:.2f} h (~{b['cpu_s'] / 3600 / workers:.2f} h wall on "
        f"{workers} worker(s)); rates measured from the cache for {len(b['measured_rates'])} "
        "job classes, the defaults of hsr.reproduce.study.DEFAULT_RATES elsewhere"
    )


def _table3_lines(results: dict) -> list[str]:
    from hsr.reproduce.report import TABLE3_COLUMNS, table3_rows

    head = ["sensor"] + [c.removesuffix("_median") for c in TABLE3_COLUMNS]
    out = ["  ".join(f"{h:>14}" for h in head)]
    for row in table3_rows(results):
        cells = [row["sensor"]] + ["-" if row[c] is None else f"{100 * row[c]:.0f}%" for c in TABLE3_COLUMNS]
        out.append("  ".join(f"{c:>14}" for c in cells))
    return out


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose parsed arguments carry ``args.setup`` wherever the command took
    the camera-setup flags (:func:`add_setup_args`): every caller of ``parse_args`` gets it."""

    def parse_known_args(self, args=None, namespace=None):
        ns, extra = super().parse_known_args(args, namespace)
        if hasattr(ns, "default_preset"):
            resolve_setup(ns)
        return ns, extra


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="hsr", description="heterogeneous sensors, one laser scan")
    sub = parser.add_subparsers(dest="command", required=True)

    t = sub.add_parser("train", help="train a Double DQN policy")
    _add_env_args(t)
    t.add_argument("--steps", type=int_at_least(1), required=True, help="environment steps (0.2 s each)")
    t.add_argument("--out", type=Path, required=True, help="run directory")
    t.add_argument("--seed", type=seed_type, default=None)
    t.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    t.add_argument("--force", action="store_true", help="start over in an OUT that already holds a run")
    t.add_argument(
        "--recipe",
        default=None,
        metavar="NAME",
        help="a named DDQNConfig preset (hsr.rl.config.RECIPES, docs/rl.md); --set overrides it",
    )
    t.add_argument(
        "--envs",
        type=int_at_least(1),
        default=None,
        metavar="N",
        help="environments stepped at once (DDQNConfig.n_envs; default 1)",
    )
    t.add_argument("--checkpoint-every", type=int_at_least(1), default=10_000, help="steps between checkpoints")
    t.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a DDQNConfig field")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_select_arg(t)
    _add_rrd_args(t)
    t.set_defaults(
        func=cmd_train,
        prepare=_train_config,
        outputs={"out": Output("--out", "dir"), "rrd": Output("--rrd")},
        inputs=_world_input,
    )

    e = sub.add_parser("eval", help="the paper's evaluation protocol")
    _add_env_args(e)
    e.add_argument("--policy", required=True, help="a policy file or a shipped policy name")
    e.add_argument("--minutes", type=positive_float, default=5.0, help="simulated minutes per repeat")
    e.add_argument("--repeats", type=int_at_least(1), default=5)
    e.add_argument("--finetune", action="store_true", help="keep learning online")
    e.add_argument("--seed", type=seed_type, default=0)
    e.add_argument("--json", type=Path, default=None, help="write the report here")
    _add_rrd_args(e)
    e.set_defaults(
        func=cmd_eval, outputs={"json": Output("--json"), "rrd": Output("--rrd")}, inputs=_policy_and_world_inputs
    )

    from hsr.demo import add_arguments

    d = sub.add_parser("demo", help="the shipped policies on the laser and a camera, every stage recorded")
    add_arguments(d)
    d.set_defaults(
        func=cmd_demo, outputs={"rrd": Output("--out", overwrite="overwrite")}, inputs=_policy_and_world_inputs
    )
    r = sub.add_parser("reproduce", help="the paper's Tests 1-5, Table 3 and figures, and more")
    r.add_argument(
        "--out",
        type=Path,
        default=Path("docs/results"),
        help="output folder (default docs/results; with --ablation docs/results/ablation)",
    )
    r.add_argument("--quick", action="store_true", help="the whole pipeline on a tiny budget (minutes)")
    add_setup_args(r, "paper")  # Table 3 is the paper's reading
    r.add_argument("--recipe", default=None, help="training recipe (default reproduce-v1)")
    r.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a DDQNConfig field over the recipe (Protocol.ddqn; part of every job's cache key)",
    )
    _add_reward_arg(r)
    r.add_argument("--world", type=world_arg, default="stage", metavar="NAME|PATH", help=WORLD_HELP)
    r.add_argument("--sensors", default=None, metavar="LIST", help="comma-separated subset of the sensors")
    r.add_argument(
        "--seeds", type=int_at_least(1), default=None, metavar="N", help="training seeds per sensor (default 5)"
    )
    r.add_argument("--steps", type=int_at_least(1), default=None, help="training steps per policy")
    _add_select_arg(r)
    r.add_argument("--repeats", type=int_at_least(1), default=None, help="repeats per evaluation (default 5)")
    r.add_argument("--eval-minutes", type=positive_float, default=None, help="minutes per 5-minute-test repeat")
    r.add_argument("--finetune-minutes", type=positive_float, default=None, help="minutes per fine-tuning repeat")
    r.add_argument(
        "--precision-minutes",
        type=positive_float,
        default=None,
        help="minutes of the one long greedy run per policy and cell (default 60)",
    )
    r.add_argument(
        "--eval-seed",
        type=seed_type,
        default=None,
        help="seeds the evaluation episodes (default 0, the reported one); choose a recipe or "
        "setting on another seed, then report it on 0, so nothing is tuned on the evaluation",
    )
    r.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local worker processes, or a Ray cluster (pip install hsr[ray])",
    )
    r.add_argument(
        "--workers", type=int_at_least(1), default=None, help="local worker processes (default: one per CPU)"
    )
    r.add_argument(
        "--cache", type=Path, default=None, help="job cache folder (default OUT/cache); variants can share one"
    )
    r.add_argument("--plan", action="store_true", help="print the jobs and how many are cached, run nothing")
    r.add_argument(
        "--versus",
        type=Path,
        default=None,
        metavar="DIR",
        help="another variant's output folder: paired differences of every shared cell (versus.md)",
    )
    r.add_argument(
        "--ablation",
        action="store_true",
        help="the ablation instead (estimators, layout, aperture, unseen beams; "
        "hsr.reproduce.ablation); --sensors, --seeds, --steps, --repeats set its budget",
    )
    r.add_argument(
        "--part", default=None, metavar="LIST", help="with --ablation: fidelity and/or learning (default both)"
    )
    r.add_argument(
        "--best",
        choices=ESTIMATORS,
        default=None,
        help="with --ablation: the estimator of stage 2 (aligned layout, aperture, unseen; default paper)",
    )
    r.add_argument(
        "--stage2",
        default=None,
        metavar="LIST",
        help="with --ablation: stage 2's variants of --best, comma-separated, each a '+'-joined set of "
        "aligned, aperture, unseen (default aligned,aligned+aperture+unseen)",
    )
    r.add_argument(
        "--stages",
        default=None,
        metavar="LIST",
        help="with --ablation: 1 (the estimators on the paper layout) and/or 2 (the --stage2 "
        "variants of --best); default 1,2",
    )
    r.set_defaults(
        func=cmd_reproduce,
        outputs={"out": Output("--out", "dir"), "cache": Output("--cache", "dir", lock=False)},
        inputs=_world_input,
    )

    s = sub.add_parser("scan", help="a robot log (ROS 1 bag, ROS 2 bag, MCAP) -> the planner's scan (docs/io.md)")
    s.add_argument("input", type=Path, help="a .bag file, a ROS 2 bag folder or a .mcap file")
    s.add_argument(
        "--out", type=Path, required=True, help="output log: .bag = ROS 1, .mcap = MCAP file, else the input's format"
    )
    s.add_argument(
        "--depth-topic",
        action="append",
        metavar="TOPIC",
        help="sensor_msgs/Image (16UC1 mm or 32FC1 m); several: cameras put together by the synchronizer "
        "(the 360 rig, front first; or side by side with --fov)",
    )
    s.add_argument(
        "--info-topic",
        action="append",
        metavar="TOPIC",
        help="CameraInfo per depth topic (default: camera_info next to it)",
    )
    s.add_argument(
        "--cloud-topic",
        action="append",
        metavar="TOPIC",
        help="sensor_msgs/PointCloud2 instead of depth; several: as for --depth-topic",
    )
    s.add_argument("--odom-topic", metavar="TOPIC", help="nav_msgs/Odometry: the motion between frames")
    s.add_argument("--laser-topic", metavar="TOPIC", help="sensor_msgs/LaserScan: report the fidelity against it")
    s.add_argument(
        "--camera-pose",
        action="append",
        type=_camera_pose,
        metavar='"X Y Z ROLL PITCH YAW"',
        help="pose of the camera message's frame in the base frame, m and rad, once per "
        "camera (default: from /tf_static)",
    )
    s.add_argument(
        "--base-frame",
        default=None,
        help="the robot base frame (default: the odometry's child frame, else base_link)",
    )
    s.add_argument(
        "--fov",
        type=float,
        default=None,
        help="camera FOV, degrees (default: from CameraInfo); several cameras: their joint view (default 360)",
    )
    add_setup_args(s)
    s.add_argument("--min-height", type=float, default=0.05, help="lowest base-frame z kept, m (default 0.05)")
    s.add_argument("--max-height", type=float, default=0.25, help="highest base-frame z kept, m (default 0.25)")
    s.add_argument(
        "--no-too-close",
        action="store_true",
        help="read too-close returns (-inf pixels, returns nearer than the too-close depth or than range_min) "
        "as no return (range_max), not range_min",
    )
    s.add_argument(
        "--min-depth",
        type=float,
        default=None,
        metavar="M",
        help="depth: the camera's minimum depth (Min-Z), m: nearer returns are too close (default 0.05, the "
        "simulator camera's; never below the depth at which a return can lie nearer than range_min)",
    )
    s.add_argument(
        "--no-footprint",
        action="store_true",
        help="depth: homogenize each pixel at its centre, as the simulator does (default: its footprint u +- 1/2)",
    )
    s.add_argument(
        "--max-interval",
        type=float,
        default=0.1,
        help="several cameras: widest set the synchronizer forms, s (default 0.1)",
    )
    s.add_argument(
        "--policy",
        default=None,
        help="the planner's action per scan: a shipped policy (laser, camera90), a policy file or an .onnx; "
        "needs --goal or --goal-topic and --odom-topic; with --laser-topic, the action agreement",
    )
    s.add_argument("--goal", type=_goal_xy, default=None, metavar="X,Y", help="the goal in the odometry frame, m")
    s.add_argument(
        "--goal-topic",
        default=None,
        metavar="TOPIC",
        help="geometry_msgs/PoseStamped goals in the odometry frame (each scan: the newest at or before it)",
    )
    s.add_argument(
        "--no-slot-check",
        action="store_true",
        help="run --policy on a scan whose slots lie elsewhere than the policy reads them (the paper's "
        "reading of a laser policy through a camera); noted",
    )
    s.add_argument(
        "--overwrite", action="store_true", help="replace OUTPUT if it exists (a log: never a folder of other files)"
    )
    s.add_argument("--json", type=Path, default=None, help="write the report (counts, fidelity) here")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument(
        "--rrd",
        type=Path,
        default=None,
        metavar="PATH",
        help="also record the run to this Rerun file: frames, scan, source codes, laser (docs/io.md)",
    )
    s.set_defaults(
        func=cmd_scan,
        outputs={
            "out": Output("--out", "log", overwrite="overwrite"),
            "json": Output("--json"),
            "rrd": Output("--rrd"),
        },
        inputs=_scan_inputs,
    )
    from hsr.export import add_parser as add_export_parser

    add_export_parser(sub)  # hsr export (hsr/export.py): a policy's network as ONNX / TorchScript
    from hsr.io.simbag import add_parser as add_sim_bag_parser

    add_sim_bag_parser(sub)  # hsr sim-bag (hsr/io/simbag.py): a simulated run written as a robot log
    return parser


def _world_input(args: argparse.Namespace) -> dict:
    """A --world file (a built-in world's name is no file) as an input of the command."""
    return {} if args.world in WORLDS else {"--world": args.world}


def _policy_and_world_inputs(args: argparse.Namespace) -> dict:
    """--policy's file (a shipped policy's too) and a --world file, as inputs."""
    from hsr.rl.policy import resolve_policy

    inputs = _world_input(args)
    if args.policy is not None:
        try:
            inputs["--policy"] = resolve_policy(args.policy)
        except FileNotFoundError:
            pass  # the command reports it
    return inputs


def _scan_inputs(args: argparse.Namespace) -> dict:
    """hsr scan's input log and its --policy file (a shipped policy's too), as inputs."""
    inputs = {"the input": args.input}
    if args.policy is not None and Path(args.policy).is_file():
        inputs["--policy"] = Path(args.policy)
    elif args.policy is not None:
        try:
            from hsr.rl.policy import resolve_policy

            inputs["--policy"] = resolve_policy(args.policy)
        except (FileNotFoundError, ImportError):
            pass  # the command reports it
    return inputs


def _outputs(args: argparse.Namespace) -> dict[str, tuple[Output, Path]]:
    """The command's output paths that were given: {dest: (spec, path)}; none for
    ``hsr reproduce --plan``, which writes nothing."""
    if getattr(args, "plan", False):
        return {}
    out = {}
    for dest, spec in getattr(args, "outputs", {}).items():
        path = getattr(args, dest, None)
        if path is not None:
            out[dest] = (spec, Path(path))
    return out


def check_outputs(args: argparse.Namespace) -> None:
    """Every output path of the command, checked before the work starts (ValueError naming
    the flag; FileExistsError for an existing output its --overwrite was not given for): each
    can be written, and none is an input, holds one or lies inside one, nor is another output
    (:func:`hsr._io.check_apart`). Creates nothing."""
    outputs = _outputs(args)
    inputs = getattr(args, "inputs", None)
    check_apart(
        inputs(args) if inputs is not None else {},
        {spec.flag: path for spec, path in outputs.values()},
        folders=tuple(spec.flag for spec, _ in outputs.values() if spec.kind == "dir"),
    )
    for spec, path in outputs.values():
        if spec.overwrite is not None and os.path.lexists(path) and not getattr(args, spec.overwrite):
            raise FileExistsError(f"{path} exists; choose another {spec.flag} or pass --overwrite")
        if spec.kind == "dir":
            check_output_dir(path, spec.flag)
        elif spec.kind == "log":
            from hsr.io.write import check_replaceable

            check_replaceable(path, True, what=spec.flag)  # not a folder of the user's
            check_output_path(path, spec.flag)
        else:
            check_output_file(path, spec.flag)


def _flag_of(args: argparse.Namespace, filename: object) -> tuple[str, str] | None:
    """(flag, path) of the output whose path is ``filename``, a folder above it, or one of its
    hidden temporaries (the message names the output, not the temporary)."""
    if not filename:
        return None
    target = os.path.abspath(os.fsdecode(filename))
    for spec, path in _outputs(args).values():
        p = os.path.abspath(path)
        if target == p or target.startswith(p.rstrip(os.sep) + os.sep):
            return spec.flag, os.fsdecode(filename)
        # a temporary beside the output, or a file inside such a temporary folder
        rest = os.path.relpath(target, os.path.dirname(p))
        if not rest.startswith(os.pardir) and is_temporary_of(rest.split(os.sep)[0], os.path.basename(p)):
            return spec.flag, str(path)
    return None


class Stopped(BaseException):
    """SIGTERM or SIGHUP arrived: raised in the main thread, as SIGINT raises
    KeyboardInterrupt, so every ``with``/``finally`` removes what it had half written."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


@contextlib.contextmanager
def _stop_on_signals():
    """SIGTERM and SIGHUP raise :class:`Stopped` in the ``with`` block (the main thread only:
    elsewhere Python cannot set handlers); once one has, further ones are ignored so the
    clean-up finishes (SIGKILL still ends the process). The old handlers are put back."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    names = [s for s in STOP_SIGNALS if s != signal.SIGINT]

    def stop(signum, frame):
        for s in names:
            signal.signal(s, signal.SIG_IGN)
        raise Stopped(signum)

    old = {s: signal.signal(s, stop) for s in names}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    prog = f"hsr {args.command}"
    try:
        # A command's argument checks that need more than argparse (prepare), then its output
        # paths: both before any work, and nothing is created when the arguments are bad.
        prepare = getattr(args, "prepare", None)
        if prepare is not None:
            prepare(args)
        check_outputs(args)
    except (ValueError, FileExistsError) as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return EXIT_USAGE
    with contextlib.ExitStack() as held:
        try:
            with _stop_on_signals():
                # Each output locked from the start (a second writer fails now, not at its
                # end); released, with folders made only for the lock, when the command ends.
                for spec, path in _outputs(args).values():
                    if spec.lock:
                        held.enter_context(output_lock(path, spec.flag, folder=spec.kind == "dir"))
                return args.func(args)
        except OutputInUse as e:
            print(f"{prog}: {e}", file=sys.stderr)
            return EXIT_USAGE
        except OSError as e:  # what the checks could not foresee (a full disk, a file removed)
            found = _flag_of(args, e.filename)
            where = f"{found[0]} {found[1]}" if found else (e.filename or "")
            print(f"{prog}: {where + ': ' if where else ''}{e.strerror or e}", file=sys.stderr)
            return EXIT_USAGE
        except KeyboardInterrupt:
            print(f"{prog}: interrupted", file=sys.stderr)
            return EXIT_SIGNAL_BASE + signal.SIGINT
        except Stopped as e:
            print(f"{prog}: stopped by {signal.Signals(e.signum).name}", file=sys.stderr)
            return EXIT_SIGNAL_BASE + e.signum
        except ValueError as e:
            # A ValueError escaping a command is a bad input the command did not catch itself
            # (each catches its own and names the flag): one line, not a traceback.
            print(f"{prog}: {e}", file=sys.stderr)
            return EXIT_USAGE


if __name__ == "__main__":
    raise SystemExit(main())
