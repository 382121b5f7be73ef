"""Action agreement on sim-made logs: a laser policy through cameras, by ``hsr scan --policy``.

    nice python tools/action_agreement.py --out docs/results/action_agreement
        [--sensors camera90,camera180,camera360] [--seeds 0,1,2,3,4,5] [--steps 320]
        [--camera-model realsense] [--encoding 32FC1] [--policy laser]

For each sensor and seed, ``hsr.io.write_sim_bag`` writes a log of one episode (up to
``--steps`` control steps; a collision ends it) driven by the policy on the laser, as it was
trained: with one seed the trajectory, the goals and the laser are the same for every camera.
Each log is then converted with ``hsr.io.convert`` under the simulator's chain
(``SimBag.scan_config``) in two camera setups, the paper's (``--preset paper``: its slots lie
elsewhere than the laser policy reads them, so the slot check is off) and the default
(``hsr.names.DEFAULT``), with the policy and the log's goal topic and laser: the agreement of
the policy's action on the camera's scan with its action on the laser's at the same stamp.

Writes ``action_agreement.md`` (the tables) and ``action_agreement.json`` (every log's
figures, the command, the targets) into ``--out``; the logs go to a temporary folder.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import tempfile
import time
from pathlib import Path

#: the issue's targets for the default setup: agreement on camera180 and camera90
TARGETS = {"camera180": 0.90, "camera90": 0.80}
SETUP_NAMES = ("paper", "recommended")


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="folder for action_agreement.md and .json")
    ap.add_argument("--sensors", default="camera90,camera180,camera360", help="comma-separated cameras")
    ap.add_argument("--seeds", default="0,1,2,3,4,5", help="comma-separated episode seeds (one log each)")
    ap.add_argument(
        "--steps", type=int, default=320, help="control steps per log (default 320: 300 frames and more, 2 %% dropped)"
    )
    ap.add_argument("--camera-model", default="realsense", help="the sim-made logs' camera (default realsense)")
    ap.add_argument("--encoding", default="32FC1", help="depth encoding: 32FC1 keeps the too-close state")
    ap.add_argument("--policy", default="laser", help="the policy (drives on the laser; acts on both scans)")
    return ap.parse_args(argv)


def run_one(tmp: Path, sensor: str, seed: int, a: argparse.Namespace) -> dict:
    from hsr.io import convert, write_sim_bag
    from hsr.names import SETUPS

    t0 = time.process_time()
    bag = write_sim_bag(
        tmp / f"{sensor}-{seed}",
        sensor=sensor,
        steps=a.steps,
        seed=seed,
        policy=a.policy,
        camera_model=a.camera_model,
        encoding=a.encoding,
    )
    out = {"sensor": sensor, "seed": seed, "steps": bag.steps, "ended": bag.ended, "images": bag.images}
    out["frames"] = bag.images // len(bag.depth_topics)  # camera frames (each pinhole's images)
    out["sim_cpu_s"] = time.process_time() - t0
    for name in SETUP_NAMES:
        t0 = time.process_time()
        cfg = bag.scan_config(policy=a.policy, goal_topic="/goal", check_slots=False, **SETUPS[name]._asdict())
        r = convert(bag.path, tmp / f"{sensor}-{seed}-{name}", cfg)
        ag = r.agreement
        out[name] = {
            "scans": r.scans,
            "compared": ag["compared"],
            "agreement": ag["agreement"],
            "within_one": ag["within_one"],
            "confusion": ag["confusion"],
            "fidelity": r.fidelity,
            "notes": r.notes,
            "scan_cpu_s": time.process_time() - t0,
        }
    return out


def pooled(runs: list[dict], setup: str) -> dict:
    import numpy as np

    if not runs:
        return {"compared": 0, "agreement": None, "within_one": None, "confusion": None}
    m = np.sum([r[setup]["confusion"] for r in runs], axis=0)
    n = int(m.sum())
    i, j = np.indices(m.shape)
    return {
        "compared": n,
        "agreement": float(np.trace(m) / n) if n else None,
        "within_one": float(m[np.abs(i - j) <= 1].sum() / n) if n else None,
        "confusion": m.tolist(),
    }


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.1f} %"


def table(results: dict) -> str:
    sensors, runs = results["sensors"], results["runs"]
    full = ", ".join(str(r["seed"]) for r in runs if r["sensor"] == sensors[0] and r["steps"] == results["steps"])
    lines = [
        "| sensor | setup | scans compared | agreement | within one action | logs of all the steps "
        f"(seeds {full}): agreement, within one | per seed (agreement) | target |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in sensors:
        mine = [r for r in runs if r["sensor"] == s]
        for setup in SETUP_NAMES:
            p, f = results["pooled"][s][setup], results["pooled_full"][s][setup]
            seeds = ", ".join(f"{r['seed']}: {_pct(r[setup]['agreement'])}" for r in mine)
            target = ""
            if setup == "recommended" and s in TARGETS:
                met = p["agreement"] is not None and p["agreement"] >= TARGETS[s]
                target = f">= {100 * TARGETS[s]:.0f} %: {'met' if met else 'not met'}"
            label = "default (recommended)" if setup == "recommended" else setup
            lines.append(
                f"| {s} | {label} | {p['compared']} | {_pct(p['agreement'])} | {_pct(p['within_one'])} | "
                f"{_pct(f['agreement'])}, {_pct(f['within_one'])} ({f['compared']}) | {seeds} | {target} |"
            )
    return "\n".join(lines)


def main(argv=None) -> None:
    a = parse_args(argv)
    sensors = [s.strip() for s in a.sensors.split(",") if s.strip()]
    seeds = [int(s) for s in a.seeds.split(",") if s.strip()]
    start, cpu0 = time.time(), time.process_time()
    runs = []
    with tempfile.TemporaryDirectory() as d:
        for sensor in sensors:
            for seed in seeds:
                r = run_one(Path(d), sensor, seed, a)
                print(
                    f"{sensor} seed {seed}: {r['steps']} steps ({r['ended']}); "
                    + "; ".join(f"{n} {_pct(r[n]['agreement'])}" for n in SETUP_NAMES),
                    flush=True,
                )
                runs.append(r)
    results = {
        "command": "nice python tools/action_agreement.py " + shlex.join(sys.argv[1:] if argv is None else argv),
        "policy": a.policy,
        "camera_model": a.camera_model,
        "encoding": a.encoding,
        "steps": a.steps,
        "seeds": seeds,
        "sensors": sensors,
        "targets": TARGETS,
        "runs": runs,
        "pooled": {s: {n: pooled([r for r in runs if r["sensor"] == s], n) for n in SETUP_NAMES} for s in sensors},
        # the logs that ran all the steps (no collision)
        "pooled_full": {
            s: {n: pooled([r for r in runs if r["sensor"] == s and r["steps"] == a.steps], n) for n in SETUP_NAMES}
            for s in sensors
        },
        "wall_s": time.time() - start,
        "cpu_s": time.process_time() - cpu0,
    }
    from hsr._io import atomic_write

    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write(a.out / "action_agreement.json", lambda tmp: Path(tmp).write_text(json.dumps(results, indent=2)))
    frames = ", ".join(
        f"seed {r['seed']}: {r['steps']} steps ({r['ended']}), {r['frames']} frames"
        for r in runs
        if r["sensor"] == sensors[0]
    )
    md = [
        "# Action agreement: the shipped laser policy through cameras, on sim-made logs",
        "",
        f"    {results['command']}",
        "",
        f"Policy `{a.policy}` (driving on the laser, and acting on both scans); camera model `{a.camera_model}`, "
        f"depth `{a.encoding}`; stage world; logs ({sensors[0]}) of {frames} (the same trajectory for every "
        "camera; dropped frames are not in a log). "
        "Target: the default setup's pooled agreement over all the logs. "
        "Agreement: the share of scans where the policy's action on the camera's scan equals its action "
        "on the laser's at the same stamp; within one: the two action indices differ by at most one. "
        f"{results['cpu_s']:.0f} s of CPU in all.",
        "",
        table(results),
        "",
    ]
    atomic_write(a.out / "action_agreement.md", lambda tmp: Path(tmp).write_text("\n".join(md)))
    print(table(results))


if __name__ == "__main__":
    main()
