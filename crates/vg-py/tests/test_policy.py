"""A vgrasp policy as a PyTorch module and as ONNX, against the Rust policy's own outputs.

``data/policy_golden.json`` holds raw observations and what ``vg_ppo::Policy::act_deterministic``
gives for them on the bundled policy; the Rust test ``crates/vg-train/tests/policy_golden.rs``
keeps it up to date.
"""

import json
import pathlib

import numpy as np
import pytest
import torch

import vgrasp.policy

ROOT = pathlib.Path(__file__).resolve().parents[3]
POLICY = ROOT / "assets" / "policy" / "sphere.json"
GOLDEN = pathlib.Path(__file__).parent / "data" / "policy_golden.json"
TOL = 1e-5


@pytest.fixture(scope="module")
def golden():
    g = json.loads(GOLDEN.read_text())
    assert g["policy"] == "assets/policy/sphere.json"
    obs = np.asarray(g["obs"], dtype=np.float32)
    actions = np.asarray(g["actions"], dtype=np.float32)
    assert obs.shape == (32, 199) and actions.shape == (32, 20)
    # the golden actions are not all at the clip, or they would test little
    assert np.mean(np.abs(actions) < 0.999) > 0.5
    return obs, actions


def test_the_torch_module_gives_the_rust_policys_actions(golden):
    obs, want = golden
    module = vgrasp.policy.load_policy(POLICY)
    assert isinstance(module, torch.nn.Module)
    with torch.no_grad():
        got = module(torch.from_numpy(obs)).numpy()
        one = module(torch.from_numpy(obs[3])).numpy()
    assert got.dtype == np.float32
    err = np.max(np.abs(got - want))
    assert err <= TOL, f"max |torch - rust| = {err:.3g}"
    np.testing.assert_allclose(one, want[3], atol=TOL)
    assert module.metadata["reference-sha256"]
    # the check can fail: another policy's weights give other actions
    with torch.no_grad():
        module.actor[0].bias.add_(0.1)
        assert np.max(np.abs(module(torch.from_numpy(obs)).numpy() - want)) > 100 * TOL


def test_the_onnx_file_gives_the_rust_policys_actions(golden, tmp_path):
    import onnxruntime

    obs, want = golden
    out = vgrasp.policy.export_onnx(POLICY, tmp_path / "policy.onnx")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy.onnx"]
    sess = onnxruntime.InferenceSession(out, providers=["CPUExecutionProvider"])
    assert [i.name for i in sess.get_inputs()] == ["obs"]
    (got,) = sess.run(["action"], {"obs": obs})
    err = np.max(np.abs(got - want))
    assert err <= TOL, f"max |onnx - rust| = {err:.3g}"
    meta = sess.get_modelmeta().custom_metadata_map
    assert json.loads(meta["vgrasp-metadata"])["reference-sha256"]


def test_the_command_line_exports(tmp_path, capsys):
    from vgrasp.__main__ import main

    out = tmp_path / "p.onnx"
    assert main(["export-policy", str(POLICY), "-o", str(out)]) == 0
    assert out.stat().st_size > 10_000
    assert "p.onnx" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("not json", "not JSON"),
        ('{"format": "something-else"}', "not a vg-ppo-checkpoint file"),
        ('{"format": "vg-ppo-checkpoint", "version": 9}', "checkpoint version 9"),
        ('{"format": "vg-ppo-checkpoint", "version": 1}', "missing or malformed field"),
    ],
)
def test_bad_policy_files_are_refused_naming_the_file(tmp_path, text, message):
    bad = tmp_path / "bad.json"
    bad.write_text(text)
    with pytest.raises(vgrasp.policy.PolicyFormatError, match=message) as e:
        vgrasp.policy.load_policy(bad)
    assert str(bad) in str(e.value)
    with pytest.raises(vgrasp.policy.PolicyFormatError):
        vgrasp.policy.export_onnx(bad, tmp_path / "out.onnx")
    assert not (tmp_path / "out.onnx").exists()


def test_a_wrong_tensor_shape_is_named(tmp_path):
    doc = json.loads(POLICY.read_text())
    for t in doc["tensors"]:
        if t["name"] == "actor.1.weight":
            t["shape"] = [64, 63]
    bad = tmp_path / "shape.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(vgrasp.policy.PolicyFormatError, match=r"'actor.1.weight' has shape \[64, 63\]"):
        vgrasp.policy.read_checkpoint(bad)


def test_a_missing_file_is_named(tmp_path):
    from vgrasp.__main__ import main

    missing = tmp_path / "nope.json"
    assert main(["export-policy", str(missing), "-o", str(tmp_path / "x.onnx")]) == 2
    assert not (tmp_path / "x.onnx").exists()
