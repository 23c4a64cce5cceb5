"""CSV text for float tables, fast and exact: every number parses back to the very float64 written.

``numpy.savetxt`` formats one Python float at a time (about 0.5–1 µs each: 0.1–0.2 s for a
trajectory of 12,401 × 17 samples) and ``'%.17g'`` prints ``0.1`` as ``0.10000000000000001``.
Here the float columns are formatted by Grisu2 (Loitsch, "Printing floating-point numbers quickly
and accurately with integers", PLDI 2010; the variant of nlohmann/json's ``to_chars``), compiled with
numba — loaded anyway wherever there is a result to write — about 5x faster than ``savetxt``. Its
output always parses back to the same double and is the shortest such decimal, Python's ``repr``,
for all but about 0.1 % of doubles, where it has more digits (at most 17: ``1e23`` comes out as
``9.999999999999999e+22``). Numbers are laid out like ``repr``: ``0.25``, ``124.0``, ``-0.0``,
``1e-05``, ``1.5e+300``, ``nan``, ``inf``.

Integer columns are written with ``str``; a column may also be given as ready-made strings (e.g.
sample times printed as k·Ts, see :func:`sample_times_text`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from decimal import Decimal

import numba
import numpy as np
from numba import njit

__all__ = ["csv_text", "format_rows", "sample_times_text"]

_U64 = np.uint64
_MASK32 = np.uint64(0xFFFFFFFF)
_HIDDEN = np.uint64(1 << 52)
_FRACTION = np.uint64((1 << 52) - 1)
_ALPHA = -60  # Grisu's window for the binary exponent of the scaled upper boundary
_MIN_DEC_EXP = -300
_DEC_STEP = 8
#: Width reserved per value in the output buffer: sign, 17 digits, point, "e-324" and a separator.
_WIDTH = 27


def _cached_powers() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """10^k for k = −300, −292, …, 324 as normalised 64-bit significands f·2^e (rounded to nearest),
    computed exactly with Python integers."""
    fs, es, ks = [], [], []
    for k in range(_MIN_DEC_EXP, 325, _DEC_STEP):
        if k >= 0:
            n = 10**k
            shift = n.bit_length() - 64
            if shift <= 0:
                f, e = n << -shift, shift
            else:
                f, e = (n + (1 << (shift - 1))) >> shift, shift
        else:
            d = 10**-k
            s = 63 + d.bit_length()
            f = ((1 << s) + d // 2) // d
            if f >> 64:
                s -= 1
                f = ((1 << s) + d // 2) // d
            e = -s
        if f >> 64:  # rounding carried into a 65th bit
            f, e = f >> 1, e + 1
        assert 1 << 63 <= f < 1 << 64
        fs.append(f)
        es.append(e)
        ks.append(k)
    return np.array(fs, dtype=np.uint64), np.array(es, dtype=np.int64), np.array(ks, dtype=np.int64)


_POW_F, _POW_E, _POW_K = _cached_powers()


@njit(cache=True)
def _mul(x: np.uint64, y: np.uint64) -> np.uint64:  # pragma: no cover - compiled
    """The upper 64 bits of the 128-bit product x·y, rounded (ties up)."""
    u_lo = x & _MASK32
    u_hi = x >> _U64(32)
    v_lo = y & _MASK32
    v_hi = y >> _U64(32)
    p0 = u_lo * v_lo
    p1 = u_lo * v_hi
    p2 = u_hi * v_lo
    p3 = u_hi * v_hi
    q = (p0 >> _U64(32)) + (p1 & _MASK32) + (p2 & _MASK32) + _U64(1 << 31)
    return p3 + (p1 >> _U64(32)) + (p2 >> _U64(32)) + (q >> _U64(32))


# The compiled functions take and return scalars only (the tables are compile-time constants): array
# arguments would cost two atomic reference-count updates each per call, i.e. per number.


@njit(cache=True)
def _round_weed(acc: np.uint64, dist: np.uint64, delta: np.uint64, rest: np.uint64, ten: np.uint64) -> np.uint64:  # pragma: no cover - compiled
    """Grisu2's last step: move the last digit towards w while the result stays inside (M-, M+)."""
    while rest < dist and delta - rest >= ten and (rest + ten < dist or dist - rest > rest + ten - dist):
        acc -= _U64(1)
        rest += ten
    return acc


@njit(cache=True)
def _digits(bits: np.uint64) -> tuple[np.uint64, int, int]:  # pragma: no cover - compiled
    """Grisu2 of a finite, non-zero double given by its bits (sign ignored): (digits as an integer,
    their count n, decimal exponent), the value being digits·10^exponent."""
    biased = (bits >> _U64(52)) & _U64(0x7FF)
    fraction = bits & _FRACTION
    if biased == _U64(0):
        vf = fraction
        ve = 1 - 1075
    else:
        vf = fraction + _HIDDEN
        ve = np.int64(biased) - 1075
    lower_closer = fraction == _U64(0) and biased > _U64(1)
    # boundaries m- and m+ (halfway to the neighbouring doubles), m+ normalised, m- on its exponent
    plus_f = _U64(2) * vf + _U64(1)
    plus_e = ve - 1
    if lower_closer:
        minus_f = _U64(4) * vf - _U64(1)
        minus_e = ve - 2
    else:
        minus_f = _U64(2) * vf - _U64(1)
        minus_e = ve - 1
    if biased != _U64(0):  # 53 significant bits: normalising is a fixed shift
        plus_f = plus_f << _U64(10)
        plus_e -= 10
        w_f = vf << _U64(11)
    else:  # subnormal
        while (plus_f >> _U64(63)) == _U64(0):
            plus_f = plus_f << _U64(1)
            plus_e -= 1
        w_f = vf
        while (w_f >> _U64(63)) == _U64(0):
            w_f = w_f << _U64(1)
    minus_f = minus_f << _U64(minus_e - plus_e)
    # a cached power c = 10^-k bringing the exponent of m+·c into [alpha, alpha + 28]
    f = _ALPHA - plus_e - 1
    num = f * 78913
    k = num // 262144 if num >= 0 else -((-num) // 262144)  # C division, towards zero
    if f > 0:
        k += 1
    index = (-_MIN_DEC_EXP + k + (_DEC_STEP - 1)) // _DEC_STEP
    c_f = _POW_F[index]
    dec_exp = -_POW_K[index]
    w = _mul(w_f, c_f)
    lo = _mul(minus_f, c_f) + _U64(1)
    hi = _mul(plus_f, c_f) - _U64(1)
    e = plus_e + _POW_E[index] + 64  # in [-60, -32]
    shift = _U64(-e)
    one = _U64(1) << shift
    delta = hi - lo
    dist = hi - w
    p1 = hi >> shift  # < 2^32
    p2 = hi & (one - _U64(1))
    acc = _U64(0)
    # integral digits of p1
    pow10 = _U64(1)
    n = 1
    while n < 10 and p1 >= pow10 * _U64(10):
        pow10 *= _U64(10)
        n += 1
    length = 0
    while n > 0:
        d = p1 // pow10
        p1 = p1 - d * pow10
        acc = acc * _U64(10) + d
        length += 1
        n -= 1
        rest = (p1 << shift) + p2
        if rest <= delta:
            return _round_weed(acc, dist, delta, rest, pow10 << shift), length, dec_exp + n
        pow10 //= _U64(10)
    # fractional digits of p2
    m = 0
    while True:
        p2 *= _U64(10)
        d = p2 >> shift
        p2 = p2 & (one - _U64(1))
        acc = acc * _U64(10) + d
        length += 1
        m += 1
        delta *= _U64(10)
        dist *= _U64(10)
        if p2 <= delta:
            break
    return _round_weed(acc, dist, delta, p2, one), length, dec_exp - m


@njit(cache=True)
def _format_block(data: np.ndarray, bits: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Rows of ``data`` (n, m) as ASCII, each value laid out like Python's ``repr``, separated by
    ``,``, rows ended by ``\\n``; ``bits`` is ``data`` viewed as uint64."""
    rows, cols = data.shape
    out = np.empty(rows * cols * _WIDTH, dtype=np.uint8)
    digits = np.empty(24, dtype=np.uint8)
    pos = 0
    for i in range(rows):
        for j in range(cols):
            x = data[i, j]
            b = bits[i, j]
            if x != x:
                out[pos] = 110  # nan
                out[pos + 1] = 97
                out[pos + 2] = 110
                pos += 3
            else:
                if (b >> _U64(63)) != _U64(0):
                    out[pos] = 45  # -
                    pos += 1
                if math.isinf(x):
                    out[pos] = 105  # inf
                    out[pos + 1] = 110
                    out[pos + 2] = 102
                    pos += 3
                elif x == 0.0:
                    out[pos] = 48  # 0.0
                    out[pos + 1] = 46
                    out[pos + 2] = 48
                    pos += 3
                else:
                    acc, n, exp = _digits(b)
                    for q in range(n - 1, -1, -1):
                        digits[q] = _U64(48) + acc % _U64(10)
                        acc //= _U64(10)
                    point = n + exp  # value = 0.d1…dn × 10^point
                    if -4 < point <= 16:
                        if point <= 0:
                            out[pos] = 48  # 0.
                            out[pos + 1] = 46
                            pos += 2
                            for _ in range(-point):
                                out[pos] = 48
                                pos += 1
                            for q in range(n):
                                out[pos] = digits[q]
                                pos += 1
                        elif point >= n:
                            for q in range(n):
                                out[pos] = digits[q]
                                pos += 1
                            for _ in range(point - n):
                                out[pos] = 48
                                pos += 1
                            out[pos] = 46  # .0
                            out[pos + 1] = 48
                            pos += 2
                        else:
                            for q in range(point):
                                out[pos] = digits[q]
                                pos += 1
                            out[pos] = 46
                            pos += 1
                            for q in range(point, n):
                                out[pos] = digits[q]
                                pos += 1
                    else:
                        out[pos] = digits[0]
                        pos += 1
                        if n > 1:
                            out[pos] = 46
                            pos += 1
                            for q in range(1, n):
                                out[pos] = digits[q]
                                pos += 1
                        e10 = point - 1
                        out[pos] = 101  # e
                        out[pos + 1] = 45 if e10 < 0 else 43
                        pos += 2
                        e10 = abs(e10)
                        if e10 >= 100:
                            out[pos] = 48 + e10 // 100
                            pos += 1
                        out[pos] = 48 + (e10 // 10) % 10
                        out[pos + 1] = 48 + e10 % 10
                        pos += 2
            out[pos] = 44 if j < cols - 1 else 10
            pos += 1
    return out[:pos]


def format_rows(data: np.ndarray) -> list[str]:
    """One string per row of the float array ``data`` (n, m): its values, comma-separated, each the
    shortest decimal (or one digit longer, rarely) that parses back to the same float64."""
    block = np.ascontiguousarray(data, dtype=np.float64)
    if block.ndim != 2:
        raise ValueError(f"data: must be 2-D, got shape {block.shape}")
    if block.shape[0] == 0:
        return []
    if block.shape[1] == 0:
        return [""] * block.shape[0]
    if numba.config.DISABLE_JIT:  # the compiled code run as Python would take seconds: use repr
        return [",".join(map(repr, row)) for row in block.tolist()]
    text = _format_block(block, block.view(np.uint64)).tobytes().decode("ascii")
    return text[:-1].split("\n")


@njit(cache=True)
def _format_decimals(ticks: np.ndarray, places: int) -> np.ndarray:  # pragma: no cover - compiled
    """ticks[k] / 10^places as exact decimals (``-12.5``, ``124.0``: at least one fractional digit,
    no trailing zeros beyond it), one per line."""
    out = np.empty(ticks.size * 24, dtype=np.uint8)
    digits = np.empty(24, dtype=np.uint8)
    pos = 0
    for k in range(ticks.size):
        t = ticks[k]
        if t < 0:
            out[pos] = 45  # -
            pos += 1
            t = -t
        n = 0
        while True:  # all digits, least significant first
            digits[n] = 48 + t % 10
            t //= 10
            n += 1
            if t == 0:
                break
        while n <= places:  # a leading zero before the point
            digits[n] = 48
            n += 1
        for q in range(n - 1, places - 1, -1):
            out[pos] = digits[q]
            pos += 1
        out[pos] = 46  # .
        pos += 1
        last = 0  # keep one fractional digit; drop trailing zeros
        for q in range(places):
            if digits[q] != 48:
                last = q
                break
            last = q + 1
        if places == 0 or last >= places:
            out[pos] = 48
            pos += 1
        else:
            for q in range(places - 1, last - 1, -1):
                out[pos] = digits[q]
                pos += 1
        out[pos] = 10
        pos += 1
    return out[:pos]


def _decimals(x: float) -> int | None:
    """Digits after the point of the shortest decimal of ``x`` (``None`` beyond 12)."""
    exponent = Decimal(repr(x)).as_tuple().exponent
    assert isinstance(exponent, int)
    d = max(0, -exponent)
    return d if d <= 12 else None


def sample_times_text(t0: float, ts: float, n: int, first: int = 0) -> list[str] | None:
    """t_k = t0 + k·ts for k = first..first+n−1 printed as exact decimals (``123.99``, not the float
    sum's ``123.99000000000001``): the shortest repr of the double nearest to the decimal t0 + k·ts,
    built from integers. ``None`` when t0 or ts is not a decimal of at most 12 places, or t_k would
    need more than 15 significant digits."""
    d0, d1 = _decimals(t0), _decimals(ts)
    if d0 is None or d1 is None or n <= 0:
        return None
    d = max(d0, d1)
    scale = 10**d
    a, b = round(Decimal(repr(t0)) * scale), round(Decimal(repr(ts)) * scale)
    lo, last = a + b * first, a + b * (first + n - 1)
    if max(abs(lo), abs(last)) >= 10**15:  # beyond 15 significant digits the text may not be the float's repr
        return None
    ticks = a + b * np.arange(first, first + n, dtype=np.int64)
    if numba.config.DISABLE_JIT:
        return [repr(float(v)) for v in (ticks / scale).tolist()]
    return _format_decimals(ticks, d).tobytes().decode("ascii")[:-1].split("\n")


Column = np.ndarray | Sequence[str]


def csv_text(header: Sequence[str], columns: Sequence[Column]) -> str:
    """A CSV document: ``header`` then one row per sample of the equally long ``columns``.

    Each column is a 1-D array (floats: exact shortest decimals, see :func:`format_rows`; integers
    and booleans: ``str`` of the integer) or a sequence of ready-made strings.
    """
    if len(header) != len(columns):
        raise ValueError(f"header: {len(header)} names for {len(columns)} columns")
    return ",".join(header) + "\n" + csv_rows(columns)


def csv_rows(columns: Sequence[Column]) -> str:
    """The rows of :func:`csv_text` without its header (each ends with a newline; "" for none)."""
    sizes = {len(c) for c in columns}
    if len(sizes) > 1:
        raise ValueError(f"columns: must have the same length, got {sorted(sizes)}")
    rows = sizes.pop() if sizes else 0
    if not rows:
        return ""
    parts: list[Sequence[str]] = []
    floats: list[np.ndarray] = []

    def flush() -> None:
        if floats:
            parts.append(format_rows(np.column_stack(floats)))
            floats.clear()

    for col in columns:
        if isinstance(col, np.ndarray) and col.dtype.kind == "f":
            if col.ndim != 1:
                raise ValueError(f"columns: must be 1-D, got shape {col.shape}")
            floats.append(col)
            continue
        flush()
        if isinstance(col, np.ndarray):
            if col.dtype.kind not in "iub":
                raise TypeError(f"columns: cannot write dtype {col.dtype}")
            parts.append([str(int(v)) for v in col.tolist()])
        else:
            parts.append(list(col))
    flush()
    lines = parts[0] if len(parts) == 1 else list(map(",".join, zip(*parts)))
    return "\n".join(lines) + "\n"
