"""Data that crosses module boundaries: what the learner sees of a transition."""

from __future__ import annotations

import jax
from flax import struct


@struct.dataclass
class Batch:
    """A sampled mini-batch with the curriculum reward already formed.

    ``reward`` is ``r_outcome + (1 - w) r_base + w r_aux`` with the *current*
    ``w`` (SPEC section 1, flexible replay buffer). ``terminated`` (float 0/1)
    stops bootstrapping; a time-limit truncation does not and is not here.
    Every field has a leading batch axis.
    """

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    terminated: jax.Array
