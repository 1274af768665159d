"""The deterministic action of a trained SB3 policy in numpy: the same network, no torch call.

`RLPolicy.act` runs once per control step for one to eight drones; SB3's ``predict`` spends
most of its time around the network (tensor conversion, no-grad contexts, space checks), not
in it. `NumpyActor` holds the actor's weights as float32 arrays and evaluates, for a batch of
normalised observations (N, size):

- PPO (`ActorCriticPolicy`): ``action_net(mlp_extractor.policy_net(obs))``, the Gaussian's
  mean, which ``predict(deterministic=True)`` returns;
- SAC (`SACPolicy`): ``tanh(mu(latent_pi(obs)))``, the squashed mean (the action space is the
  normalised box [-1, 1], so no rescaling follows).

`NumpyActor.of` returns None for anything else (another architecture or activation), and the
caller keeps SB3's ``predict``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.sac.policies import SACPolicy

Layer = Callable[[np.ndarray], np.ndarray]


def _affine(weight: np.ndarray, bias: np.ndarray) -> Layer:
    """x -> x W + b for a Linear layer's transposed weight W and bias b."""
    return lambda x: x @ weight + bias


def _layers(modules: Sequence[torch.nn.Module]) -> list[Layer] | None:
    """Each module as a numpy function (Linear, Tanh, ReLU; Flatten of a vector); None when
    one is of another kind."""
    layers: list[Layer] = []
    for module in modules:
        if isinstance(module, torch.nn.Linear):
            weight = module.weight.detach().numpy().astype(np.float32).T.copy()
            bias = module.bias.detach().numpy().astype(np.float32).copy()
            layers.append(_affine(weight, bias))
        elif isinstance(module, torch.nn.Tanh):
            layers.append(np.tanh)
        elif isinstance(module, torch.nn.ReLU):
            layers.append(lambda x: np.maximum(x, 0.0))
        elif isinstance(module, (torch.nn.Flatten, torch.nn.Identity)):
            continue
        else:
            return None
    return layers


def _flat(module: torch.nn.Module) -> list[torch.nn.Module]:
    """The leaf modules of `module` in order (SB3's FlattenExtractor is its nn.Flatten; a
    Sequential its layers)."""
    children = list(module.children())
    if not children:
        return [module]
    if not isinstance(module, torch.nn.Sequential) and len(children) > 1:
        return [module]  # an order that is not the call order: not ours to restate
    return [m for child in children for m in _flat(child)]


class NumpyActor:
    """A policy's deterministic action as numpy layers (see the module docstring)."""

    def __init__(self, layers: list[Layer], squash: bool) -> None:
        self.layers = layers
        self.squash = squash

    @classmethod
    def of(cls, model: BaseAlgorithm) -> NumpyActor | None:
        """The numpy actor of `model`'s policy, or None where it is not an MLP of the forms
        above."""
        policy = model.policy
        if isinstance(policy, ActorCriticPolicy):
            extractor = getattr(policy.mlp_extractor, "policy_net", None)
            if extractor is None:
                return None
            modules = [*_flat(policy.features_extractor), *_flat(extractor),
                       *_flat(policy.action_net)]
            squash = False
        elif isinstance(policy, SACPolicy):
            actor = policy.actor
            modules = [*_flat(actor.features_extractor), *_flat(actor.latent_pi),
                       *_flat(actor.mu)]
            squash = True
        else:
            return None
        layers = _layers(modules)
        return None if layers is None else cls(layers, squash)

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        """Actions (N, A) for normalised observations (N, size), float32."""
        x = np.asarray(observations, dtype=np.float32)
        for layer in self.layers:
            x = layer(x)
        return np.tanh(x) if self.squash else x
