"""numpy's default random generator (PCG64 + ziggurat normals), compiled with numba.

Why: the compiled simulation kernel (:mod:`mecanum.kernel.loop`) draws each run's measurement noise
itself, inside its (possibly parallel, ``nogil``) loops, instead of receiving a pre-drawn noise
array from Python. To keep every result identical to the reference implementation, which draws its
noise with ``numpy.random.default_rng(seed).standard_normal(...)``, this module re-implements
numpy's own algorithms bit for bit:

* the PCG64 bit generator (128-bit LCG, XSL-RR output): ``state ← state · M + inc (mod 2¹²⁸)``,
  then ``rotr64(hi ⊕ lo, hi >> 58)`` of the *new* state (numpy steps first, then outputs);
* ``next_double``: ``(next_uint64 >> 11) · 2⁻⁵³`` (numpy's ``Generator.random()``);
* ``standard_normal``: numpy's 256-layer ziggurat ``random_standard_normal`` of
  ``numpy/random/src/distributions/distributions.c``, including the ``idx == 0`` tail (with
  ``log1p(-U)``) and the wedge test (``fi`` table and ``exp(-x²/2)``).

State layout: one stream per row of a C-contiguous ``numpy.uint64`` array of shape ``(R, 4)``,
columns ``[state_hi, state_lo, inc_hi, inc_lo]`` (the 128-bit PCG64 state and increment split into
64-bit halves, exactly ``bit_generator.state["state"]`` of numpy). The compiled functions advance
the row in place, so distinct rows may be used by distinct threads at the same time; numpy's 32-bit
buffer (``has_uint32``/``uinteger``) is not kept because normal draws only use 64-bit outputs.
Build rows with :func:`pcg64_state`, :func:`pcg64_states` or :func:`pcg64_states_from`, and hand a
row back to a numpy Generator with :func:`set_pcg64_state` to continue the same stream in numpy.

The compiled functions must receive a ``uint64`` state array (any other integer dtype would make
numba compile mixed signed/unsigned arithmetic, which is wrong); ``r`` is the row index. The numbers
are dimensionless (unit variance, zero mean); callers scale them to physical units.

The ziggurat tables (``ki``/``wi``/``fi``, 256 entries each) and the tail constants are copied at
import time from numba's internal module ``numba.np.random._constants`` (numba ≥ 0.59 ships numpy's
tables there for its own ``np.random`` support); they are module-level arrays, which numba freezes
into the compiled code as constants.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np
from llvmlite import ir
from numba import njit
from numba.core import types as nbtypes
from numba.extending import intrinsic

__all__ = [
    "PCG64_MULTIPLIER",
    "fill_standard_normal",
    "next_double",
    "next_uint64",
    "pcg64_state",
    "pcg64_states",
    "pcg64_states_from",
    "set_pcg64_state",
    "standard_normal",
]

try:
    from numba.np.random import _constants as _zig

    _KI = np.array(_zig.ki_double, dtype=np.uint64)
    _WI = np.array(_zig.wi_double, dtype=np.float64)
    _FI = np.array(_zig.fi_double, dtype=np.float64)
    _NOR_R = float(_zig.ziggurat_nor_r)
    _NOR_INV_R = float(_zig.ziggurat_nor_inv_r)
except (ImportError, AttributeError) as exc:  # pragma: no cover - depends on the numba version
    raise ImportError(
        "mecanum.kernel.random needs numpy's ziggurat tables (ki_double, wi_double, fi_double, "
        "ziggurat_nor_r, ziggurat_nor_inv_r) from numba's internal module "
        "numba.np.random._constants, which this numba version does not provide; "
        "install numba >= 0.59 (tested with 0.68)."
    ) from exc
if not (_KI.shape == _WI.shape == _FI.shape == (256,)):  # pragma: no cover - numba internals
    raise ImportError(
        "numba.np.random._constants does not hold 256-entry ziggurat tables; "
        "mecanum.kernel.random cannot reproduce numpy's standard_normal with this numba version."
    )
for _table in (_KI, _WI, _FI):
    _table.setflags(write=False)

#: PCG64's 128-bit LCG multiplier (numpy's PCG_DEFAULT_MULTIPLIER_128).
PCG64_MULTIPLIER = 0x2360ED051FC65DA44385DF649FCCF645

_MASK64 = (1 << 64) - 1
# uint64 constants: numba types module-level numpy scalars by their dtype, so every operation below
# stays in uint64 (a Python int literal mixed with uint64 would promote to float64 in numba).
_MUL_HI = np.uint64(PCG64_MULTIPLIER >> 64)
_MUL_LO = np.uint64(PCG64_MULTIPLIER & _MASK64)
_M52 = np.uint64(0x000FFFFFFFFFFFFF)
_MFF = np.uint64(0xFF)
_ZERO = np.uint64(0)
_ONE = np.uint64(1)
_S1 = np.uint64(1)
_S8 = np.uint64(8)
_S11 = np.uint64(11)
_S58 = np.uint64(58)
_S63 = np.uint64(63)
_S64 = np.uint64(64)
_TWO_M53 = 1.0 / 9007199254740992.0


# ---------------------------------------------------------------------------------------------
# Python side: state rows from / to numpy Generators.


def pcg64_state(generator: np.random.Generator) -> np.ndarray:
    """The state row ``[state_hi, state_lo, inc_hi, inc_lo]`` (shape (4,), uint64) of a PCG64 Generator.

    Raises TypeError when ``generator`` is not a :class:`numpy.random.Generator` driven by
    :class:`numpy.random.PCG64` (e.g. MT19937 or PCG64DXSM, whose streams differ).
    """
    if not isinstance(generator, np.random.Generator):
        raise TypeError(f"expected a numpy.random.Generator, got {type(generator).__name__}")
    state = generator.bit_generator.state
    if state.get("bit_generator") != "PCG64":
        raise TypeError(
            "kernel_random reproduces numpy's PCG64 only; this Generator uses "
            f"{state.get('bit_generator')!r} (use numpy.random.default_rng(seed))"
        )
    s = int(state["state"]["state"])
    inc = int(state["state"]["inc"])
    return np.array([s >> 64, s & _MASK64, inc >> 64, inc & _MASK64], dtype=np.uint64)


def pcg64_states_from(keys: Iterable[Any]) -> np.ndarray:
    """State rows (shape (len(keys), 4), uint64) of ``default_rng(key)`` for each key.

    A key is anything :func:`numpy.random.default_rng` accepts as a seed: an int, a sequence of
    ints such as ``[seed, 2]``, a :class:`numpy.random.SeedSequence`, or a PCG64 Generator / bit
    generator (whose *current* state is copied; the object itself is not advanced).
    """
    keys = list(keys)
    out = np.empty((len(keys), 4), dtype=np.uint64)
    for i, key in enumerate(keys):
        if isinstance(key, np.random.Generator):
            gen = key
        elif isinstance(key, np.random.BitGenerator):
            gen = np.random.Generator(key)
        else:
            gen = np.random.default_rng(key)
        out[i] = pcg64_state(gen)
    return out


def pcg64_states(seeds: Iterable[Any]) -> np.ndarray:
    """State rows (shape (len(seeds), 4), uint64) of ``default_rng(int(seed))`` for integer seeds."""
    return pcg64_states_from(int(seed) for seed in seeds)


def set_pcg64_state(generator: np.random.Generator, row: np.ndarray) -> np.random.Generator:
    """Write a state row (``[state_hi, state_lo, inc_hi, inc_lo]``) into a PCG64 Generator, in place.

    Afterwards the Generator continues exactly the stream the compiled functions would continue.
    Its buffered 32-bit half (used only by 32-bit draws) is cleared. Returns the Generator.
    """
    pcg64_state(generator)  # type check
    row = np.asarray(row)
    if row.shape != (4,) or row.dtype != np.uint64:
        raise ValueError(f"a PCG64 state row is a uint64 array of shape (4,), got {row.dtype} {row.shape}")
    hi, lo, inc_hi, inc_lo = (int(v) for v in row)
    if not inc_lo & 1:
        raise ValueError("the PCG64 increment must be odd (row[3] is even): not a PCG64 state row")
    generator.bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": (hi << 64) | lo, "inc": (inc_hi << 64) | inc_lo},
        "has_uint32": 0,
        "uinteger": 0,
    }
    return generator


# ---------------------------------------------------------------------------------------------
# Compiled side.


@intrinsic
def _mulhi64(typingctx, a, b):  # pragma: no cover - compiled
    """High 64 bits of the 128-bit product a·b (uint64 operands): one 64×64→128 multiply in LLVM IR
    (``mul`` on i128, which x86-64 and AArch64 compile to a single widening multiply)."""
    sig = nbtypes.uint64(nbtypes.uint64, nbtypes.uint64)

    def codegen(context, builder, signature, args):
        i128 = ir.IntType(128)
        product = builder.mul(builder.zext(args[0], i128), builder.zext(args[1], i128))
        return builder.trunc(builder.lshr(product, ir.Constant(i128, 64)), ir.IntType(64))

    return sig, codegen


@njit(cache=True, inline="always", nogil=True)
def next_uint64(st: np.ndarray, r: int) -> np.uint64:  # pragma: no cover - compiled
    """Advance stream ``r`` of ``st`` (uint64, (R, 4)) by one PCG64 step; return the 64-bit output.

    Equal to numpy's ``PCG64.random_raw()``: step ``state = state·M + inc (mod 2¹²⁸)``, then
    output XSL-RR of the new state, ``rotr64(hi ^ lo, hi >> 58)``.
    """
    s_hi = st[r, 0]
    s_lo = st[r, 1]
    # 128-bit product mod 2¹²⁸: low word wraps; high word = mulhi(lo, M_lo) + lo·M_hi + hi·M_lo.
    p_lo = s_lo * _MUL_LO
    p_hi = _mulhi64(s_lo, _MUL_LO) + s_lo * _MUL_HI + s_hi * _MUL_LO
    n_lo = p_lo + st[r, 3]
    carry = _ONE if n_lo < p_lo else _ZERO
    n_hi = p_hi + st[r, 2] + carry
    st[r, 0] = n_hi
    st[r, 1] = n_lo
    v = n_hi ^ n_lo
    rot = n_hi >> _S58
    return (v >> rot) | (v << ((_S64 - rot) & _S63))


@njit(cache=True, inline="always", nogil=True)
def next_double(st: np.ndarray, r: int) -> float:  # pragma: no cover - compiled
    """A uniform double in [0, 1) from stream ``r``: ``(next_uint64 >> 11) · 2⁻⁵³`` (numpy's ``random()``)."""
    return np.float64(next_uint64(st, r) >> _S11) * _TWO_M53


@njit(cache=True, inline="always", nogil=True)
def standard_normal(st: np.ndarray, r: int) -> float:  # pragma: no cover - compiled
    """One N(0, 1) draw from stream ``r``: numpy's ziggurat ``random_standard_normal``, bit for bit."""
    while True:
        u = next_uint64(st, r)
        idx = np.intp(u & _MFF)
        u = u >> _S8
        sign = u & _ONE
        rabs = (u >> _S1) & _M52
        x = np.float64(rabs) * _WI[idx]
        if sign != _ZERO:
            x = -x
        if rabs < _KI[idx]:
            return x  # ~99.3 % of the draws
        if idx == 0:
            # Tail beyond r = ziggurat_nor_r (Marsaglia); 1 − U avoids log(0), as numpy does.
            while True:
                xx = -_NOR_INV_R * math.log1p(-next_double(st, r))
                yy = -math.log1p(-next_double(st, r))
                if yy + yy > xx * xx:
                    if ((rabs >> _S8) & _ONE) != _ZERO:
                        return -(_NOR_R + xx)
                    return _NOR_R + xx
        else:
            if (_FI[idx - 1] - _FI[idx]) * next_double(st, r) + _FI[idx] < math.exp(-0.5 * x * x):
                return x


@njit(cache=True, nogil=True)
def fill_standard_normal(st: np.ndarray, r: int, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """Fill the 1-D float64 array ``out`` with N(0, 1) draws of stream ``r`` (advances ``st[r]``).

    Equal to ``default_rng(...).standard_normal(out.shape[0])`` continued from the same state.
    """
    for i in range(out.shape[0]):
        out[i] = standard_normal(st, r)
