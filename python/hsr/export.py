"""``hsr export``: a policy's network alone, with its observation contract, for a robot that
runs onnxruntime (``--onnx``) or libtorch (``--torchscript``) (docs/planner.md).

The file maps observations (N, 26) float32 (input ``observation``) to Q-values (N, 5)
(output ``q_values``); the greedy action is their argmax. What the observation is and what the
actions are is the policy's :class:`hsr.planner.PolicyContract`, written into the file: an
ONNX file's metadata (``metadata_props``: ``hsr.contract`` as JSON, the policy's meta, the
weights' SHA-256), a TorchScript file's extra files (``hsr_contract.json``, ``hsr_meta.json``).
``hsr.Planner.load("planner.onnx")`` reads it back and runs without torch.

Importing this module does not import torch (the CLI builds its parser from it).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings
from pathlib import Path

from hsr._io import atomic_write

__all__ = ["export_onnx", "export_torchscript", "OPSET", "INPUT_NAME", "OUTPUT_NAME", "add_parser"]

#: the ONNX opset the file is written with (Gemm and Relu: onnxruntime 1.17 and later run it)
OPSET = 17
INPUT_NAME = "observation"
OUTPUT_NAME = "q_values"
#: a TorchScript file's extra files
TORCHSCRIPT_CONTRACT = "hsr_contract.json"
TORCHSCRIPT_META = "hsr_meta.json"


def _target(path: str | os.PathLike, overwrite: bool, name: str) -> Path:
    path = Path(path)
    if path.exists() and not overwrite:
        raise ValueError(f"{name} {path} exists (overwrite replaces it)")
    if path.is_dir():
        raise ValueError(f"{name} {path} is a directory")
    return path


def _json(obj: object) -> str:
    return json.dumps(obj, sort_keys=True, default=str)


def export_onnx(
    policy: str | os.PathLike, path: str | os.PathLike, *, overwrite: bool = False, goal_distance_scale=None
) -> Path:
    """Write ``policy``'s online network to ``path`` as ONNX (opset :data:`OPSET`, a dynamic
    batch axis) with its contract in the metadata; atomic. ``path`` is not replaced unless
    ``overwrite``. ImportError naming the extra when ``onnx`` is not installed."""
    path = _target(path, overwrite, "path")
    try:
        import onnx
        from onnx import numpy_helper
    except ImportError:
        raise ImportError("hsr export --onnx needs the onnx package: pip install 'hsr[onnx]'") from None
    import io

    import torch

    from hsr.planner import ONNX_FORMAT, ONNX_VERSION, load_policy_contract, onnx_weights_digest

    agent, contract, source, meta = load_policy_contract(policy, goal_distance_scale)
    net = agent.online.eval()
    buf = io.BytesIO()
    with warnings.catch_warnings():
        # the TorchScript-based exporter (torch < 2.14, pinned): it needs no onnxscript and
        # writes this MLP as Gemm/Relu nodes; its deprecation notice is not the user's concern
        warnings.simplefilter("ignore")
        torch.onnx.export(
            net,
            (torch.zeros(1, contract.obs_dim),),
            buf,
            dynamo=False,
            opset_version=OPSET,
            input_names=[INPUT_NAME],
            output_names=[OUTPUT_NAME],
            dynamic_axes={INPUT_NAME: {0: "batch"}, OUTPUT_NAME: {0: "batch"}},
        )
    model = onnx.load_from_string(buf.getvalue())
    digest = onnx_weights_digest([(t.name, numpy_helper.to_array(t)) for t in model.graph.initializer])
    props = {
        "hsr.format": ONNX_FORMAT,
        "hsr.version": str(ONNX_VERSION),
        "hsr.contract": _json(contract.to_dict()),
        "hsr.meta": _json({**meta, "exported_from": str(source)}),
        "hsr.weights_sha256": digest,
    }
    del model.metadata_props[:]
    for k, v in props.items():
        model.metadata_props.add(key=k, value=v)
    model.doc_string = (
        f"hsr policy {Path(source).name}: {INPUT_NAME} (N, {contract.obs_dim}) float32 = "
        f"{contract.observation_layout} -> {OUTPUT_NAME} (N, {contract.n_actions}); greedy action = argmax; "
        "the contract (scales, velocities, control period) is metadata hsr.contract (docs/planner.md)"
    )
    onnx.checker.check_model(model)
    return atomic_write(path, lambda tmp: onnx.save(model, tmp))


def export_torchscript(
    policy: str | os.PathLike, path: str | os.PathLike, *, overwrite: bool = False, goal_distance_scale=None
) -> Path:
    """Write ``policy``'s online network to ``path`` as TorchScript (``torch.jit.script``)
    with its contract and meta as extra files; atomic, not replacing ``path`` unless
    ``overwrite``. ``torch.jit.load(path, _extra_files={"hsr_contract.json": ""})`` (Python) or
    ``torch::jit::load`` (C++) reads it."""
    path = _target(path, overwrite, "path")
    import torch

    from hsr.planner import load_policy_contract

    agent, contract, source, meta = load_policy_contract(policy, goal_distance_scale)
    scripted = torch.jit.script(agent.online.eval())
    extra = {
        TORCHSCRIPT_CONTRACT: _json(contract.to_dict()),
        TORCHSCRIPT_META: _json({**meta, "exported_from": str(source)}),
    }
    return atomic_write(path, lambda tmp: torch.jit.save(scripted, tmp, _extra_files=extra))


# --- the CLI subcommand: hsr export ----------------------------------------------------


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``hsr export`` to the CLI's subcommands."""
    x = sub.add_parser("export", help="a policy's network alone, for onnxruntime or libtorch (docs/planner.md)")
    x.add_argument("--policy", required=True, help="a policy file or a shipped policy name")
    x.add_argument("--onnx", type=Path, default=None, metavar="PATH", help="write an ONNX file (pip install hsr[onnx])")
    x.add_argument("--torchscript", type=Path, default=None, metavar="PATH", help="write a TorchScript file")
    x.add_argument("--overwrite", action="store_true", help="replace output files that exist")
    from hsr.cli import Output

    # The CLI checks, locks and keeps apart the outputs (hsr.cli.check_outputs) after _check_args.
    x.set_defaults(
        func=cmd_export,
        prepare=_check_args,
        outputs={dest: Output(f"--{dest}", overwrite="overwrite") for dest in ("onnx", "torchscript")},
        inputs=_policy_input,
    )
    return x


def _policy_input(args: argparse.Namespace) -> dict:
    """--policy's file (a shipped policy's too) as the input no output may replace."""
    from hsr.rl.policy import resolve_policy

    try:
        return {"--policy": resolve_policy(args.policy)}
    except FileNotFoundError:
        return {}  # cmd_export reports it


def _check_args(args: argparse.Namespace) -> None:
    """Before any work: an output asked for, two different paths, none replaced unasked."""
    paths = [(flag, getattr(args, dest)) for flag, dest in (("--onnx", "onnx"), ("--torchscript", "torchscript"))]
    given = [(f, p) for f, p in paths if p is not None]
    if not given:
        raise ValueError("give --onnx PATH and/or --torchscript PATH")
    if len(given) == 2 and Path(given[0][1]).resolve() == Path(given[1][1]).resolve():
        raise ValueError(f"--onnx and --torchscript name the same file {given[0][1]}")
    for flag, p in given:
        if Path(p).is_dir():
            raise ValueError(f"{flag} {p} is a directory, not a file")
        if Path(p).exists() and not args.overwrite:
            raise ValueError(f"{flag} {p} exists (--overwrite replaces it)")


def cmd_export(args: argparse.Namespace) -> int:
    jobs = [(args.onnx, export_onnx, "ONNX"), (args.torchscript, export_torchscript, "TorchScript")]
    for path, export, kind in jobs:
        if path is None:
            continue
        try:
            export(args.policy, path, overwrite=args.overwrite)
        except FileNotFoundError as e:  # an unknown policy name: the message lists the shipped ones
            print(f"hsr export: --policy: {e}", file=sys.stderr)
            return 2
        except (ValueError, ImportError) as e:
            print(f"hsr export: {e}", file=sys.stderr)
            return 2
        print(f"wrote {path} ({kind}, policy {args.policy}; its contract in the file's metadata)")
    return 0
