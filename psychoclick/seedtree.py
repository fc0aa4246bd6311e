"""numpy's seed tree, compiled: ``SeedSequence`` -> ``PCG64`` -> ``Generator`` draws, bit for bit.

A study draws every trial from its own ``np.random.default_rng(SeedSequence(seed,
spawn_key=key))`` (:mod:`psychoclick.experiment.study`), and the force sensor draws each noise segment
from a child of the trial's device seed (:class:`psychoclick.device.force.SensorNoise`). Building
those objects costs ~10 us each in Python, i.e. most of a replication's time. This module
runs the same algorithms in numba on whole batches of trials, with numpy's exact integer
arithmetic, so the numbers are the ones numpy gives (``tests/test_replicate.py`` checks them
against numpy draw for draw):

* ``SeedSequence`` (O'Neill's seed_seq hash, numpy ``bit_generator.pyx``): the entropy words
  (an int as little-endian 32-bit words, zero-padded to the pool size of 4 when there is a
  spawn key, then the spawn key's words) mixed into a 4-word pool, then ``generate_state``;
* ``PCG64`` (128-bit LCG, XSL-RR output, step before output), seeded as numpy seeds it from
  ``generate_state(4, uint64)``;
* ``Generator.standard_normal`` (numpy's 256-layer ziggurat; the tables are numba's copy of
  numpy's ``ziggurat_constants.h``), ``Generator.random`` (53-bit double) and
  ``Generator.integers(2**63)`` (Lemire's bounded draw, which for the range 2^63 is exactly
  ``next_uint64 >> 1``).

A generator's state is a (4,) uint64 array [state_hi, state_lo, inc_hi, inc_lo]; the
128-bit multiply is one native 64 x 64 -> 128 bit multiply (an LLVM intrinsic).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic
from numba.np.random._constants import (
    fi_double,
    ki_double,
    wi_double,
    ziggurat_nor_inv_r,
    ziggurat_nor_r,
)

_U = np.uint64
M32 = _U(0xFFFFFFFF)
S16 = _U(16)
S32 = _U(32)
ONE = _U(1)
ZERO = _U(0)
INIT_A = _U(0x43B0D7E5)
MULT_A = _U(0x931E8875)
INIT_B = _U(0x8B51F9DD)
MULT_B = _U(0x58F38DED)
MIX_MULT_L = _U(0xCA01F9DD)
MIX_MULT_R = _U(0x4973F715)
POOL_SIZE = 4
#: PCG64's default 128-bit multiplier, high and low words
PCG_MULT_HI = _U(0x2360ED051FC65DA4)
PCG_MULT_LO = _U(0x4385DF649FCCF645)
INV_2_53 = 1.0 / 9007199254740992.0
_KI = np.ascontiguousarray(ki_double, dtype=np.uint64)
_WI = np.ascontiguousarray(wi_double, dtype=np.float64)
_FI = np.ascontiguousarray(fi_double, dtype=np.float64)
_SIGNS = np.array([1.0, -1.0])


def int_words(value: int) -> np.ndarray:
    """An int as numpy's SeedSequence reads it: little-endian 32-bit words (0 -> [0])."""
    value = int(value)
    if value < 0:
        raise ValueError(f"a seed must be >= 0 (got {value})")
    words = [value & 0xFFFFFFFF]
    value >>= 32
    while value:
        words.append(value & 0xFFFFFFFF)
        value >>= 32
    return np.array(words, dtype=np.uint64)


@nb.njit(cache=True, inline="always")
def _hashmix(value, hc):
    value ^= hc
    hc = (hc * MULT_A) & M32
    value = (value * hc) & M32
    value ^= value >> S16
    return value, hc


@nb.njit(cache=True, inline="always")
def _mix(x, y):
    r = (MIX_MULT_L * x - MIX_MULT_R * y) & M32
    return r ^ (r >> S16)


@nb.njit(cache=True)
def _pool(entropy, n):
    """SeedSequence.mix_entropy of the assembled entropy words entropy[:n]."""
    pool = np.empty(POOL_SIZE, dtype=np.uint64)
    hc = INIT_A
    for i in range(POOL_SIZE):
        pool[i], hc = _hashmix(entropy[i] if i < n else ZERO, hc)
    for i_src in range(POOL_SIZE):
        for i_dst in range(POOL_SIZE):
            if i_src != i_dst:
                h, hc = _hashmix(pool[i_src], hc)
                pool[i_dst] = _mix(pool[i_dst], h)
    for i_src in range(POOL_SIZE, n):
        for i_dst in range(POOL_SIZE):
            h, hc = _hashmix(entropy[i_src], hc)
            pool[i_dst] = _mix(pool[i_dst], h)
    return pool


@intrinsic
def _mulhi(typingctx, a, b):
    """The high 64 bits of the 128-bit product of two uint64 (one native multiply)."""
    sig = types.uint64(types.uint64, types.uint64)

    def codegen(context, builder, signature, args):
        i128 = ir.IntType(128)
        p = builder.mul(builder.zext(args[0], i128), builder.zext(args[1], i128))
        return builder.trunc(builder.lshr(p, ir.Constant(i128, 64)), ir.IntType(64))

    return sig, codegen


@nb.njit(cache=True, inline="always")
def _step(s_hi, s_lo, i_hi, i_lo):
    """One LCG step, state = state * mult + inc (mod 2^128), on (high, low) words."""
    hi = _mulhi(s_lo, PCG_MULT_LO) + s_lo * PCG_MULT_HI + s_hi * PCG_MULT_LO
    lo = s_lo * PCG_MULT_LO
    new_lo = lo + i_lo
    return hi + i_hi + (ONE if new_lo < lo else ZERO), new_lo


@nb.njit(cache=True)
def _seed_pcg64(pool):
    """PCG64(SeedSequence) with that sequence's pool: generate_state(4, uint64), then
    pcg64_set_seed(state = words 0-1, inc = words 2-3). Returns (s_hi, s_lo, i_hi, i_lo)."""
    hc = INIT_B
    w = np.empty(8, dtype=np.uint64)
    for i in range(8):
        d = pool[i % POOL_SIZE]
        d ^= hc
        hc = (hc * MULT_B) & M32
        d = (d * hc) & M32
        d ^= d >> S16
        w[i] = d
    init_hi = w[0] | (w[1] << S32)
    init_lo = w[2] | (w[3] << S32)
    seq_hi = w[4] | (w[5] << S32)
    seq_lo = w[6] | (w[7] << S32)
    # inc = (initseq << 1) | 1; state = 0; step; state += initstate; step
    i_hi = (seq_hi << ONE) | (seq_lo >> _U(63))
    i_lo = (seq_lo << ONE) | ONE
    s_hi, s_lo = _step(ZERO, ZERO, i_hi, i_lo)
    lo = s_lo + init_lo
    s_hi = s_hi + init_hi + (ONE if lo < s_lo else ZERO)
    s_hi, s_lo = _step(s_hi, lo, i_hi, i_lo)
    return s_hi, s_lo, i_hi, i_lo


@nb.njit(cache=True, inline="always")
def _output(s_hi, s_lo):
    """XSL-RR: rotate (high ^ low) right by the top 6 bits."""
    x = s_hi ^ s_lo
    rot = s_hi >> _U(58)
    return (x >> rot) | (x << ((_U(64) - rot) & _U(63)))


@nb.njit(cache=True, inline="always")
def _next(s_hi, s_lo, i_hi, i_lo):
    """(next uint64 output, new s_hi, new s_lo): step, then output (numpy's pcg64_next64)."""
    s_hi, s_lo = _step(s_hi, s_lo, i_hi, i_lo)
    return _output(s_hi, s_lo), s_hi, s_lo


@nb.njit(cache=True, inline="always")
def _next_double(s_hi, s_lo, i_hi, i_lo):
    r, s_hi, s_lo = _next(s_hi, s_lo, i_hi, i_lo)
    # r >> 11 < 2^53: the signed conversion is exact (and cheaper than the unsigned one)
    return np.float64(np.int64(r >> _U(11))) * INV_2_53, s_hi, s_lo


@nb.njit(cache=True, inline="always")
def _layer(r):
    """The ziggurat's first step on one output: (layer, |x| as integer, x)."""
    idx = np.intp(r & _U(0xFF))
    r >>= _U(8)
    rabs = (r >> ONE) & _U(0x000FFFFFFFFFFFFF)
    # rabs < 2^52: exact signed conversion; the sign as a product by +-1.0 (exact, and no
    # branch to mispredict on a random bit)
    return idx, rabs, np.float64(np.int64(rabs)) * _WI[idx] * _SIGNS[np.intp(r & ONE)]


@nb.njit(cache=True)
def _normal_tail(s_hi, s_lo, i_hi, i_lo, idx, rabs, x):  # pragma: no cover - compiled
    """The ziggurat's rejection steps (0.7 % of the draws): (x, s_hi, s_lo)."""
    while True:
        if idx == 0:
            while True:
                u, s_hi, s_lo = _next_double(s_hi, s_lo, i_hi, i_lo)
                xx = -ziggurat_nor_inv_r * math.log1p(-u)
                u, s_hi, s_lo = _next_double(s_hi, s_lo, i_hi, i_lo)
                yy = -math.log1p(-u)
                if yy + yy > xx * xx:
                    if (rabs >> _U(8)) & ONE:
                        return -(ziggurat_nor_r + xx), s_hi, s_lo
                    return ziggurat_nor_r + xx, s_hi, s_lo
        else:
            u, s_hi, s_lo = _next_double(s_hi, s_lo, i_hi, i_lo)
            if (_FI[idx - 1] - _FI[idx]) * u + _FI[idx] < math.exp(-0.5 * x * x):
                return x, s_hi, s_lo
        # rejected: a new draw from the top (random_standard_normal's loop)
        r, s_hi, s_lo = _next(s_hi, s_lo, i_hi, i_lo)
        idx, rabs, x = _layer(r)
        if rabs < _KI[idx]:
            return x, s_hi, s_lo


@nb.njit(cache=True, inline="always")
def _normal(s_hi, s_lo, i_hi, i_lo):
    """numpy's random_standard_normal (ziggurat, distributions.c): (x, s_hi, s_lo)."""
    r, s_hi, s_lo = _next(s_hi, s_lo, i_hi, i_lo)
    idx, rabs, x = _layer(r)
    if rabs < _KI[idx]:
        return x, s_hi, s_lo
    return _normal_tail(s_hi, s_lo, i_hi, i_lo, idx, rabs, x)


@nb.njit(cache=True, inline="always")
def next_uint64(st):
    """Generator.bit_generator's next output, st = [s_hi, s_lo, i_hi, i_lo] updated in place."""
    r, st[0], st[1] = _next(st[0], st[1], st[2], st[3])
    return r


@nb.njit(cache=True, inline="always")
def next_double(st):
    """Generator.random()."""
    u, st[0], st[1] = _next_double(st[0], st[1], st[2], st[3])
    return u


@nb.njit(cache=True, inline="always")
def standard_normal(st):
    """Generator.standard_normal()."""
    x, st[0], st[1] = _normal(st[0], st[1], st[2], st[3])
    return x


@nb.njit(cache=True, inline="always")
def _put_int(buf, n, value):
    """Append an int's SeedSequence words (little-endian 32-bit, 0 -> [0]) to buf[n:]."""
    buf[n] = value & M32
    n += 1
    value >>= S32
    while value:
        buf[n] = value & M32
        n += 1
        value >>= S32
    return n


@nb.njit(cache=True)
def generator(run_words, key, n_key, st):
    """Seed st as ``default_rng(SeedSequence(run_entropy, spawn_key=key[:n_key]))``;
    run_words are the run entropy's 32-bit words, key the spawn key's ints (< 2^64)."""
    buf = np.zeros(max(run_words.size, POOL_SIZE) + 2 * n_key, dtype=np.uint64)
    n = run_words.size
    buf[:n] = run_words
    if n_key > 0 and n < POOL_SIZE:
        n = POOL_SIZE  # numpy pads the run entropy with zeros when there is a spawn key
    for j in range(n_key):
        n = _put_int(buf, n, key[j])
    st[0], st[1], st[2], st[3] = _seed_pcg64(_pool(buf, n))


@nb.njit(cache=True)
def _trial_streams(run_words, keys, z_out, seed_out, u_out):  # pragma: no cover - compiled
    st = np.empty(4, dtype=np.uint64)
    for j in range(keys.shape[0]):
        generator(run_words, keys[j], keys.shape[1], st)
        for c in range(z_out.shape[1]):
            z_out[j, c] = standard_normal(st)
        seed_out[j] = np.int64(next_uint64(st) >> ONE)
        u_out[j] = next_double(st)


def trial_streams(seed: int, keys: np.ndarray, n_normals: int = 4
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each spawn key (row of ``keys``): ``rng = default_rng(SeedSequence(seed,
    spawn_key=key))``, then ``rng.standard_normal(n_normals)``, ``rng.integers(2**63)`` and
    ``rng.random()``, in that order (:func:`psychoclick.experiment.study.trial_draws`)."""
    keys = np.ascontiguousarray(keys, dtype=np.uint64)
    z = np.empty((keys.shape[0], n_normals))
    seeds = np.empty(keys.shape[0], dtype=np.int64)
    u = np.empty(keys.shape[0])
    _trial_streams(int_words(seed), keys, z, seeds, u)
    return z, seeds, u


@nb.njit(cache=True, nogil=True)
def _child_normals(seeds, child, counts, offsets, scale, out):  # pragma: no cover - compiled
    st = np.empty(4, dtype=np.uint64)
    words = np.empty(2, dtype=np.uint64)
    key = np.empty(1, dtype=np.uint64)
    key[0] = np.uint64(child)
    for j in range(seeds.size):
        if counts[j] <= 0:
            continue
        s = seeds[j]
        words[0] = s & M32
        words[1] = s >> S32
        generator(words[:1] if words[1] == ZERO else words, key, 1, st)
        s_hi, s_lo, i_hi, i_lo = st[0], st[1], st[2], st[3]
        o = offsets[j]
        for k in range(counts[j]):
            x, s_hi, s_lo = _normal(s_hi, s_lo, i_hi, i_lo)
            out[o + k] = scale * x


def seed_array(seeds) -> np.ndarray:
    """Seeds as uint64, checked: numpy's SeedSequence takes any int >= 0, this path those
    below 2^64 (the study's seed tree draws them below 2^63)."""
    a = np.asarray(seeds)
    if a.dtype == object or a.dtype.kind == "f":
        vals = [int(x) for x in a.ravel()]
        if any(v < 0 or v >= 2**64 for v in vals):
            raise ValueError("a device seed must be in [0, 2^64)")
        return np.array(vals, dtype=np.uint64).reshape(a.shape)
    if a.dtype.kind == "i" and a.size and a.min() < 0:
        raise ValueError(f"a device seed must be >= 0 (got {int(a.min())})")
    return np.ascontiguousarray(a, dtype=np.uint64)


def child_normals(seeds: np.ndarray, child: int, counts: np.ndarray, offsets: np.ndarray,
                  scale: float, out: np.ndarray) -> None:
    """``out[offsets[j]:offsets[j] + counts[j]] = scale * rng.standard_normal(counts[j])`` with
    ``rng = default_rng(SeedSequence(seeds[j]).spawn(3)[child])`` (0 <= seeds < 2^64): the
    first values of a sensor-noise segment (:class:`psychoclick.device.force.SensorNoise`)."""
    _child_normals(seed_array(seeds), int(child),
                   np.ascontiguousarray(counts, dtype=np.int64),
                   np.ascontiguousarray(offsets, dtype=np.int64), float(scale), out)


def keys_array(keys: Sequence[Sequence[int]]) -> np.ndarray:
    return np.array(keys, dtype=np.uint64).reshape(len(keys), -1)
