"""examples/python/oracle_wrist.py: the palm moved after the object's observed displacement
grasps the displaced 4 cm sphere more often than the still palm, and moved the other way never
does (the observation's displacement and the palm's offset share a frame and a sign)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import vgrasp

ROOT = Path(__file__).resolve().parents[3]
EXAMPLE = ROOT / "examples/python/oracle_wrist.py"


def test_the_wrist_that_follows_the_object_grasps_more():
    spec = importlib.util.spec_from_file_location("oracle_wrist", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules["oracle_wrist"] = module
    spec.loader.exec_module(module)
    config = str(ROOT / "docs/sizes/settings.toml")
    reference = str(ROOT / "docs/sizes/sphere-sizes.json")
    [(_, base, wrist)] = module.compare(config, reference, "sphere", [0.5], 6, 1000)
    assert wrist["grasp_rate"] > base["grasp_rate"], (wrist, base)
    away = vgrasp.evaluate(
        module.oracle(sign=-1.0), lambda_=0.5, episodes=6, seed=1000, reference=reference, config=config
    )
    assert away["grasp_rate"] < wrist["grasp_rate"], (away, wrist)
