"""Policy files: the online network's weights with what is needed to use them safely.

A policy file holds the format and version, the DDQN config, the observation layout and size,
the number of actions, the sensor (and layout/estimator) it was trained on, and the weights.
Loading it into an environment with another observation layout fails with a clear message.

On disk (format version 2; checkpoints of hsr.rl.train use the same container) a file is a
``torch.save`` of ``{"format", "version", "sha256", "payload"}``: ``payload`` is a uint8
tensor of the ``torch.save`` bytes of the contents above and ``sha256`` their SHA-256, verified before the
payload is unpickled, so a flipped byte anywhere in it is an error naming the file, not a
policy that silently scores less. Weights (and a checkpoint's whole agent) must be finite to be
saved or loaded. Version 1 policy files and version 2 checkpoints (no checksum) are still read,
with every other check.
"""

from __future__ import annotations

import hashlib
import io
import os
from collections.abc import Iterator, Mapping
from pathlib import Path

import torch

from hsr._io import atomic_write
from hsr.names import CAMERAS, Setup
from hsr.rl.agent import DDQNAgent
from hsr.rl.config import DDQNConfig

POLICY_FORMAT = "hsr-policy"
POLICY_VERSION = 2
#: older policy versions still read (no checksum to verify)
LEGACY_POLICY_VERSIONS = (1,)
#: what a policy file's contents must hold, and of which type
POLICY_KEYS = {
    "config": dict,
    "obs_dim": int,
    "n_actions": int,
    "observation_layout": str,
    "meta": dict,
    "weights": dict,
}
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


def _tensors(tree: object, prefix: str) -> Iterator[tuple[str, torch.Tensor]]:
    """(dotted name, tensor) of every tensor in nested dicts, lists and tuples."""
    if torch.is_tensor(tree):
        yield prefix, tree
    elif isinstance(tree, Mapping):
        for k, v in tree.items():
            yield from _tensors(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(tree, (list, tuple)):
        for i, v in enumerate(tree):
            yield from _tensors(v, f"{prefix}[{i}]")


def nonfinite_tensors(tree: object) -> list[str]:
    """Names of the floating tensors in ``tree`` holding NaN or +-inf."""
    return [name for name, t in _tensors(tree, "") if t.is_floating_point() and not bool(torch.isfinite(t).all())]


def save_versioned(
    path: str | os.PathLike, fmt: str, version: int, contents: dict, what: str, finite: tuple[str, ...] = ()
) -> Path:
    """Write ``contents`` atomically in the checksummed container (module docstring).

    ``finite``: keys of ``contents`` whose tensors must all be finite; a ValueError naming the
    file and the first bad tensors refuses the save (a diverged network is not a policy)."""
    bad = [b for key in finite for b in nonfinite_tensors({key: contents[key]})]
    if bad:
        raise ValueError(
            f"refusing to save {what} {path}: non-finite values in {', '.join(bad[:3])}"
            + (f" and {len(bad) - 3} more" if len(bad) > 3 else "")
            + " (training diverged?)"
        )
    buf = io.BytesIO()
    torch.save(contents, buf)
    payload = buf.getvalue()
    # The payload as a uint8 tensor: stored raw in torch's zip (a bytes object would be
    # pickled as a latin-1 string, half again as large), and still weights_only-loadable.
    blob = {
        "format": fmt,
        "version": version,
        "sha256": hashlib.sha256(payload).hexdigest(),
        "payload": torch.frombuffer(bytearray(payload), dtype=torch.uint8),
    }
    return atomic_write(path, lambda tmp: torch.save(blob, tmp))


def _torch_load(source, path, what: str, weights_only: bool = True) -> object:
    """torch.load, with every failure one line naming the file and saying what it is not.
    torch's own text is not passed on: for a pickle of other objects it suggests
    ``weights_only=False``, i.e. running the file's code, which hsr never does for a file
    the user names."""
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # torch's notes on pickle protocols
            # weights_only: plain containers and tensors only, no arbitrary objects from a file.
            return torch.load(source, map_location="cpu", weights_only=weights_only)
    except Exception as e:  # noqa: BLE001 - any unpickling failure means a bad file
        if weights_only and "unsupported global" in str(e).lower():  # a pickle of other objects
            raise ValueError(
                f"{path} is not an hsr {what} file: it holds Python objects other than tensors and "
                "plain containers, which hsr does not load"
            ) from None
        raise ValueError(
            f"{path} is not a readable hsr {what} file (corrupt, truncated or another kind of file)"
        ) from None


def load_versioned(
    path: str | os.PathLike,
    fmt: str,
    version: int,
    what: str,
    required: Mapping[str, type] | None = None,
    finite: tuple[str, ...] = (),
    legacy: tuple[int, ...] = (),
    weights_only: bool = True,
) -> dict:
    """The contents of a file written by :func:`save_versioned`, or of an older version in
    ``legacy`` (the contents at the top level, no checksum).

    ValueError naming the file when it is unreadable, of another format or version, fails its
    checksum, lacks a key of ``required`` (or holds one of another type), or holds non-finite
    tensors under a key of ``finite``. ``weights_only=False`` unpickles a checksummed payload
    (or a legacy file) with arbitrary objects: for a run's own files (checkpoints) only."""
    blob = _torch_load(path, path, what, weights_only=weights_only)
    if not isinstance(blob, dict) or blob.get("format") != fmt:
        raise ValueError(f"{path} is not an hsr {what} file")
    got = blob.get("version")
    if got in legacy:
        contents = blob
    elif got == version:
        payload, digest = blob.get("payload"), blob.get("sha256")
        if not (torch.is_tensor(payload) and payload.dtype == torch.uint8 and payload.dim() == 1) or not isinstance(
            digest, str
        ):
            raise ValueError(f"{path}: {what} file without its payload or checksum")
        payload = payload.numpy().tobytes()
        if hashlib.sha256(payload).hexdigest() != digest:
            raise ValueError(f"{path}: {what} file is corrupt (SHA-256 checksum mismatch)")
        contents = _torch_load(io.BytesIO(payload), path, what, weights_only=weights_only)
        if not isinstance(contents, dict):
            raise ValueError(f"{path}: {what} payload is not a dict")
    else:
        raise ValueError(f"{path}: {what} format version {got!r}, this hsr reads {(*legacy, version)}")
    for key, kind in (required or {}).items():
        if key not in contents:
            raise ValueError(f"{path}: {what} file has no {key!r}")
        if kind is int and (isinstance(contents[key], bool) or not isinstance(contents[key], int)):
            raise ValueError(f"{path}: {what} file's {key!r} is not an int")
        if kind is not int and not isinstance(contents[key], kind):
            raise ValueError(f"{path}: {what} file's {key!r} is not a {kind.__name__}")
    bad = [b for key in finite for b in nonfinite_tensors({key: contents.get(key)})]
    if bad:
        raise ValueError(f"{path}: {what} file holds non-finite values in {', '.join(bad[:3])}")
    return contents


def save_policy(
    path: str | os.PathLike, agent: DDQNAgent, observation_layout: str, meta: dict, weights: dict | None = None
) -> Path:
    """The agent's greedy policy, checksummed and atomic: its online network's weights, or
    ``weights`` (a state dict of that network, e.g. the best seen by a selection)."""
    contents = {
        "config": agent.config.to_dict(),
        "obs_dim": agent.obs_dim,
        "n_actions": agent.n_actions,
        "observation_layout": observation_layout,
        "meta": dict(meta),
        "weights": agent.online.state_dict() if weights is None else weights,
    }
    return save_versioned(path, POLICY_FORMAT, POLICY_VERSION, contents, "policy", finite=("weights",))


def load_policy_file(path: str | os.PathLike) -> dict:
    """The contents of a policy file, validated; ValueError naming the file if it is not one."""
    return load_versioned(
        resolve_policy(path),
        POLICY_FORMAT,
        POLICY_VERSION,
        "policy",
        required=POLICY_KEYS,
        finite=("weights",),
        legacy=LEGACY_POLICY_VERSIONS,
    )


def load_state_checked(module: torch.nn.Module, state: object, path, what: str) -> None:
    """``module.load_state_dict(state)``, with a ValueError naming the file and the first
    missing, unexpected or wrongly shaped tensor instead of torch's RuntimeError."""
    if not isinstance(state, Mapping):
        raise ValueError(f"{path}: {what} is not a dict of tensors")
    want = module.state_dict()
    missing = [k for k in want if k not in state]
    extra = [k for k in state if k not in want]
    if missing or extra:
        raise ValueError(f"{path}: {what} do not fit the network: missing {missing[:3]}, unexpected {extra[:3]}")
    for k, t in want.items():
        v = state[k]
        if not torch.is_tensor(v) or tuple(v.shape) != tuple(t.shape):
            shape = tuple(v.shape) if torch.is_tensor(v) else type(v).__name__
            raise ValueError(f"{path}: {what} {k!r} has shape {shape}, the network needs {tuple(t.shape)}")
    module.load_state_dict(state)


def policy_setup(meta: Mapping) -> Setup | None:
    """The camera setup a policy was trained with, from its meta; None for a policy trained
    on the laser (no setup) or whose meta does not say. Policies from before the homogenizer
    options were recorded were trained with the paper's beams (whole bin, nothing marked)."""
    if meta.get("sensor") not in CAMERAS or "layout" not in meta or "estimator" not in meta:
        return None
    return Setup.from_mapping(meta)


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
    try:
        config = DDQNConfig.from_dict(blob["config"])
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path}: policy file's config is invalid: {e}") from None
    agent = DDQNAgent(obs_dim, n_actions, config)
    load_state_checked(agent.online, blob["weights"], path, "policy weights")
    agent.sync_target()
    return agent, dict(blob["meta"])
