"""Policy and value networks (flax.linen), feed-forward or recurrent, with one calling convention.

Every network is called as ``net.apply(params, hidden, x, done)`` with
time-major inputs ``x [T, B, ...]`` and ``done [T, B]`` (true where a new
episode starts at that step) and returns ``(hidden, output)``. Recurrent
networks reset their GRU state where ``done`` is true; feed-forward ones carry a
dummy hidden state of width 1 so that algorithms need not branch on the kind.

* :class:`Actor` outputs a ``distrax`` distribution: ``Categorical`` (masked by
  legal actions) for discrete spaces, ``MultivariateNormalDiag`` with a learned
  state-independent log-std for continuous ones.
* :class:`Critic` outputs a value ``[T, B]``.
* :class:`EntityEncoder` (Global Entity Encoder) turns an observation of an ego
  robot and a variable set of other robots into a fixed-length feature; actors
  and critics use it when given the env's ``entity_view``.
* :class:`QNetwork` (VDN) outputs per-action values, optionally one head per
  teammate (SemDiv's multi-head agent, heads selected by index).
"""

from __future__ import annotations

from typing import Callable, Sequence

import distrax
import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

ACTIVATIONS: dict[str, Callable] = {"relu": nn.relu, "tanh": nn.tanh, "elu": nn.elu, "gelu": nn.gelu}


def activation(name: str) -> Callable:
    if name not in ACTIVATIONS:
        raise ValueError(f"unknown activation {name!r}; choose one of {', '.join(ACTIVATIONS)}")
    return ACTIVATIONS[name]


def orthogonal(scale: float = 1.0) -> Callable:
    """Orthogonal initialiser whose QR is never batched.

    Training runs are ``vmap``-ped over seeds (and agents), which turns flax's orthogonal
    initialiser into batched LAPACK QR calls; on a CPU with few cores, two of those running at
    once can deadlock jaxlib's intra-op thread pool (seen on 2-core CI machines: a test that
    never finished). ``sequential_vmap`` computes one matrix at a time instead: same values,
    and it only runs at init.
    """
    base = nn.initializers.orthogonal(scale)

    def init(key, shape, dtype=jnp.float32):
        @jax.custom_batching.sequential_vmap
        def one(k):
            return base(k, shape, dtype)

        return one(key)

    return init


def dense(features: int, scale: float = np.sqrt(2)) -> nn.Dense:
    return nn.Dense(features, kernel_init=orthogonal(scale), bias_init=nn.initializers.zeros)


class MLP(nn.Module):
    hidden: Sequence[int]
    activation: str = "relu"
    activate_last: bool = True

    @nn.compact
    def __call__(self, x):
        act = activation(self.activation)
        for i, width in enumerate(self.hidden):
            x = dense(width)(x)
            if self.activate_last or i < len(self.hidden) - 1:
                x = act(x)
        return x


class ScannedGRU(nn.Module):
    """A GRU scanned over time; the carry is reset to zeros where ``done`` is true."""

    features: int

    @nn.compact
    def __call__(self, hidden, x, done):
        def step(cell, carry, inputs):
            x_t, done_t = inputs
            carry = jnp.where(done_t[:, None], jnp.zeros_like(carry), carry)
            carry, y = cell(carry, x_t)
            return carry, y

        scan = nn.scan(step, variable_broadcast="params", split_rngs={"params": False}, in_axes=0, out_axes=0)
        return scan(nn.GRUCell(self.features, recurrent_kernel_init=orthogonal()), hidden, (x, done))

    @staticmethod
    def initial_state(batch: int, features: int):
        return jnp.zeros((batch, features), jnp.float32)


class EntityEncoder(nn.Module):
    """Global Entity Encoder (MARLadona / TRAPS): permutation- and count-invariant features.

    ``entity_view(x) -> (ego [..., d_ego], entities [..., K, d_ent], mask [..., K])``
    splits a flat observation. A shared MLP encodes every (entity, ego) pair,
    a masked max-pool over the K entities gives a fixed-length feature, and the
    output is ``concat(ego, pooled)``. With no entity present the pool is 0.
    The same parameters therefore serve any number of robots (1v1 to 3v3 and
    beyond) and any order of them.
    """

    entity_view: Callable
    hidden: Sequence[int] = (128, 128)
    activation: str = "elu"

    @nn.compact
    def __call__(self, x):
        ego, entities, mask = self.entity_view(x)
        pairs = jnp.concatenate([entities, jnp.broadcast_to(ego[..., None, :], entities.shape[:-1] + ego.shape[-1:])], -1)
        encoded = MLP(self.hidden, self.activation)(pairs)  # [..., K, H]
        mask = mask.astype(bool)[..., None]
        pooled = jnp.max(jnp.where(mask, encoded, -jnp.inf), axis=-2)
        pooled = jnp.where(jnp.any(mask, axis=-2), pooled, 0.0)
        return jnp.concatenate([ego, pooled], axis=-1)


class Torso(nn.Module):
    """(Entity encoder,) MLP, then (if ``recurrent``) a GRU: the shared feature extractor."""

    hidden: Sequence[int]
    activation: str
    recurrent: bool
    entity_view: Callable | None = None  # set: a Global Entity Encoder first
    entity_hidden: Sequence[int] = (128, 128)

    @nn.compact
    def __call__(self, hidden, x, done):
        if self.entity_view is not None:
            x = EntityEncoder(self.entity_view, self.entity_hidden, self.activation)(x)
        x = MLP(self.hidden, self.activation)(x)
        if self.recurrent:
            hidden, x = ScannedGRU(self.hidden[-1])(hidden, x, done)
        return hidden, x


def initial_hidden(recurrent: bool, batch: int, width: int):
    return ScannedGRU.initial_state(batch, width if recurrent else 1)


class Actor(nn.Module):
    action_dim: int
    discrete: bool
    hidden: Sequence[int] = (64, 64)
    activation: str = "tanh"
    recurrent: bool = False
    entity_view: Callable | None = None

    @nn.compact
    def __call__(self, hidden, x, done, avail=None):
        hidden, z = Torso(self.hidden, self.activation, self.recurrent, self.entity_view)(hidden, x, done)
        out = dense(self.action_dim, scale=0.01)(z)
        if self.discrete:
            if avail is not None:
                out = jnp.where(avail, out, -1e9)
            return hidden, distrax.Categorical(logits=out)
        log_std = self.param("log_std", nn.initializers.zeros, (self.action_dim,))
        return hidden, distrax.MultivariateNormalDiag(out, jnp.exp(log_std))


class Critic(nn.Module):
    hidden: Sequence[int] = (64, 64)
    activation: str = "tanh"
    recurrent: bool = False
    entity_view: Callable | None = None

    @nn.compact
    def __call__(self, hidden, x, done):
        hidden, z = Torso(self.hidden, self.activation, self.recurrent, self.entity_view)(hidden, x, done)
        return hidden, dense(1, scale=1.0)(z)[..., 0]


class QNetwork(nn.Module):
    """PyMARL-style agent: MLP feature extractor + GRU, then ``num_heads`` MLP heads of Q-values.

    ``head`` (int array broadcastable to the batch) picks the head per sample;
    ``head=None`` returns all heads ``[..., num_heads, action_dim]``.
    """

    action_dim: int
    hidden: Sequence[int] = (64, 64, 64)
    head_hidden: Sequence[int] = (64, 64)
    num_heads: int = 1
    activation: str = "relu"

    def setup(self):
        self.torso = Torso(self.hidden, self.activation, recurrent=True)
        self.heads = [
            nn.Sequential([MLP(self.head_hidden, self.activation), dense(self.action_dim, scale=1.0)])
            for _ in range(self.num_heads)
        ]

    def features(self, hidden, x, done):
        return self.torso(hidden, x, done)

    def __call__(self, hidden, x, done, head=None):
        hidden, z = self.torso(hidden, x, done)
        q = jnp.stack([h(z) for h in self.heads], axis=-2)  # [..., heads, actions]
        if head is None:
            return hidden, q
        head = jnp.broadcast_to(jnp.asarray(head), q.shape[:-2])
        return hidden, jnp.take_along_axis(q, head[..., None, None], axis=-2)[..., 0, :]
