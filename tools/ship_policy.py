"""Ship a policy a study trained: copy ``<cache>/<train job>/policy.pt`` into the package's
policies (``python/hsr/policies/<name>.pt``) with the job's whole camera setup and its source
in the meta, so that the shipped file says what it was trained on and where it came from.

    python tools/ship_policy.py docs/results/cache train-0a3242a5745a6a7d camera90 --force

The weights are copied unchanged (the result is a valid policy file, checksummed, read back
and compared before this script reports success). Nothing is overwritten without ``--force``.
Prints the written file and its meta; exit status 2 when the job or the name does not fit.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

#: the package's policies in this checkout (not those of the installed copy)
POLICIES = Path(__file__).resolve().parents[1] / "python" / "hsr" / "policies"


class Refused(Exception):
    """Why the policy cannot be shipped, as printed."""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cache", type=Path, help="the study's job cache (docs/results/cache)")
    ap.add_argument("job", help="the train job's key (train-...)")
    ap.add_argument("name", help="the shipped policy's name (its sensor, e.g. camera90)")
    ap.add_argument("--out-dir", type=Path, default=POLICIES, help="default: this checkout's python/hsr/policies")
    ap.add_argument("--force", action="store_true", help="replace an existing policy of that name")
    return ap.parse_args(argv)


def train_job(a: argparse.Namespace) -> dict:
    """The train job's result record, checked against the command line (Refused if not)."""
    record = a.cache / f"{a.job}.json"
    try:
        job = json.loads(record.read_text())
    except (OSError, ValueError) as e:
        raise Refused(f"{record}: not a readable job result ({e})") from None
    if job.get("kind") != "train" or job.get("key") != a.job:
        raise Refused(f"{record} is not the result of train job {a.job}")
    out = a.out_dir / f"{a.name}.pt"
    if out.exists() and not a.force:
        raise Refused(f"{out} exists (--force to replace it)")
    if job["params"]["sensor"] != a.name:
        raise Refused(f"job {a.job} trained on {job['params']['sensor']}, not {a.name}")
    return job


def ship(a: argparse.Namespace, job: dict, out: Path) -> dict | None:
    """Writes the job's policy to ``out`` with the setup and source in its meta, and reads it
    back; returns the meta, or None when the file does not read back as written."""
    import torch
    from hsr.reproduce.jobs import _setup
    from hsr.rl.agent import DDQNAgent
    from hsr.rl.config import DDQNConfig
    from hsr.rl.policy import load_policy_file, save_policy

    blob = load_policy_file(a.cache / job["policy"])
    agent = DDQNAgent(int(blob["obs_dim"]), int(blob["n_actions"]), DDQNConfig.from_dict(blob["config"]))
    agent.online.load_state_dict(blob["weights"])
    meta = {**blob["meta"], **_setup(job["params"]), "source": f"{a.cache.as_posix()}/{a.job}"}
    save_policy(out, agent, blob["observation_layout"], meta)
    back = load_policy_file(out)
    same = all(torch.equal(back["weights"][k], blob["weights"][k]) for k in blob["weights"])
    return meta if same and back["meta"] == meta else None


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    try:
        job = train_job(a)
    except Refused as e:
        print(f"ship_policy: {e}", file=sys.stderr)
        return 2
    out = a.out_dir / f"{a.name}.pt"
    meta = ship(a, job, out)
    if meta is None:
        print(f"ship_policy: {out} does not read back as written", file=sys.stderr)
        return 1
    print(f"{out}: {a.name} policy from {a.job} ({meta})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
