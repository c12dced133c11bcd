"""Counter-based random numbers for the kernels (Numba, no hidden state).

Every random number of a run is a pure function of ``(seed, stream, step,
index)``:

* ``key = stream_key(seed, stream, step)`` hashes the first three with the
  SplitMix64 finaliser (``mix64``), one full mix per input;
* the ``index``-th uniform of that key is ``unit(mix64(key + (index + 1) G))``
  with ``G`` the 64-bit golden ratio, i.e. the SplitMix64 sequence that starts
  at ``key``; ``unit`` keeps the top 52 bits, giving a double in [0, 1) on
  the grid ``k 2**-52``.

So the noise of particle ``id`` at step ``t`` does not depend on how the run
is chunked, on the order particles are stored in, or on anything that would
have to be checkpointed, and a test oracle can be fed exactly the same noise
(:func:`uniforms`).

Streams
-------
``STREAM_INIT``     initial condition: step 0 = x, 1 = y, 2 = heading, index = particle id
``STREAM_NOISE``    angular noise xi of particle ``id`` at ``step``
``STREAM_PERTURB``  leader perturbation at ``step``: index 0 = Delta, 1 = new leader (switching)
"""

from __future__ import annotations

import numpy as np
from numba import njit

GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S12 = np.uint64(12)
_ONE = np.uint64(1)
_EXP_ONE = np.uint64(0x3FF0000000000000)  # exponent bits of 1.0
_TWO_M52 = 1.0 / 4503599627370496.0  # 2**-52

STREAM_INIT = 1
STREAM_NOISE = 2
STREAM_PERTURB = 3


@njit(cache=True, inline="always")
def mix64(z):
    """SplitMix64 finaliser: a bijective avalanche hash of a uint64."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True, inline="always")
def stream_key(seed, stream, step):
    """Key of the random sequence for ``(seed, stream, step)`` (all non-negative ints)."""
    k = mix64(np.uint64(seed) + GOLDEN)
    k = mix64(k + np.uint64(stream) * GOLDEN)
    return mix64(k + np.uint64(step) * GOLDEN)


@njit(cache=True, inline="always")
def uniform_bits(key, index):
    """IEEE bits of ``1 + u`` for the ``index``-th uniform ``u`` of ``key`` (a double in [1, 2)).

    ``u`` has 52 random bits; viewing an array of these as float64 and
    subtracting 1 gives exactly :func:`uniform`, in a loop the compiler can
    vectorise.
    """
    z = mix64(key + (np.uint64(index) + _ONE) * GOLDEN)
    return (z >> _S12) | _EXP_ONE


@njit(cache=True, inline="always")
def uniform(key, index):
    """The ``index``-th double in [0, 1) of the sequence ``key`` (52 random bits)."""
    z = mix64(key + (np.uint64(index) + _ONE) * GOLDEN)
    return np.float64(z >> _S12) * _TWO_M52


@njit(cache=True)
def _fill_uniforms(seed, stream, step, out):
    key = stream_key(seed, stream, step)
    for i in range(out.shape[0]):
        out[i] = uniform(key, i)


def uniforms(seed: int, stream: int, step: int, n: int) -> np.ndarray:
    """The first ``n`` uniforms of ``(seed, stream, step)``, exactly as the kernels draw them.

    Parameters
    ----------
    seed, stream, step
        Non-negative integers (< 2**63).
    n
        Number of values (indices 0 .. n-1).

    Returns
    -------
    numpy.ndarray
        float64 values in [0, 1).
    """
    for name, value in (("seed", seed), ("stream", stream), ("step", step), ("n", n)):
        if not 0 <= int(value) < 2**63:
            raise ValueError(f"{name} must lie in [0, 2**63), got {value!r}")
    out = np.empty(int(n), dtype=np.float64)
    _fill_uniforms(int(seed), int(stream), int(step), out)
    return out
