"""Counter-based random numbers keyed by (seed, generation, individual, gene, purpose).

Why: `ti.random` gives different streams on one thread than on two, so runs would not repeat.
A stateless hash of the key gives the same number wherever and in whatever order it is drawn,
and has a NumPy twin here so every GA operator can be checked exactly against plain Python.

The Taichi functions and their NumPy twins (`np_*`) return identical integers for the same key;
floats agree to within float32 rounding (exactly, unless the compiler fuses a multiply-add).
"""

from __future__ import annotations

import numpy as np
import taichi as ti

# What a number is for: part of the key, so two uses never share a stream.
PARENT_A = 1
TOURNAMENT = 2
ELITIST_A = 3
ELITIST_B = 4
ROULETTE_A = 5
ROULETTE_B = 6
CROSS = 7
MUTATE_DRAW = 8
MUTATE_SIZE = 9
INIT = 10
RESET = 11
BENCH = 12

_GOLDEN = 0x9E3779B9
_M1 = 0x7FEB352D
_M2 = 0x846CA68B
_SECOND = 0x68BC21EB
_INV_2_24 = 1.0 / 16777216.0


# ---------------------------------------------------------------- Taichi


@ti.func
def _mix(x):
    """Chris Wellons' lowbias32 finaliser: a full-avalanche 32-bit permutation."""
    x ^= x >> ti.u32(16)
    x *= ti.u32(_M1)
    x ^= x >> ti.u32(15)
    x *= ti.u32(_M2)
    x ^= x >> ti.u32(16)
    return x


@ti.func
def hash_u32(seed, gen, ind, gene, purpose):
    """The 32-bit hash of one key; arguments are non-negative integers below 2^32."""
    h = _mix(ti.cast(purpose, ti.u32) * ti.u32(_GOLDEN) + ti.cast(seed, ti.u32))
    h = _mix(h ^ ti.cast(gen, ti.u32))
    h = _mix(h + ti.cast(ind, ti.u32) * ti.u32(_GOLDEN))
    h = _mix(h ^ ti.cast(gene, ti.u32))
    return h


@ti.func
def _to_unit(h):
    return ti.cast(h >> ti.u32(8), ti.f32) * ti.f32(_INV_2_24)


@ti.func
def uniform(seed, gen, ind, gene, purpose):
    """A float32 uniform in [0, 1)."""
    return _to_unit(hash_u32(seed, gen, ind, gene, purpose))


@ti.func
def randint(n, seed, gen, ind, gene, purpose):
    """An integer uniform in [0, n) (n below 2^31; modulo bias under 2^-12 for n <= 2^20)."""
    return ti.cast(hash_u32(seed, gen, ind, gene, purpose) % ti.cast(n, ti.u32), ti.i32)


@ti.func
def normal(seed, gen, ind, gene, purpose):
    """A standard normal via Box-Muller on two uniforms derived from one key."""
    h = hash_u32(seed, gen, ind, gene, purpose)
    u1 = 1.0 - _to_unit(h)  # (0, 1]: log stays finite
    u2 = _to_unit(_mix(h ^ ti.u32(_SECOND)))
    return ti.sqrt(-2.0 * ti.log(u1)) * ti.cos(ti.f32(2.0 * np.pi) * u2)


# ---------------------------------------------------------------- NumPy twin


def _np_mix(x: np.ndarray) -> np.ndarray:
    x = x ^ (x >> np.uint32(16))
    x = x * np.uint32(_M1)
    x = x ^ (x >> np.uint32(15))
    x = x * np.uint32(_M2)
    x = x ^ (x >> np.uint32(16))
    return x


def _u32(v) -> np.ndarray:
    return np.asarray(v, dtype=np.int64).astype(np.uint32)


def np_hash_u32(seed, gen, ind, gene, purpose) -> np.ndarray:
    """NumPy twin of `hash_u32`; arguments broadcast."""
    with np.errstate(over="ignore"):
        h = _np_mix(_u32(purpose) * np.uint32(_GOLDEN) + _u32(seed))
        h = _np_mix(h ^ _u32(gen))
        h = _np_mix(h + _u32(ind) * np.uint32(_GOLDEN))
        h = _np_mix(h ^ _u32(gene))
    return h


def _np_to_unit(h: np.ndarray) -> np.ndarray:
    return (h >> np.uint32(8)).astype(np.float32) * np.float32(_INV_2_24)


def np_uniform(seed, gen, ind, gene, purpose) -> np.ndarray:
    return _np_to_unit(np_hash_u32(seed, gen, ind, gene, purpose))


def np_randint(n, seed, gen, ind, gene, purpose) -> np.ndarray:
    return (np_hash_u32(seed, gen, ind, gene, purpose) % _u32(n)).astype(np.int32)


def np_normal(seed, gen, ind, gene, purpose) -> np.ndarray:
    h = np_hash_u32(seed, gen, ind, gene, purpose)
    u1 = np.float32(1.0) - _np_to_unit(h)
    with np.errstate(over="ignore"):
        u2 = _np_to_unit(_np_mix(h ^ np.uint32(_SECOND)))
    return (np.sqrt(np.float32(-2.0) * np.log(u1)) * np.cos(np.float32(2.0 * np.pi) * u2)).astype(np.float32)
