"""vgrasp: the grasp environment of the vgrasp project, for Gymnasium.

``vgrasp.GraspEnv`` is a ``gymnasium.Env`` and ``vgrasp.GraspVectorEnv`` a
``gymnasium.vector.VectorEnv`` over the project's Rust environment (rapier3d physics, the
observation of Eq. 4-6 and the reward of Eq. 7-17 of Wu et al.). Importing the package registers
``vgrasp/Grasp-v0``::

    import gymnasium as gym
    import vgrasp

    env = gym.make("vgrasp/Grasp-v0", object="sphere", lambda_range=(0.5, 1.0))
    envs = gym.make_vec("vgrasp/Grasp-v0", num_envs=64, vectorization_mode="vector_entry_point")

``vgrasp.evaluate(policy, object="sphere", lambda_=0.75, episodes=10, ...)`` plays episodes with
any callable from an observation to actions in [-1, 1] and returns what ``vgrasp eval --json``
prints (``policy=None``: the no-learning baseline; ``compare_baseline=True`` adds it beside).

``vgrasp.reconstruct(path, ...)`` turns a recording (keypoints JSON, BVH or CSV) into the
reference motion as ``vgrasp reconstruct`` does and returns every stage as numpy arrays;
``vgrasp.policy.load_policy("policy.json")`` gives a trained policy as a ``torch.nn.Module`` and
``vgrasp.policy.export_onnx`` writes it as ONNX (``python -m vgrasp export-policy``).
"""

from vgrasp._vgrasp import __version__, action_names, evaluate, reconstruct, reward_term_names, rollout
from vgrasp.env import GraspEnv, GraspVectorEnv

__all__ = [
    "GraspEnv",
    "GraspVectorEnv",
    "__version__",
    "action_names",
    "evaluate",
    "reconstruct",
    "register_envs",
    "reward_term_names",
    "rollout",
]

ENV_ID = "vgrasp/Grasp-v0"


def register_envs() -> None:
    """Registers ``vgrasp/Grasp-v0`` with Gymnasium (done on import; repeating it is harmless)."""
    import gymnasium

    if ENV_ID in gymnasium.registry:
        return
    gymnasium.register(
        id=ENV_ID,
        entry_point="vgrasp.env:GraspEnv",
        vector_entry_point="vgrasp.env:GraspVectorEnv",
    )


register_envs()
