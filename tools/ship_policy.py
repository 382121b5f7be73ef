"""Ship a policy a study trained: copy ``<cache>/<train job>/policy.pt`` into the package's
policies (``python/hsr/policies/<name>.pt``) with the job's whole camera setup and its source
in the meta, so that the shipped file says what it was trained on and where it came from.

    python tools/ship_policy.py docs/results/cache train-0a3242a5745a6a7d camera90 --force

The weights are copied unchanged (the result is a valid policy file, checksummed, read back
and compared before this script reports success). Nothing is overwritten without ``--force``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch
from hsr.reproduce.jobs import _setup
from hsr.rl.agent import DDQNAgent
from hsr.rl.config import DDQNConfig
from hsr.rl.policy import load_policy_file, save_policy

#: the package's policies in this checkout (not those of the installed copy)
POLICIES = Path(__file__).resolve().parents[1] / "python" / "hsr" / "policies"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cache", type=Path, help="the study's job cache (docs/results/cache)")
    ap.add_argument("job", help="the train job's key (train-...)")
    ap.add_argument("name", help="the shipped policy's name (its sensor, e.g. camera90)")
    ap.add_argument("--out-dir", type=Path, default=POLICIES, help="default: this checkout's python/hsr/policies")
    ap.add_argument("--force", action="store_true", help="replace an existing policy of that name")
    a = ap.parse_args(argv)
    record = a.cache / f"{a.job}.json"
    try:
        job = json.loads(record.read_text())
    except (OSError, ValueError) as e:
        print(f"ship_policy: {record}: not a readable job result ({e})", file=sys.stderr)
        return 2
    if job.get("kind") != "train" or job.get("key") != a.job:
        print(f"ship_policy: {record} is not the result of train job {a.job}", file=sys.stderr)
        return 2
    out = a.out_dir / f"{a.name}.pt"
    if out.exists() and not a.force:
        print(f"ship_policy: {out} exists (--force to replace it)", file=sys.stderr)
        return 2
    p = job["params"]
    if p["sensor"] != a.name:
        print(f"ship_policy: job {a.job} trained on {p['sensor']}, not {a.name}", file=sys.stderr)
        return 2
    blob = load_policy_file(a.cache / job["policy"])
    agent = DDQNAgent(int(blob["obs_dim"]), int(blob["n_actions"]), DDQNConfig.from_dict(blob["config"]))
    agent.online.load_state_dict(blob["weights"])
    meta = {**blob["meta"], **_setup(p), "source": f"{a.cache.as_posix()}/{a.job}"}
    save_policy(out, agent, blob["observation_layout"], meta)
    back = load_policy_file(out)
    same = all(torch.equal(back["weights"][k], blob["weights"][k]) for k in blob["weights"])
    if not same or back["meta"] != meta:
        print(f"ship_policy: {out} does not read back as written", file=sys.stderr)
        return 1
    print(f"{out}: {a.name} policy from {a.job} ({meta})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
