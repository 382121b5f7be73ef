"""Re-save policy files in the current format (checksummed, version 2) with the same weights.

    .venv/bin/python tools/resave_policies.py python/hsr/policies/*.pt docs/results/cache/*/policy.pt

Each file is read with every check (an older version too), written back atomically, read
again, and its weights compared bit for bit with the original; a file already in the current
format is left alone. Prints one line per file; stops with a message naming the file when
one does not read back the same.
"""

from __future__ import annotations

import argparse


def resave(path: str) -> str:
    """Re-saves one policy file in the current format; returns the line to print."""
    import torch
    from hsr.rl.policy import POLICY_FORMAT, POLICY_VERSION, load_policy_file, save_versioned

    head = torch.load(path, map_location="cpu", weights_only=True)
    if isinstance(head, dict) and head.get("version") == POLICY_VERSION:
        load_policy_file(path)  # verifies the checksum
        return f"{path}: already version {POLICY_VERSION}, checksum ok"
    old = load_policy_file(path)
    contents = {k: old[k] for k in ("config", "obs_dim", "n_actions", "observation_layout", "meta", "weights")}
    save_versioned(path, POLICY_FORMAT, POLICY_VERSION, contents, "policy", finite=("weights",))
    new = load_policy_file(path)
    if set(new["weights"]) != set(old["weights"]) or not all(
        torch.equal(new["weights"][k], old["weights"][k]) for k in old["weights"]
    ):
        raise SystemExit(f"{path}: weights differ after re-saving")
    if {k: new[k] for k in contents if k != "weights"} != {k: old[k] for k in contents if k != "weights"}:
        raise SystemExit(f"{path}: metadata differs after re-saving")
    return f"{path}: version {head.get('version')} -> {POLICY_VERSION}, weights bit-identical"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", nargs="+", metavar="POLICY", help="policy files (.pt), re-saved in place")
    for p in ap.parse_args(argv).paths:
        print(resave(p))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
