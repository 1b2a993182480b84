"""``vgrasp.reconstruct``: a recording to every stage of the reference, as numpy arrays."""

import json
import os
import pathlib

import numpy as np
import pytest

import vgrasp

ROOT = pathlib.Path(__file__).resolve().parents[3]
SHARED = ROOT.parent / "shared" / "data"


def shared(rel: str) -> pathlib.Path:
    """A file of the shared recordings; under CI a missing one fails, else the test skips."""
    p = SHARED / rel
    if not p.is_file():
        if os.environ.get("CI"):
            pytest.fail(f"{p} is missing (CI needs ../shared/data)")
        pytest.skip(f"{p} is missing: the shared recordings are not beside this checkout")
    return p


def test_bundled_keypoints_give_every_stage():
    out = vgrasp.reconstruct(ROOT / "assets" / "motions" / "sphere.keypoints.json", budget=300, seed=3)
    stages = out["stages"]
    assert list(stages) == ["raw", "filtered", "optimized", "final"]
    n = stages["raw"].shape[0]
    assert n > 10
    for a in stages.values():
        assert a.shape == (n, 20) and a.dtype == np.float64 and np.all(np.isfinite(a))
    assert out["fps"] == 30.0 and len(out["joint_names"]) == 20
    report = {r["stage"]: r for r in out["report"]["stages"]}
    assert report["final"]["limit_violations"]["count"] == 0
    assert out["report"]["windows"] and all(w["evals"] > 0 for w in out["report"]["windows"])
    # the report's figures are those of the arrays it comes with
    raw = stages["raw"]
    jitter = np.mean(np.abs(np.diff(raw, n=2, axis=0)))
    assert report["raw"]["jitter_deg"] == pytest.approx(jitter, rel=1e-9)
    e2 = np.sum(np.linalg.norm(stages["optimized"] - stages["filtered"], axis=1))
    assert report["optimized"]["e2"] == pytest.approx(e2, rel=1e-9)
    ref = json.loads(out["reference_json"])
    # the file keeps 4 decimals
    np.testing.assert_allclose(np.asarray(ref["frames"], dtype=float), stages["final"], rtol=0, atol=5.1e-5)


def test_until_stops_early_and_the_same_seed_repeats():
    path = ROOT / "assets" / "motions" / "pinch.keypoints.json"
    a = vgrasp.reconstruct(path, until="filtered")
    assert list(a["stages"]) == ["raw", "filtered"]
    b = vgrasp.reconstruct(path, budget=200, seed=5)
    c = vgrasp.reconstruct(path, budget=200, seed=5)
    np.testing.assert_array_equal(b["stages"]["final"], c["stages"]["final"])
    np.testing.assert_array_equal(a["stages"]["filtered"], b["stages"]["filtered"])


def test_smooth_zero_binds_the_optimized_angles_to_table_1():
    path = ROOT / "assets" / "motions" / "pinch.keypoints.json"
    bound = vgrasp.reconstruct(path, budget=200, seed=5, smooth=0.0)
    lo = np.array([-30, -50, 0, 0] + [-5, -20, 0, 0] * 4, dtype=float)
    hi = np.array([60, 50, 90, 90] + [90, 20, 90, 45] * 4, dtype=float)
    np.testing.assert_array_equal(bound["stages"]["final"], np.clip(bound["stages"]["optimized"], lo, hi))
    smooth = vgrasp.reconstruct(path, budget=200, seed=5)
    np.testing.assert_array_equal(smooth["stages"]["optimized"], bound["stages"]["optimized"])
    jitter = {k: v["report"]["stages"][3]["jitter_deg"] for k, v in (("bound", bound), ("smooth", smooth))}
    assert jitter["smooth"] < jitter["bound"], jitter


def test_the_shared_video_keypoints_and_a_window():
    kp = shared("hand-video/human_joint_right.json")
    full = vgrasp.reconstruct(kp, until="raw")
    part = vgrasp.reconstruct(kp, until="raw", start=10, end="1s")
    assert part["stages"]["raw"].shape[0] == 20
    np.testing.assert_allclose(part["stages"]["raw"], full["stages"]["raw"][10:30])


def test_the_shared_bvh():
    out = vgrasp.reconstruct(shared("bvh/clenching.bvh"), until="filtered")
    assert out["format"] == "bvh" and out["stages"]["raw"].shape[1] == 20


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"until": "done"}, ValueError, "until"),
        ({"hand": "middle"}, ValueError, "hand"),
        ({"format": "mp4"}, ValueError, "format"),
        ({"start": 1.5}, TypeError, "start"),
        ({"grasp": "auto"}, ValueError, "object-track"),
        ({"windows": 3, "window_frames": 20}, ValueError, "windows"),
        ({"fps": -1.0, "format": "csv"}, ValueError, "--fps"),
        ({"start": "2000"}, ValueError, "holds no frame"),
        ({"smooth": -1.0}, ValueError, "smooth"),
    ],
)
def test_bad_arguments_raise_naming_them(kwargs, error, message):
    with pytest.raises(error, match=message):
        vgrasp.reconstruct(ROOT / "assets" / "motions" / "pinch.keypoints.json", **kwargs)


def test_bad_files_are_named(tmp_path):
    missing = tmp_path / "none.json"
    with pytest.raises(ValueError, match="no such file"):
        vgrasp.reconstruct(missing)
    bad = tmp_path / "bad.csv"
    bad.write_text("1,2,3\n")
    with pytest.raises(ValueError, match="bad.csv"):
        vgrasp.reconstruct(bad)
    video = tmp_path / "clip.mp4"
    video.write_bytes(b"not read")
    with pytest.raises(ValueError, match="pose"):
        vgrasp.reconstruct(video)
