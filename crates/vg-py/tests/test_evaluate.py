"""vgrasp.evaluate: vg-train's evaluation driven by a Python callable."""

import numpy as np
import pytest

import vgrasp

FEW = dict(object="sphere", lambda_=0.75, episodes=2, seed=1000)


def test_zero_actions_are_the_baseline_and_the_difference_is_zero():
    # the bundled settings act in the residual mode: zero actions leave the feedforward alone
    base = vgrasp.evaluate(None, **FEW)
    assert base["policy"].startswith("baseline")
    assert base["episodes"] == 2 and len(base["per_episode"]) == 2
    assert 0.0 <= base["grasp_rate"] <= 1.0
    assert (base["eta"] is None) == (base["grasp_rate"] == 0.0)

    calls = []

    def zero(obs):
        assert obs.dtype == np.float32 and obs.shape == (199,)
        calls.append(1)
        return np.zeros(20, dtype=np.float32)

    ours = vgrasp.evaluate(zero, compare_baseline=True, **FEW)
    assert ours["policy"].endswith("zero")
    steps = vgrasp.GraspEnv().episode_steps
    assert len(calls) == 2 * steps, "one call per control step"
    for key in ("sim", "eta", "grasp_rate", "hold_success", "max_penetration_mm"):
        assert ours[key] == base[key], key
    assert ours["baseline"]["sim"] == base["sim"]
    assert ours["vs_baseline"]["sim"] == 0.0


def test_a_controller_changes_the_outcome():
    base = vgrasp.evaluate(None, **FEW)
    opened = vgrasp.evaluate(lambda obs: -np.ones(20, dtype=np.float32), **FEW)
    # opening every joint at full speed against the feedforward tracks the reference worse
    assert opened["sim"] < base["sim"] - 0.05, (opened["sim"], base["sim"])


def test_errors_name_the_argument_and_keep_the_callables_exception():
    with pytest.raises(ValueError, match="episodes"):
        vgrasp.evaluate(None, episodes=0)
    with pytest.raises(ValueError, match="object"):
        vgrasp.evaluate(None, object="teapot")
    with pytest.raises(ValueError, match="lambda_"):
        vgrasp.evaluate(None, lambda_=-1.0)
    with pytest.raises(ValueError, match="controller gave 3 actions"):
        vgrasp.evaluate(lambda obs: [0.0, 0.0, 0.0], **FEW)

    class Broken(Exception):
        pass

    def broken(obs):
        raise Broken("from the policy")

    with pytest.raises(Broken, match="from the policy"):
        vgrasp.evaluate(broken, **FEW)
    with pytest.raises(ValueError, match="NaN"):
        vgrasp.evaluate(lambda obs: np.full(20, np.nan, dtype=np.float32), **FEW)
