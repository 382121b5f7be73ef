"""hsr export: the ONNX file's Q-values and greedy actions against torch's on 10,000 recorded
observations (within 1e-5 of each row's largest |Q|: see RTOL), its contract in the metadata, hsr.Planner on it without torch, the TorchScript
file, the CLI and its refusals.

The ONNX tests need the ``onnx`` extra (``pip install .[onnx]``); without it they skip, unless
HSR_REQUIRE_ONNX is set (CI), where they fail."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hsr.cli import main as hsr_main
from hsr.export import export_onnx, export_torchscript
from hsr.planner import ONNX_FORMAT, Planner
from hsr.rl.policy import resolve_policy

sys.path.insert(0, os.path.dirname(__file__))
from nav_record import record  # noqa: E402

if os.environ.get("HSR_REQUIRE_ONNX"):  # CI installs the extra: its tests must run
    import onnx
    import onnxruntime as ort
else:
    try:
        import onnx
        import onnxruntime as ort
    except ImportError:
        onnx = ort = None
needs_onnx = pytest.mark.skipif(onnx is None, reason="the onnx extra is not installed (pip install .[onnx])")

N_OBS = 10_000


@pytest.fixture(scope="module")
def laser_onnx(tmp_path_factory):
    return export_onnx("laser", tmp_path_factory.mktemp("export") / "laser.onnx")


def _session(path):
    return ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])


#: Relative to a row's largest |Q|: the Q-values of these policies run from -376 to 887, and
#: near 700 one float32 step is 6.1e-5, so an absolute 1e-5 would ask for the same bits;
#: onnxruntime sums the products in another order than torch (measured on the laser's 10,000
#: observations: at most 5.5e-4, 1.6e-6 of the row's largest |Q|; no greedy action differs).
RTOL = 1e-5


def _clear(q_ref: np.ndarray, rtol: float = RTOL) -> np.ndarray:
    """Rows whose two best Q-values differ by more than rtol of the row's largest |Q|."""
    top2 = np.sort(q_ref, axis=1)[:, -2:]
    return top2[:, 1] - top2[:, 0] > rtol * np.abs(q_ref).max(axis=1)


def _agree(q_ref: np.ndarray, q: np.ndarray, rtol: float = RTOL) -> None:
    """Q-values within rtol of the reference's (relative to each row's largest |Q|), and the
    same greedy action wherever the reference's two best differ by more than that."""
    err = np.abs(q - q_ref).max(axis=1) / np.abs(q_ref).max(axis=1)
    assert err.max() <= rtol, err.max()
    clear = _clear(q_ref, rtol)
    assert clear.mean() > 0.99  # the comparison covers nearly every observation
    assert np.array_equal(q.argmax(axis=1)[clear], q_ref.argmax(axis=1)[clear])


@needs_onnx
def test_onnx_q_values_match_torch_on_recorded_observations(laser_onnx):
    rec = record("laser", "laser", N_OBS)
    assert len(rec.obs) == N_OBS
    q = _session(laser_onnx).run(None, {"observation": np.asarray(rec.obs)})[0]
    assert q.shape == (N_OBS, 5) and q.dtype == np.float32
    _agree(rec.q, q)
    # one at a time as well as in one batch (the dynamic batch axis)
    one = _session(laser_onnx)
    for i in range(0, N_OBS, 500):
        _agree(rec.q[i : i + 1], one.run(None, {"observation": rec.obs[i : i + 1]})[0])


@needs_onnx
def test_camera_policy_exports_too(tmp_path):
    rec = record("camera90", "camera90", 800)
    q = _session(export_onnx("camera90", tmp_path / "c.onnx")).run(None, {"observation": np.asarray(rec.obs)})[0]
    _agree(rec.q, q)


@needs_onnx
def test_onnx_metadata_holds_the_contract(laser_onnx):
    model = onnx.load(str(laser_onnx))
    props = {p.key: p.value for p in model.metadata_props}
    assert props["hsr.format"] == ONNX_FORMAT and props["hsr.version"] == "1"
    contract = json.loads(props["hsr.contract"])
    assert contract == Planner.load("laser").contract.to_dict()
    # written out: what a robot must know to build the observation and use the actions
    assert contract["observation_layout"] == "hsr-nav-v1: 24 ranges/range_max, heading/pi, distance/diagonal"
    assert (contract["n_slots"], contract["range_max"], contract["control_period"]) == (24, 3.5, 0.2)
    assert contract["goal_distance_scale"] == pytest.approx(7.0710678118654755, abs=1e-15)
    assert contract["angular_velocities"] == [1.5, 0.75, 0.0, -0.75, -1.5] and contract["linear_velocity"] == 0.15
    assert json.loads(props["hsr.meta"])["sensor"] == "laser"
    (inp,), (out,) = model.graph.input, model.graph.output
    assert inp.name == "observation" and out.name == "q_values"
    dims = [d.dim_param or d.dim_value for d in inp.type.tensor_type.shape.dim]
    assert dims == ["batch", 26]


@needs_onnx
def test_planner_on_onnx_acts_without_torch(laser_onnx):
    rec = record("laser", "laser", N_OBS)
    rows = list(range(0, N_OBS, 250))
    script = textwrap.dedent(
        """
        import json, sys
        import hsr
        data = json.loads(sys.stdin.read())
        p = hsr.Planner.load(data["path"])
        acts = [p.act(r, d, h).index for r, d, h in zip(data["ranges"], data["distance"], data["heading"])]
        steps = [p.step(r, q, g).index for r, q, g in zip(data["ranges"], data["pose"], data["goal"])]
        print(json.dumps({"acts": acts, "steps": steps, "torch": "torch" in sys.modules}))
        """
    )
    data = {
        "path": str(laser_onnx),
        "ranges": rec.ranges[rows].tolist(),
        "distance": rec.distance[rows].tolist(),
        "heading": rec.heading[rows].tolist(),
        "pose": rec.pose[rows].tolist(),
        "goal": rec.goal[rows].tolist(),
    }
    r = subprocess.run(
        [sys.executable, "-c", script], input=json.dumps(data), capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["torch"] is False
    clear = _clear(rec.q[rows])
    assert np.array_equal(np.array(out["acts"])[clear], rec.greedy[rows][clear])
    assert np.array_equal(np.array(out["steps"])[clear], rec.greedy[rows][clear])


@needs_onnx
def test_planner_on_onnx_in_process_matches_the_torch_planner(laser_onnx):
    rec = record("laser", "laser", N_OBS)
    onnx_planner, torch_planner = Planner.load(laser_onnx), Planner.load("laser")
    assert onnx_planner.contract == torch_planner.contract
    assert onnx_planner.meta == {**torch_planner.meta, "exported_from": torch_planner.source}
    a = onnx_planner.act_batch(rec.ranges, rec.distance, rec.heading)
    clear = _clear(rec.q)
    assert np.array_equal(a.index[clear], rec.greedy[clear])
    with pytest.raises(ValueError, match="goal_distance_scale: an exported file's scale is in its metadata"):
        Planner.load(laser_onnx, goal_distance_scale=5.0)


@needs_onnx
def test_corrupt_or_foreign_onnx_files_are_refused(laser_onnx, tmp_path):
    import torch

    data = laser_onnx.read_bytes()
    # a flipped bit in the first weight: a different network, caught by its SHA-256
    from hsr.rl.policy import load_policy_file

    w0 = load_policy_file("laser")["weights"]["net.0.weight"].numpy().astype(np.float32)
    at = data.find(w0[0, :4].tobytes())
    assert at > 0
    flipped = bytearray(data)
    flipped[at] ^= 0x01
    bad = tmp_path / "flipped.onnx"
    bad.write_bytes(bytes(flipped))
    with pytest.raises(ValueError, match=r"flipped.onnx: the network's weights do not match their SHA-256"):
        Planner.load(bad)
    # not ONNX at all
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    with pytest.raises(ValueError, match=r"junk.onnx is not a readable ONNX file"):
        Planner.load(junk)
    # an ONNX file without hsr's metadata
    plain = tmp_path / "plain.onnx"
    torch.onnx.export(torch.nn.Linear(26, 5), (torch.zeros(1, 26),), str(plain), dynamo=False)
    with pytest.raises(ValueError, match=r"plain.onnx is not an ONNX file written by hsr export"):
        Planner.load(plain)
    # a contract that does not fit the network
    model = onnx.load(str(laser_onnx))
    for p in model.metadata_props:
        if p.key == "hsr.contract":
            c = json.loads(p.value)
            c["n_slots"], c["slot_angles"] = 23, c["slot_angles"][:23]
            p.value = json.dumps(c)
    onnx.save(model, str(tmp_path / "misfit.onnx"))
    with pytest.raises(
        ValueError, match=r"misfit.onnx: the network maps 26 inputs to 5 outputs; its contract says 25 -> 5"
    ):
        Planner.load(tmp_path / "misfit.onnx")


def test_missing_extras_name_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)
    (tmp_path / "p.onnx").write_bytes(b"an exported file")
    with pytest.raises(ImportError, match=r"needs onnxruntime: pip install 'hsr\[onnx\]'"):
        Planner.load(tmp_path / "p.onnx")
    monkeypatch.setitem(sys.modules, "onnx", None)
    with pytest.raises(ImportError, match=r"needs the onnx package: pip install 'hsr\[onnx\]'"):
        export_onnx("laser", tmp_path / "x.onnx")
    assert hsr_main(["export", "--policy", "laser", "--onnx", str(tmp_path / "y.onnx")]) == 2
    assert not (tmp_path / "y.onnx").exists()


def test_torchscript_export(tmp_path):
    import torch

    rec = record("laser", "laser", N_OBS)
    path = export_torchscript("laser", tmp_path / "laser.ts")
    extra = {"hsr_contract.json": "", "hsr_meta.json": ""}
    module = torch.jit.load(str(path), _extra_files=extra)
    assert json.loads(extra["hsr_contract.json"]) == Planner.load("laser").contract.to_dict()
    assert json.loads(extra["hsr_meta.json"])["sensor"] == "laser"
    with torch.inference_mode():
        q = module(torch.from_numpy(rec.obs.copy())).numpy()
    _agree(rec.q, q)


# --- the CLI ----------------------------------------------------------------------------


@needs_onnx
def test_cli_export(tmp_path, capsys):
    out, ts = tmp_path / "sub" / "p.onnx", tmp_path / "p.ts"
    assert hsr_main(["export", "--policy", "laser", "--onnx", str(out), "--torchscript", str(ts)]) == 0
    printed = capsys.readouterr().out
    assert f"wrote {out} (ONNX" in printed and f"wrote {ts} (TorchScript" in printed
    assert Planner.load(out).contract == Planner.load("laser").contract
    before = out.read_bytes()
    # an existing file is not replaced unasked, and nothing is written
    assert hsr_main(["export", "--policy", "camera90", "--onnx", str(out)]) == 2
    assert "--onnx" in capsys.readouterr().err and out.read_bytes() == before
    assert hsr_main(["export", "--policy", "camera90", "--onnx", str(out), "--overwrite"]) == 0
    assert out.read_bytes() != before
    assert json.loads({p.key: p.value for p in onnx.load(str(out)).metadata_props}["hsr.meta"])["sensor"] == "camera90"


@pytest.mark.parametrize(
    "args, words",
    [
        (["--policy", "lidar", "--torchscript", "{tmp}/a.onnx"], ["--policy", "'lidar'", "camera90, laser"]),
        (["--policy", "laser"], ["--onnx PATH", "--torchscript PATH"]),
        (["--policy", "laser", "--onnx", "{tmp}/a", "--torchscript", "{tmp}/a"], ["same file"]),
        (["--policy", "laser", "--onnx", "{tmp}"], ["--onnx", "directory"]),
    ],
)
def test_cli_export_refusals(tmp_path, capsys, args, words):
    argv = ["export", *[a.format(tmp=tmp_path) for a in args]]
    assert hsr_main(argv) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("hsr export: "), err
    for w in words:
        assert w in err[0], (w, err[0])
    assert not (tmp_path / "a.onnx").exists() and not (tmp_path / "a").exists()


def test_cli_export_never_replaces_its_policy(tmp_path, capsys):
    """The policy file is the command's input: an export onto it is refused even with
    --overwrite, and the policy is left as it was."""
    policy = tmp_path / "p.pt"
    policy.write_bytes(resolve_policy("laser").read_bytes())
    before = policy.read_bytes()
    assert hsr_main(["export", "--policy", str(policy), "--torchscript", str(policy), "--overwrite"]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "--torchscript" in err[0] and "--policy" in err[0], err
    assert policy.read_bytes() == before
