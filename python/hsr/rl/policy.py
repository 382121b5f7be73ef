"""Policy files: the online network's weights with what is needed to use them safely.

A policy file holds the format and version, the DDQN config, the observation layout and size,
the number of actions, the sensor (and layout/estimator) it was trained on, and the weights.
Loading it into an environment with another observation layout fails with a clear message.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from hsr._io import atomic_write
from hsr.rl.agent import DDQNAgent
from hsr.rl.config import DDQNConfig

POLICY_FORMAT = "hsr-policy"
POLICY_VERSION = 1
SHIPPED_DIR = Path(__file__).resolve().parent.parent / "policies"


def shipped_policies() -> dict[str, Path]:
    """The policies shipped in the package, by name (``laser``, ``camera90``, ...)."""
    if not SHIPPED_DIR.is_dir():
        return {}
    return {p.stem: p for p in sorted(SHIPPED_DIR.glob("*.pt"))}


def resolve_policy(policy: str | os.PathLike) -> Path:
    """A path, or the name of a shipped policy."""
    p = Path(policy)
    if p.is_file():
        return p
    shipped = shipped_policies()
    if str(policy) in shipped:
        return shipped[str(policy)]
    names = ", ".join(shipped) or "none"
    raise FileNotFoundError(f"policy {str(policy)!r} is neither a file nor a shipped policy ({names})")


def save_policy(path: str | os.PathLike, agent: DDQNAgent, observation_layout: str, meta: dict) -> Path:
    blob = {
        "format": POLICY_FORMAT,
        "version": POLICY_VERSION,
        "config": agent.config.to_dict(),
        "obs_dim": agent.obs_dim,
        "n_actions": agent.n_actions,
        "observation_layout": observation_layout,
        "meta": dict(meta),
        "weights": agent.online.state_dict(),
    }
    return atomic_write(path, lambda tmp: torch.save(blob, tmp))


def load_versioned(path, fmt: str, version: int, what: str, weights_only: bool = True) -> dict:
    """A dict saved by torch.save carrying ``format`` and ``version``; ValueError naming the
    file when it is unreadable, of another format, or of another version."""
    try:
        blob = torch.load(path, map_location="cpu", weights_only=weights_only)
    except Exception as e:  # noqa: BLE001 - any unpickling failure means a bad file
        raise ValueError(f"{path} is not a readable hsr {what} file (corrupt or unreadable): {e}") from None
    if not isinstance(blob, dict) or blob.get("format") != fmt:
        raise ValueError(f"{path} is not an hsr {what} file")
    if blob.get("version") != version:
        raise ValueError(f"{path}: {what} format version {blob.get('version')}, this hsr reads {version}")
    return blob


def load_policy_file(path: str | os.PathLike) -> dict:
    """The raw contents of a policy file, validated; ValueError if it is not one."""
    return load_versioned(resolve_policy(path), POLICY_FORMAT, POLICY_VERSION, "policy")


def load_policy(
    path: str | os.PathLike, obs_dim: int, n_actions: int, observation_layout: str
) -> tuple[DDQNAgent, dict]:
    """An agent with the policy's weights (online and target), checked against the env."""
    blob = load_policy_file(path)
    if blob["observation_layout"] != observation_layout or int(blob["obs_dim"]) != obs_dim:
        raise ValueError(
            f"policy {path} expects observations {blob['observation_layout']!r} of size "
            f"{blob['obs_dim']}; this environment gives {observation_layout!r} of size {obs_dim}"
        )
    if int(blob["n_actions"]) != n_actions:
        raise ValueError(f"policy {path} has {blob['n_actions']} actions; the environment has {n_actions}")
    agent = DDQNAgent(obs_dim, n_actions, DDQNConfig.from_dict(blob["config"]))
    agent.online.load_state_dict(blob["weights"])
    agent.sync_target()
    return agent, dict(blob["meta"])
