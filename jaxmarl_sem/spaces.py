"""Observation and action spaces with jittable ``sample`` and ``contains``.

The interface mirrors gymnax / JaxMARL spaces (``Discrete.n``, ``Box.low``,
``Box.high``, ``shape``, ``dtype``) so that code written for JaxMARL reads the
same here. Spaces are plain Python objects holding static metadata; only
``sample`` and ``contains`` touch traced values.
"""

from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np


class Space:
    """Base class: a set of arrays of a fixed shape and dtype."""

    shape: tuple[int, ...]
    dtype: jnp.dtype

    def sample(self, key: jax.Array) -> jax.Array:
        raise NotImplementedError

    def contains(self, x: jax.Array) -> jax.Array:
        """Boolean scalar: whether ``x`` lies in the space (jittable)."""
        raise NotImplementedError


class Discrete(Space):
    """Integers ``0 .. n-1``."""

    def __init__(self, n: int, dtype=jnp.int32):
        if int(n) < 1:
            raise ValueError(f"Discrete space needs n >= 1, got n={n!r}")
        self.n = int(n)
        self.shape = ()
        self.dtype = jnp.dtype(dtype)

    def sample(self, key: jax.Array) -> jax.Array:
        return jax.random.randint(key, self.shape, 0, self.n).astype(self.dtype)

    def contains(self, x: jax.Array) -> jax.Array:
        x = jnp.asarray(x)
        integral = jnp.all(x == jnp.round(x))
        return jnp.logical_and(integral, jnp.logical_and(x >= 0, x < self.n)).all()

    def __repr__(self) -> str:
        return f"Discrete({self.n})"


class MultiDiscrete(Space):
    """A vector of independent categorical values, ``x[i]`` in ``0 .. nvec[i]-1``."""

    def __init__(self, nvec: Sequence[int], dtype=jnp.int32):
        self.nvec = np.asarray(nvec, dtype=np.int32)
        if self.nvec.ndim != 1 or (self.nvec < 1).any():
            raise ValueError(f"MultiDiscrete needs a 1-D vector of counts >= 1, got {nvec!r}")
        self.shape = (len(self.nvec),)
        self.dtype = jnp.dtype(dtype)

    def sample(self, key: jax.Array) -> jax.Array:
        u = jax.random.uniform(key, self.shape)
        return jnp.floor(u * jnp.asarray(self.nvec)).astype(self.dtype)

    def contains(self, x: jax.Array) -> jax.Array:
        x = jnp.asarray(x)
        ok = (x >= 0) & (x < jnp.asarray(self.nvec)) & (x == jnp.round(x))
        return jnp.logical_and(x.shape == self.shape, ok.all())

    def __repr__(self) -> str:
        return f"MultiDiscrete({self.nvec.tolist()})"


class Box(Space):
    """Real arrays with element-wise bounds ``low <= x <= high`` (bounds may be infinite)."""

    def __init__(self, low, high, shape: Sequence[int] | None = None, dtype=jnp.float32):
        if shape is None:
            shape = np.broadcast_shapes(np.shape(low), np.shape(high))
        self.shape = tuple(int(s) for s in shape)
        self.dtype = jnp.dtype(dtype)
        self.low = np.broadcast_to(np.asarray(low, dtype=self.dtype), self.shape)
        self.high = np.broadcast_to(np.asarray(high, dtype=self.dtype), self.shape)
        if (self.low > self.high).any():
            raise ValueError(f"Box needs low <= high, got low={low!r}, high={high!r}")

    def sample(self, key: jax.Array) -> jax.Array:
        # Unbounded dimensions are sampled from a unit normal, as gymnasium does.
        low, high = jnp.asarray(self.low), jnp.asarray(self.high)
        bounded = jnp.isfinite(low) & jnp.isfinite(high)
        k_u, k_n = jax.random.split(key)
        uniform = jax.random.uniform(
            k_u, self.shape, minval=jnp.where(bounded, low, 0.0), maxval=jnp.where(bounded, high, 1.0)
        )
        normal = jnp.clip(jax.random.normal(k_n, self.shape), low, high)
        return jnp.where(bounded, uniform, normal).astype(self.dtype)

    def contains(self, x: jax.Array) -> jax.Array:
        x = jnp.asarray(x)
        if x.shape != self.shape:
            return jnp.asarray(False)
        return jnp.all((x >= self.low) & (x <= self.high))

    def __repr__(self) -> str:
        return f"Box(shape={self.shape}, dtype={self.dtype.name})"


def space_size(space: Space) -> int:
    """Number of network outputs a policy needs for ``space`` (categories or dimensions)."""
    if isinstance(space, Discrete):
        return space.n
    if isinstance(space, MultiDiscrete):
        return int(space.nvec.sum())
    return int(np.prod(space.shape))
