"""Trained vgrasp policies for other tools: PyTorch modules and ONNX files.

A ``policy.json`` written by ``vgrasp train`` (format ``vg-ppo-checkpoint``) holds the actor and
critic MLPs, the state-independent log-std and the frozen observation statistics. This module
reads it without the Rust package's help, so that a policy trained by vgrasp runs wherever
PyTorch or ONNX runs (Unity Sentis, the paper's engine, runs ONNX)::

    import vgrasp.policy

    actor = vgrasp.policy.load_policy("runs/x/policy.json")  # a torch.nn.Module
    action = actor(torch.as_tensor(obs))                      # deterministic action in [-1, 1]
    vgrasp.policy.export_onnx("runs/x/policy.json", "policy.onnx")

Both compute what ``vg_ppo::Policy::act_deterministic`` computes: the raw observation is
normalised with the frozen statistics, ``clamp((obs - mean) / sqrt(var + 1e-8), -clip, clip)``
in float64 then cast to float32, run through the actor MLP in float32, and clipped to [-1, 1]
when the checkpoint says ``clip-actions``. ``torch`` and ``onnx`` are imported only when used:
the environment side of the package needs neither.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Checkpoint", "PolicyFormatError", "export_onnx", "load_policy", "read_checkpoint"]

FORMAT = "vg-ppo-checkpoint"
VERSION = 1
# `vg_ppo::normalize::NORM_EPS`: the variance floor of the observation normaliser.
NORM_EPS = 1e-8
_ACTIVATIONS = ("tanh", "sigmoid", "relu")


class PolicyFormatError(ValueError):
    """A policy file that is not a readable ``vg-ppo-checkpoint``; the message names the file."""


@dataclass(frozen=True)
class Checkpoint:
    """The parts of a ``policy.json`` that inference needs, as numpy arrays.

    ``actor`` is a list of ``(weight [out, in], bias [out])`` pairs, input layer first;
    ``obs_mean`` and ``obs_var`` are the frozen observation statistics (float64).
    """

    path: str
    obs_dim: int
    action_dim: int
    activation: str
    normalize_obs: bool
    clip_obs: float
    clip_actions: bool
    actor: list[tuple[np.ndarray, np.ndarray]]
    log_std: np.ndarray
    obs_mean: np.ndarray
    obs_var: np.ndarray
    metadata: Mapping[str, Any] | None


def _fail(path: str, what: str) -> PolicyFormatError:
    return PolicyFormatError(f"{path}: {what}")


def read_checkpoint(path: str | os.PathLike[str]) -> Checkpoint:
    """Reads and checks ``path``; raises :class:`PolicyFormatError` naming the file and the field."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            doc = json.load(f)
    except OSError as e:
        raise _fail(path, f"cannot read the policy file ({e.strerror or e})") from e
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise _fail(path, f"not JSON ({e})") from e
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise _fail(path, f"not a {FORMAT} file (format = {doc.get('format') if isinstance(doc, dict) else None!r})")
    if doc.get("version") != VERSION:
        raise _fail(path, f"checkpoint version {doc.get('version')!r}; this package reads version {VERSION}")
    try:
        obs_dim = int(doc["obs-dim"])
        action_dim = int(doc["action-dim"])
        config = doc["config"]
        tensors = {t["name"]: t for t in doc["tensors"]}
        rms = doc["obs-rms"]
    except (KeyError, TypeError, ValueError) as e:
        raise _fail(path, f"missing or malformed field {e}") from e

    def tensor(name: str, shape: tuple[int, ...]) -> np.ndarray:
        t = tensors.get(name)
        if t is None:
            raise _fail(path, f"tensor {name!r} is missing")
        data = np.asarray(t.get("data", []), dtype=np.float32)
        if tuple(t.get("shape", ())) != shape or data.size != int(np.prod(shape)):
            raise _fail(path, f"tensor {name!r} has shape {t.get('shape')} with {data.size} values; expected {list(shape)}")
        if not np.all(np.isfinite(data)):
            raise _fail(path, f"tensor {name!r} holds a non-finite value")
        return data.reshape(shape)

    hidden = [int(h) for h in config.get("hidden-sizes", [])]
    widths = [obs_dim, *hidden, action_dim]
    actor = [
        (tensor(f"actor.{k}.weight", (widths[k + 1], widths[k])), tensor(f"actor.{k}.bias", (widths[k + 1],)))
        for k in range(len(widths) - 1)
    ]
    activation = config.get("activation", "tanh")
    if activation not in _ACTIVATIONS:
        raise _fail(path, f"config.activation = {activation!r}; expected one of {', '.join(_ACTIVATIONS)}")
    mean = np.asarray(rms.get("mean", []), dtype=np.float64)
    var = np.asarray(rms.get("var", []), dtype=np.float64)
    if mean.shape != (obs_dim,) or var.shape != (obs_dim,):
        raise _fail(path, f"obs-rms has {mean.size} means and {var.size} variances; expected {obs_dim} of each")
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var)) and np.all(var >= 0)):
        raise _fail(path, "obs-rms holds a non-finite mean or a negative variance")
    return Checkpoint(
        path=path,
        obs_dim=obs_dim,
        action_dim=action_dim,
        activation=activation,
        normalize_obs=bool(config.get("normalize-obs", True)),
        clip_obs=float(config.get("clip-obs", 10.0)),
        clip_actions=bool(config.get("clip-actions", True)),
        actor=actor,
        log_std=tensor("actor_log_std", (action_dim,)),
        obs_mean=mean,
        obs_var=var,
        metadata=doc.get("metadata"),
    )


def _checkpoint(policy: str | os.PathLike[str] | Checkpoint) -> Checkpoint:
    return policy if isinstance(policy, Checkpoint) else read_checkpoint(policy)


def load_policy(policy: str | os.PathLike[str] | Checkpoint):  # -> torch.nn.Module
    """The deterministic actor of a ``policy.json`` as a ``torch.nn.Module``.

    ``module(obs)`` takes raw observations ``[batch, obs_dim]`` (or one ``[obs_dim]`` row) and
    returns float32 actions in [-1, 1], as the Rust policy does for evaluation. The module also
    carries ``actor`` (the ``nn.Sequential`` MLP, on normalised observations), ``log_std``,
    ``obs_mean``, ``obs_std`` and ``metadata`` (the env settings and reference digest the policy
    was trained with).
    """
    import torch
    from torch import nn

    ck = _checkpoint(policy)
    act = {"tanh": nn.Tanh, "sigmoid": nn.Sigmoid, "relu": nn.ReLU}[ck.activation]
    layers: list[nn.Module] = []
    for k, (w, b) in enumerate(ck.actor):
        lin = nn.Linear(w.shape[1], w.shape[0])
        with torch.no_grad():
            lin.weight.copy_(torch.from_numpy(w))
            lin.bias.copy_(torch.from_numpy(b))
        layers.append(lin)
        if k + 1 < len(ck.actor):
            layers.append(act())

    class VgraspPolicy(nn.Module):
        """The deterministic vgrasp actor: normalise, MLP, clip."""

        def __init__(self) -> None:
            super().__init__()
            self.actor = nn.Sequential(*layers)
            self.log_std = nn.Parameter(torch.from_numpy(ck.log_std.copy()), requires_grad=False)
            self.register_buffer("obs_mean", torch.from_numpy(ck.obs_mean.copy()))
            self.register_buffer("obs_std", torch.from_numpy(np.sqrt(ck.obs_var + NORM_EPS)))
            self.normalize_obs = ck.normalize_obs
            self.clip_obs = ck.clip_obs
            self.clip_actions = ck.clip_actions
            self.obs_dim = ck.obs_dim
            self.action_dim = ck.action_dim
            self.metadata = ck.metadata

        def normalize(self, obs: torch.Tensor) -> torch.Tensor:
            """Raw observations to what the MLP sees (float64 arithmetic, as in Rust)."""
            if not self.normalize_obs:
                return obs.to(torch.float32)
            z = (obs.to(torch.float64) - self.obs_mean) / self.obs_std
            return z.clamp(-self.clip_obs, self.clip_obs).to(torch.float32)

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            if obs.shape[-1] != self.obs_dim:
                raise ValueError(f"obs: last dimension is {obs.shape[-1]}; this policy takes {self.obs_dim}")
            a = self.actor(self.normalize(obs))
            return a.clamp(-1.0, 1.0) if self.clip_actions else a

    return VgraspPolicy().eval()


def export_onnx(
    policy: str | os.PathLike[str] | Checkpoint,
    out: str | os.PathLike[str],
    *,
    opset: int = 17,
) -> str:
    """Writes the deterministic actor of ``policy`` as an ONNX model to ``out`` and returns the path.

    The graph has one input ``obs`` (float32 ``[batch, obs_dim]``, raw observations) and one
    output ``action`` (float32 ``[batch, action_dim]``): normalisation with the frozen statistics,
    the MLP (``Gemm`` with the activation between layers) and the clip, the same arithmetic as
    :func:`load_policy` (normalisation in float64, the MLP in float32). It is built with the
    ``onnx`` package's helpers and checked with ``onnx.checker``; the file is written to a
    temporary name and renamed, so a failed export leaves nothing behind.
    """
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    ck = _checkpoint(policy)
    out = os.fspath(out)
    inits = []
    nodes = []

    def const(name: str, value: np.ndarray) -> str:
        inits.append(numpy_helper.from_array(np.ascontiguousarray(value), name))
        return name

    x = "obs"
    if ck.normalize_obs:
        # In float64 and as a division, exactly as the Rust normaliser computes it.
        mean = const("obs_mean", ck.obs_mean)
        std = const("obs_std", np.sqrt(ck.obs_var + NORM_EPS))
        lo = const("clip_obs_lo", np.array(-ck.clip_obs, dtype=np.float64))
        hi = const("clip_obs_hi", np.array(ck.clip_obs, dtype=np.float64))
        nodes.append(helper.make_node("Cast", [x], ["obs_f64"], to=TensorProto.DOUBLE))
        nodes.append(helper.make_node("Sub", ["obs_f64", mean], ["obs_centered"]))
        nodes.append(helper.make_node("Div", ["obs_centered", std], ["obs_scaled"]))
        nodes.append(helper.make_node("Clip", ["obs_scaled", lo, hi], ["obs_clipped"]))
        nodes.append(helper.make_node("Cast", ["obs_clipped"], ["obs_norm"], to=TensorProto.FLOAT))
        x = "obs_norm"
    op = {"tanh": "Tanh", "sigmoid": "Sigmoid", "relu": "Relu"}[ck.activation]
    for k, (w, b) in enumerate(ck.actor):
        y = f"actor_{k}"
        nodes.append(
            helper.make_node("Gemm", [x, const(f"actor.{k}.weight", w), const(f"actor.{k}.bias", b)], [y], transB=1)
        )
        x = y
        if k + 1 < len(ck.actor):
            nodes.append(helper.make_node(op, [x], [f"{y}_act"]))
            x = f"{y}_act"
    if ck.clip_actions:
        lo = const("clip_action_lo", np.array(-1.0, dtype=np.float32))
        hi = const("clip_action_hi", np.array(1.0, dtype=np.float32))
        nodes.append(helper.make_node("Clip", [x, lo, hi], ["action"]))
    else:
        nodes.append(helper.make_node("Identity", [x], ["action"]))
    graph = helper.make_graph(
        nodes,
        "vgrasp_policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", ck.obs_dim])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", ck.action_dim])],
        initializer=inits,
    )
    model = helper.make_model(graph, producer_name="vgrasp", opset_imports=[helper.make_opsetid("", opset)])
    meta = {"source": os.path.basename(ck.path)}
    if ck.metadata:
        meta["vgrasp-metadata"] = json.dumps(ck.metadata, sort_keys=True)
    helper.set_model_props(model, meta)
    onnx.checker.check_model(model, full_check=True)
    tmp = f"{out}.tmp{os.getpid()}"
    try:
        onnx.save_model(model, tmp)
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return out
