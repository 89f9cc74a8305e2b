"""Networks and action distributions shared by every algorithm.

Policies handle ``Box`` (diagonal Gaussian, state-independent log-std) and ``Discrete``
(categorical) action spaces. Both distributions give log-probabilities (joint and per action
dimension), analytic entropy and analytic KL, so HYPO's ``log pi_b`` features and KL term exist
for both.

The Gaussian math is written out rather than taken from ``torch.distributions``: it is a few
lines, and skipping the distribution objects' argument validation is measurably faster for the
small batches of a rollout.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import gymnasium as gym
import numpy as np
import torch
from torch import nn

LOG_2PI = math.log(2.0 * math.pi)


# --------------------------------------------------------------------------------------------
# Observation normalization: part of the model, so it is saved with the weights.
class ObsNormalizer(nn.Module):
    """Running mean/variance of observations (parallel-update formula), with clipping.

    The training loop updates it between iterations, never inside one, so the log-probabilities
    stored at collection time and the ones recomputed in the update see the same statistics.
    """

    def __init__(self, shape: Sequence[int], clip: float = 10.0, enabled: bool = True, eps: float = 1e-8):
        super().__init__()
        self.register_buffer("mean", torch.zeros(tuple(shape), dtype=torch.float64))
        self.register_buffer("var", torch.ones(tuple(shape), dtype=torch.float64))
        self.register_buffer("count", torch.tensor(eps, dtype=torch.float64))
        self.clip = clip
        self.enabled = enabled
        self.eps = eps
        self._cache: tuple[torch.Tensor, torch.Tensor] | None = None

    @torch.no_grad()
    def update(self, batch: torch.Tensor | np.ndarray) -> None:
        """Fold a batch of raw observations (``[B, *shape]``) into the statistics."""
        if not self.enabled:
            return
        x = torch.as_tensor(batch, dtype=torch.float64).reshape(-1, *self.mean.shape)
        if x.shape[0] == 0:
            return
        batch_mean, batch_var, n = x.mean(0), x.var(0, unbiased=False), x.shape[0]
        delta = batch_mean - self.mean
        total = self.count + n
        new_mean = self.mean + delta * n / total
        m2 = self.var * self.count + batch_var * n + delta.pow(2) * self.count * n / total
        self.mean.copy_(new_mean)
        self.var.copy_(m2 / total)
        self.count.copy_(total)
        self._cache = None

    def _float_stats(self) -> tuple[torch.Tensor, torch.Tensor]:
        if self._cache is None:
            self._cache = (self.mean.float(), torch.sqrt(self.var + self.eps).float())
        return self._cache

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return obs
        mean, std = self._float_stats()
        return torch.clamp((obs - mean) / std, -self.clip, self.clip)

    def _load_from_state_dict(self, *args, **kwargs):  # noqa: D401 - torch hook
        self._cache = None
        super()._load_from_state_dict(*args, **kwargs)


# --------------------------------------------------------------------------------------------
def layer_init(layer: nn.Linear, gain: float = math.sqrt(2.0)) -> nn.Linear:
    """Orthogonal weights, zero bias (the PPO implementation detail CleanRL and SB3 share)."""
    nn.init.orthogonal_(layer.weight, gain)
    nn.init.zeros_(layer.bias)
    return layer


ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}
_TORCH_ACTIVATIONS = {nn.Tanh: torch.tanh, nn.ReLU: torch.relu}


class MLP(nn.Sequential):
    """An :func:`mlp`: a ``Sequential`` of ``Linear`` and activation layers (its state-dict keys) whose
    forward calls ``linear`` and the activation directly. Each submodule call costs a few microseconds of
    Python, which on a minibatch of 64 is a measurable share of the update; the arithmetic is the same
    operations on the same tensors, so the numbers are the same to the bit."""

    def __init__(self, *layers: nn.Module) -> None:
        super().__init__(*layers)
        self._steps: list | None = None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self._steps is None:
            self._steps = [(m.weight, m.bias) if isinstance(m, nn.Linear) else _TORCH_ACTIVATIONS[type(m)]
                           for m in self]
        for step in self._steps:
            x = nn.functional.linear(x, step[0], step[1]) if isinstance(step, tuple) else step(x)
        return x

    def __setstate__(self, state: dict) -> None:
        super().__setstate__(state)
        self._steps = None

    def _apply(self, fn, recurse: bool = True):  # noqa: ANN001, ANN202 - torch's signature
        self._steps = None  # .to() / .float() may replace the parameters: rebuild from the layers
        return super()._apply(fn, recurse)


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int, activation: str = "tanh", out_gain: float = 1.0) -> MLP:
    """``Linear + activation`` per hidden layer, then a linear output layer."""
    if activation not in ACTIVATIONS:
        raise ValueError(f"unknown activation {activation!r} (valid: {', '.join(ACTIVATIONS)})")
    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden:
        layers += [layer_init(nn.Linear(last, width)), ACTIVATIONS[activation]()]
        last = width
    layers.append(layer_init(nn.Linear(last, out_dim), gain=out_gain))
    return MLP(*layers)


# --------------------------------------------------------------------------------------------
# Distributions
class DiagGaussian:
    """Diagonal Gaussian with analytic log-prob, entropy and KL."""

    def __init__(self, mean: torch.Tensor, log_std: torch.Tensor):
        self.mean = mean
        self.log_std = log_std.expand_as(mean)

    @property
    def std(self) -> torch.Tensor:
        return self.log_std.exp()

    def sample(self) -> torch.Tensor:
        return self.mean + self.std * torch.randn_like(self.mean)

    def mode(self) -> torch.Tensor:
        return self.mean

    def log_prob_per_dim(self, action: torch.Tensor) -> torch.Tensor:
        """``[B, act_dim]``: the log-density of each action dimension."""
        z = (action - self.mean) / self.std
        return -0.5 * z.pow(2) - self.log_std - 0.5 * LOG_2PI

    def log_prob(self, action: torch.Tensor) -> torch.Tensor:
        """``[B]``: the joint log-density (independent dimensions)."""
        return self.log_prob_per_dim(action).sum(-1)

    def entropy_per_dim(self) -> torch.Tensor:
        return (0.5 + 0.5 * LOG_2PI + self.log_std).expand_as(self.mean)

    def entropy(self) -> torch.Tensor:
        return self.entropy_per_dim().sum(-1)

    def kl_per_dim(self, other: DiagGaussian) -> torch.Tensor:
        """``KL(self || other)`` per dimension (closed form)."""
        var_ratio = (self.log_std - other.log_std).mul(2).exp()
        mean_term = ((self.mean - other.mean) / other.std).pow(2)
        return 0.5 * (var_ratio + mean_term - 1.0) - (self.log_std - other.log_std)

    def kl(self, other: DiagGaussian) -> torch.Tensor:
        """``KL(self || other)``, summed over dimensions: ``[B]``."""
        return self.kl_per_dim(other).sum(-1)

    def detach(self) -> DiagGaussian:
        return DiagGaussian(self.mean.detach(), self.log_std.detach())

    def params(self) -> dict[str, torch.Tensor]:
        """Tensors that rebuild the distribution (stored in a rollout)."""
        return {"mean": self.mean, "log_std": self.log_std}


class CategoricalDist:
    """Categorical over ``n`` actions with analytic entropy and KL."""

    def __init__(self, logits: torch.Tensor):
        self.logits = logits - logits.logsumexp(-1, keepdim=True)  # normalized log-probs

    @property
    def probs(self) -> torch.Tensor:
        return self.logits.exp()

    def sample(self) -> torch.Tensor:
        return torch.multinomial(self.probs, 1).squeeze(-1)

    def mode(self) -> torch.Tensor:
        return self.logits.argmax(-1)

    def log_prob(self, action: torch.Tensor) -> torch.Tensor:
        return self.logits.gather(-1, action.long().reshape(-1, 1)).squeeze(-1)

    def log_prob_per_dim(self, action: torch.Tensor) -> torch.Tensor:
        """``[B, 1]``: a categorical action has one dimension."""
        return self.log_prob(action).unsqueeze(-1)

    def entropy(self) -> torch.Tensor:
        return -(self.probs * self.logits).sum(-1)

    def entropy_per_dim(self) -> torch.Tensor:
        return self.entropy().unsqueeze(-1)

    def kl(self, other: CategoricalDist) -> torch.Tensor:
        """``KL(self || other)``: ``[B]``."""
        return (self.probs * (self.logits - other.logits)).sum(-1)

    def kl_per_dim(self, other: CategoricalDist) -> torch.Tensor:
        return self.kl(other).unsqueeze(-1)

    def detach(self) -> CategoricalDist:
        return CategoricalDist(self.logits.detach())

    def params(self) -> dict[str, torch.Tensor]:
        return {"logits": self.logits}


Distribution = DiagGaussian | CategoricalDist


def distribution_from_params(params: dict[str, torch.Tensor]) -> Distribution:
    """Rebuild a distribution from :meth:`params` (e.g. stored at collection time)."""
    if "logits" in params:
        return CategoricalDist(params["logits"])
    return DiagGaussian(params["mean"], params["log_std"])


# --------------------------------------------------------------------------------------------
def space_dims(space: gym.Space) -> tuple[int, bool]:
    """``(network output size, is_discrete)`` for an action space."""
    if isinstance(space, gym.spaces.Discrete):
        return int(space.n), True
    if isinstance(space, gym.spaces.Box) and len(space.shape) == 1:
        return int(space.shape[0]), False
    raise TypeError(f"unsupported action space {space} (Box of rank 1 or Discrete)")


def action_feature_dim(space: gym.Space) -> int:
    """Size of an action as a network input: one-hot for Discrete, the vector for Box."""
    n, discrete = space_dims(space)
    return n


def action_features(action: torch.Tensor, space: gym.Space) -> torch.Tensor:
    """Actions as network inputs (one-hot for ``Discrete``)."""
    n, discrete = space_dims(space)
    if discrete:
        return nn.functional.one_hot(action.long().reshape(-1), n).float()
    return action.float()


class Actor(nn.Module):
    """Policy network: Gaussian for Box, categorical for Discrete."""

    def __init__(
        self,
        obs_dim: int,
        action_space: gym.Space,
        hidden: Sequence[int] = (64, 64),
        activation: str = "tanh",
        log_std_init: float = 0.0,
        tanh_mean: bool = False,
    ):
        super().__init__()
        self.action_space = action_space
        out_dim, self.discrete = space_dims(action_space)
        self.net = mlp(obs_dim, hidden, out_dim, activation, out_gain=0.01)
        self.tanh_mean = tanh_mean
        if not self.discrete:
            self.log_std = nn.Parameter(torch.full((out_dim,), float(log_std_init)))

    def forward(self, obs: torch.Tensor) -> Distribution:
        out = self.net(obs)
        if self.discrete:
            return CategoricalDist(out)
        if self.tanh_mean:
            out = torch.tanh(out)
        return DiagGaussian(out, self.log_std)


class Critic(nn.Module):
    """State-value network."""

    def __init__(self, obs_dim: int, hidden: Sequence[int] = (64, 64), activation: str = "tanh"):
        super().__init__()
        self.net = mlp(obs_dim, hidden, 1, activation, out_gain=1.0)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs).squeeze(-1)


def obs_dim_of(space: gym.Space) -> int:
    """Flat observation size (Box observations of any rank are flattened)."""
    if not isinstance(space, gym.spaces.Box):
        raise TypeError(f"unsupported observation space {space} (Box)")
    return int(np.prod(space.shape))


# --------------------------------------------------------------------------------------------
# Frozen numpy copies for acting. A rollout step evaluates the nets on 1-16 observations, where
# torch's per-operator overhead dominates a 64-64 MLP; the same float32 arithmetic in numpy is
# several times faster. The copies are rebuilt whenever the torch modules change (after an update).
def _relu(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, 0.0)


_NUMPY_ACTIVATIONS = {nn.Tanh: np.tanh, nn.ReLU: _relu}


class NumpyMLP:
    """A frozen float32 numpy copy of an :func:`mlp` (``Linear`` and activation layers)."""

    def __init__(self, net: nn.Sequential):
        self.layers: list = []
        for module in net:
            if isinstance(module, nn.Linear):
                weight = module.weight.detach().numpy().T.astype(np.float32)
                self.layers.append((np.ascontiguousarray(weight), module.bias.detach().numpy().astype(np.float32)))
            elif type(module) in _NUMPY_ACTIVATIONS:
                self.layers.append(_NUMPY_ACTIVATIONS[type(module)])
            else:
                raise TypeError(f"NumpyMLP cannot copy a {type(module).__name__} layer")

    def __call__(self, x: np.ndarray) -> np.ndarray:
        for layer in self.layers:
            if isinstance(layer, tuple):
                x = x @ layer[0] + layer[1]
            else:
                x = layer(x)
        return x


class NumpyActor:
    """A frozen numpy copy of an :class:`Actor`: the same distribution, sampled with a numpy RNG."""

    def __init__(self, actor: Actor):
        self.net = NumpyMLP(actor.net)
        self.discrete = actor.discrete
        self.tanh_mean = actor.tanh_mean
        if not self.discrete:
            self.log_std = actor.log_std.detach().numpy().astype(np.float32)
            self.std = np.exp(self.log_std)

    def _head(self, x: np.ndarray) -> np.ndarray:
        """Normalized log-probabilities (Discrete) or the mean (Box)."""
        out = self.net(x)
        if self.discrete:
            shifted = out - out.max(-1, keepdims=True)
            return shifted - np.log(np.exp(shifted).sum(-1, keepdims=True))
        return np.tanh(out) if self.tanh_mean else out

    def params(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """As :meth:`DiagGaussian.params` / :meth:`CategoricalDist.params`, as arrays."""
        head = self._head(x)
        if self.discrete:
            return {"logits": head}
        return {"mean": head, "log_std": np.broadcast_to(self.log_std, head.shape)}

    def act(self, x: np.ndarray, rng: np.random.Generator, deterministic: bool) -> tuple[np.ndarray, np.ndarray]:
        """``(action, joint log-prob)`` for a batch of normalized observations."""
        head = self._head(x)
        if self.discrete:
            if deterministic:
                action = head.argmax(-1)
            else:  # inverse-CDF sampling
                cdf = np.exp(head).cumsum(-1)
                u = rng.random((len(x), 1)) * cdf[:, -1:]
                action = np.minimum((cdf < u).sum(-1), head.shape[-1] - 1)
            log_prob = np.take_along_axis(head, action[:, None], -1)[:, 0]
            return action.astype(np.int64), log_prob.astype(np.float32)
        noise = np.zeros_like(head) if deterministic else rng.standard_normal(head.shape, dtype=np.float32)
        action = head + self.std * noise
        log_prob = (-0.5 * noise * noise - self.log_std - np.float32(0.5 * LOG_2PI)).sum(-1)
        return action.astype(np.float32), log_prob.astype(np.float32)


class NumpyNormalizer:
    """A frozen numpy copy of an :class:`ObsNormalizer`."""

    def __init__(self, normalizer: ObsNormalizer):
        self.enabled = normalizer.enabled
        self.clip = np.float32(normalizer.clip)
        mean, std = normalizer._float_stats()
        self.mean, self.std = mean.numpy().copy(), std.numpy().copy()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if not self.enabled:
            return obs
        return np.clip((obs - self.mean) / self.std, -self.clip, self.clip)


def discriminator_step(optimizer, loss: torch.Tensor, logits_demo: torch.Tensor,
                       logits_agent: torch.Tensor) -> dict[str, float]:
    """One optimizer step on a discriminator's loss, and its metrics: the loss and the accuracy on demo
    samples (logit > 0) and on agent samples (logit < 0) of the logits it was computed from."""
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    with torch.no_grad():
        return {"disc/loss": float(loss.detach()), "disc/acc_demo": float((logits_demo > 0).float().mean()),
                "disc/acc_agent": float((logits_agent < 0).float().mean())}
