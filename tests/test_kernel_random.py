"""The compiled PCG64 + ziggurat generator reproduces numpy's default_rng streams bit for bit."""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mecanum.kernel.random as kr
from mecanum.kernel.random import (
    PCG64_MULTIPLIER,
    fill_standard_normal,
    next_double,
    next_uint64,
    pcg64_state,
    pcg64_states,
    pcg64_states_from,
    set_pcg64_state,
    standard_normal,
)

LARGE_SEEDS = [2**32 - 1, 2**32, 2**63 - 1, 2**63 + 5, 2**64 - 1, 2**64 + 12345, 2**127 + 3]
LIST_SEEDS = [[7, 2], [0, 0], [123, 4, 5], [2**63 + 5, 2]]
MASK64 = (1 << 64) - 1
MASK128 = (1 << 128) - 1


def _draw(key, n: int) -> np.ndarray:
    state = pcg64_states_from([key])
    out = np.empty(n)
    fill_standard_normal(state, 0, out)
    return out


def _reference_step(s: int, inc: int) -> tuple[int, int]:
    """Python big-int PCG64: new state and its XSL-RR output."""
    s = (s * PCG64_MULTIPLIER + inc) & MASK128
    v = ((s >> 64) ^ s) & MASK64
    rot = s >> 122
    return s, ((v >> rot) | (v << ((64 - rot) & 63))) & MASK64


def _reference_normals(raw: np.ndarray, n: int) -> tuple[np.ndarray, int, dict[str, int]]:
    """Independent port of numpy's ziggurat over a raw uint64 stream, with branch counters.

    The fast branch is evaluated vectorised for every raw word; only the rare words that leave it
    (wedge or tail) are walked in Python. Returns the n normals, the raw words consumed, the counts.
    """
    ki, wi, fi = kr._KI, kr._WI, kr._FI
    idx = (raw & np.uint64(0xFF)).astype(np.intp)
    rest = raw >> np.uint64(8)
    rabs = (rest >> np.uint64(1)) & np.uint64(0x000FFFFFFFFFFFFF)
    x = rabs.astype(np.float64) * wi[idx]
    x = np.where((rest & np.uint64(1)) != 0, -x, x)
    slow = np.flatnonzero(rabs >= ki[idx])

    def u01(p: int) -> float:
        return float(int(raw[p]) >> 11) * (1.0 / 9007199254740992.0)

    counts = {"fast": 0, "wedge_accept": 0, "wedge_reject": 0, "tail": 0, "tail_retry": 0}
    out = np.empty(n)
    i = p = 0
    while i < n:
        k = np.searchsorted(slow, p)
        nxt = int(slow[k]) if k < slow.size else raw.size
        take = min(nxt - p, n - i)
        out[i:i + take] = x[p:p + take]
        counts["fast"] += take
        i += take
        p += take
        if i == n:
            break
        assert p < raw.size - 64, "raw stream too short for the reference"
        j, xj, ra = int(idx[p]), float(x[p]), int(rabs[p])
        p += 1
        if j == 0:
            counts["tail"] += 1
            while True:
                xx = -kr._NOR_INV_R * math.log1p(-u01(p))
                yy = -math.log1p(-u01(p + 1))
                p += 2
                if yy + yy > xx * xx:
                    out[i] = -(kr._NOR_R + xx) if (ra >> 8) & 1 else kr._NOR_R + xx
                    i += 1
                    break
                counts["tail_retry"] += 1
        else:
            accept = (fi[j - 1] - fi[j]) * u01(p) + fi[j] < math.exp(-0.5 * xj * xj)
            p += 1
            if accept:
                counts["wedge_accept"] += 1
                out[i] = xj
                i += 1
            else:
                counts["wedge_reject"] += 1
    return out, p, counts


# --- state rows ---------------------------------------------------------------------------------


def test_state_row_splits_numpys_128_bit_state_and_increment():
    gen = np.random.default_rng(2**63 + 5)
    row = pcg64_state(gen)
    s = gen.bit_generator.state["state"]
    assert row.dtype == np.uint64 and row.shape == (4,)
    assert (int(row[0]) << 64) | int(row[1]) == s["state"]
    assert (int(row[2]) << 64) | int(row[3]) == s["inc"]


def test_states_from_seeds_and_seed_objects():
    seeds = [0, 1, np.int64(5), 2**63 + 5]
    rows = pcg64_states(seeds)
    assert rows.shape == (4, 4) and rows.dtype == np.uint64
    for row, seed in zip(rows, seeds):
        np.testing.assert_array_equal(row, pcg64_state(np.random.default_rng(int(seed))))
    keys = [[7, 2], np.random.SeedSequence(9), 3, np.random.PCG64(4)]
    rows = pcg64_states_from(keys)
    expected = [np.random.default_rng([7, 2]), np.random.default_rng(np.random.SeedSequence(9)),
                np.random.default_rng(3), np.random.default_rng(4)]
    for row, gen in zip(rows, expected):
        np.testing.assert_array_equal(row, pcg64_state(gen))
    assert pcg64_states([]).shape == (0, 4)
    # A Generator key is copied, not advanced.
    gen = np.random.default_rng(11)
    gen.standard_normal(5)
    before = gen.bit_generator.state
    np.testing.assert_array_equal(pcg64_states_from([gen])[0], pcg64_state(gen))
    assert gen.bit_generator.state == before


@pytest.mark.parametrize("bitgen", [np.random.MT19937, np.random.PCG64DXSM, np.random.Philox, np.random.SFC64])
def test_other_bit_generators_are_refused(bitgen):
    gen = np.random.Generator(bitgen(1))
    with pytest.raises(TypeError, match="PCG64"):
        pcg64_state(gen)
    with pytest.raises(TypeError):
        set_pcg64_state(gen, pcg64_states([1])[0])
    with pytest.raises(TypeError):
        pcg64_states_from([bitgen(1)])


def test_non_generators_are_refused():
    with pytest.raises(TypeError, match="Generator"):
        pcg64_state(np.random.RandomState(1))
    with pytest.raises(TypeError):
        pcg64_state(np.random.PCG64(1))


def test_set_state_validates_the_row():
    gen = np.random.default_rng(0)
    row = pcg64_states([0])[0]
    with pytest.raises(ValueError):
        set_pcg64_state(gen, row.astype(np.int64))
    with pytest.raises(ValueError):
        set_pcg64_state(gen, row[:3])
    bad = row.copy()
    bad[3] &= ~np.uint64(1)
    with pytest.raises(ValueError, match="odd"):
        set_pcg64_state(gen, bad)


def test_set_state_round_trips_and_clears_the_32_bit_buffer():
    gen = np.random.default_rng(3)
    gen.integers(0, 2**32, dtype=np.uint32)  # leaves a buffered 32-bit half
    row = pcg64_states([42])[0]
    assert set_pcg64_state(gen, row) is gen
    np.testing.assert_array_equal(pcg64_state(gen), row)
    assert gen.bit_generator.state["has_uint32"] == 0
    np.testing.assert_array_equal(gen.standard_normal(50), np.random.default_rng(42).standard_normal(50))


# --- bit generator --------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2**63 + 5, [7, 2]])
def test_next_uint64_equals_random_raw(seed):
    state = pcg64_states_from([seed])
    raw = np.random.default_rng(seed).bit_generator.random_raw(2000)
    ours = np.array([next_uint64(state, 0) for _ in range(2000)], dtype=np.uint64)
    np.testing.assert_array_equal(ours, raw)


@pytest.mark.parametrize("seed", [0, 5, [7, 2]])
def test_next_double_equals_generator_random(seed):
    state = pcg64_states_from([seed])
    ours = np.array([next_double(state, 0) for _ in range(1000)])
    np.testing.assert_array_equal(ours, np.random.default_rng(seed).random(1000))
    assert ours.min() >= 0.0 and ours.max() < 1.0


@settings(max_examples=50, deadline=None)
@given(st.integers(0, MASK128), st.integers(0, MASK128))
def test_128_bit_step_matches_big_int_arithmetic(s, inc):
    inc |= 1
    state = np.array([[s >> 64, s & MASK64, inc >> 64, inc & MASK64]], dtype=np.uint64)
    for _ in range(3):
        s, expected = _reference_step(s, inc)
        assert int(next_uint64(state, 0)) == expected
        assert (int(state[0, 0]) << 64) | int(state[0, 1]) == s


@pytest.mark.parametrize("s", [0, MASK64, 1 << 64, MASK128, MASK128 - 5, (MASK64 << 64)])
def test_128_bit_step_carry_edge_cases(s):
    inc = MASK128  # odd, and makes the low-word addition carry whenever it can
    state = np.array([[s >> 64, s & MASK64, inc >> 64, inc & MASK64]], dtype=np.uint64)
    for _ in range(4):
        s, expected = _reference_step(s, inc)
        assert int(next_uint64(state, 0)) == expected
        assert (int(state[0, 0]) << 64) | int(state[0, 1]) == s


# --- normals ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", list(range(201)))
def test_small_seeds_match_numpy(seed):
    ref = np.random.default_rng(seed).standard_normal(1000)
    for n in (1, 3, 1000):
        np.testing.assert_array_equal(_draw(seed, n), ref[:n])


@pytest.mark.parametrize("seed", LARGE_SEEDS + LIST_SEEDS)
def test_large_and_list_seeds_match_numpy(seed):
    for n in (1, 3, 1000):
        np.testing.assert_array_equal(_draw(seed, n), np.random.default_rng(seed).standard_normal(n))


@pytest.mark.parametrize("seed", list(range(10)) + [2**63 + 5, [7, 2]])
def test_100k_draws_match_numpy(seed):
    np.testing.assert_array_equal(_draw(seed, 100_000), np.random.default_rng(seed).standard_normal(100_000))


def test_million_draws_hit_every_branch_and_match_numpy():
    n, seed = 1_000_000, 20240601
    raw = np.random.default_rng(seed).bit_generator.random_raw(n + n // 20)
    ref, consumed, counts = _reference_normals(raw, n)
    numpy_ref = np.random.default_rng(seed).standard_normal(n)
    np.testing.assert_array_equal(ref, numpy_ref)  # the reference port is itself numpy
    # Expected: tail ≈ 2.6e-4·n, tail retries ≈ 8 % of those, wedges ≈ 1.2 % of n (about half rejected).
    assert counts["tail"] > 100 and counts["tail_retry"] > 0, counts
    assert counts["wedge_accept"] > 1000 and counts["wedge_reject"] > 1000, counts

    state = pcg64_states_from([seed])
    out = np.empty(n)
    fill_standard_normal(state, 0, out)
    np.testing.assert_array_equal(out, numpy_ref)
    # The kernel consumed exactly the raw words the reference did.
    gen = np.random.default_rng(seed)
    gen.bit_generator.advance(consumed)
    np.testing.assert_array_equal(state[0], pcg64_state(gen))


def test_tail_draws_are_beyond_r_and_exact():
    # Seeds whose first normal comes from the idx == 0 tail, found with the reference port.
    found = []
    for seed in range(20_000):
        raw = np.random.default_rng(seed).bit_generator.random_raw(64)
        first, rabs = int(raw[0]) & 0xFF, (int(raw[0]) >> 9) & 0x000FFFFFFFFFFFFF
        if first == 0 and rabs >= int(kr._KI[0]):
            found.append(seed)
        if len(found) == 3:
            break
    assert found
    for seed in found:
        x = _draw(seed, 1)
        assert abs(x[0]) > kr._NOR_R
        np.testing.assert_array_equal(x, np.random.default_rng(seed).standard_normal(1))


def _first_draw_fields(raw: np.ndarray):
    idx = (raw & np.uint64(0xFF)).astype(np.intp)
    rest = raw >> np.uint64(8)
    rabs = (rest >> np.uint64(1)) & np.uint64(0x000FFFFFFFFFFFFF)
    x = rabs.astype(np.float64) * kr._WI[idx]
    return idx, rabs, np.where((rest & np.uint64(1)) != 0, -x, x)


def _u01(raw: np.ndarray) -> np.ndarray:
    return (raw >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)


def _check_one_draw_at(seed: int, position: int) -> None:
    """From the state just before raw word ``position`` of ``seed``'s stream, one normal matches numpy."""
    gen = np.random.default_rng(seed)
    gen.bit_generator.advance(position)
    state = pcg64_state(gen)[None, :].copy()
    x = standard_normal(state, 0)
    assert x == gen.standard_normal()
    np.testing.assert_array_equal(state[0], pcg64_state(gen))


def test_draws_closest_to_the_wedge_and_tail_boundaries_match_numpy():
    # Among 4·10⁶ candidate first words, take those whose accept/reject decision is the closest
    # call, and check each decision (and the words consumed) against numpy from that very state.
    seed, m = 5, 4_000_000
    raw = np.random.default_rng(seed).bit_generator.random_raw(m + 2)
    idx, rabs, x = _first_draw_fields(raw[:m])
    slow = rabs >= kr._KI[idx]
    wedge = np.flatnonzero(slow & (idx != 0))
    lhs = (kr._FI[idx[wedge] - 1] - kr._FI[idx[wedge]]) * _u01(raw[wedge + 1]) + kr._FI[idx[wedge]]
    rhs = np.exp(-0.5 * x[wedge] * x[wedge])
    closest = wedge[np.argsort(np.abs(lhs - rhs) / rhs)[:6]]
    tail = np.flatnonzero(slow & (idx == 0))
    xx = -kr._NOR_INV_R * np.log1p(-_u01(raw[tail + 1]))
    yy = -np.log1p(-_u01(raw[tail + 2]))
    closest_tail = tail[np.argsort(np.abs(2 * yy - xx * xx) / (xx * xx))[:6]]
    for position in np.concatenate([closest, closest_tail]):
        _check_one_draw_at(seed, int(position))


def test_scalar_draws_equal_the_fill():
    state = pcg64_states([77])
    ours = np.array([standard_normal(state, 0) for _ in range(3000)])
    np.testing.assert_array_equal(ours, np.random.default_rng(77).standard_normal(3000))


@pytest.mark.parametrize("seed", [0, 9, [7, 2]])
def test_chunks_equal_one_draw(seed):
    state = pcg64_states_from([seed])
    a, b = np.empty(3), np.empty(997)
    fill_standard_normal(state, 0, a)
    fill_standard_normal(state, 0, b)
    np.testing.assert_array_equal(np.concatenate([a, b]), _draw(seed, 1000))


@settings(max_examples=40, deadline=None)
@given(
    st.one_of(st.integers(0, 2**128 - 1), st.lists(st.integers(0, 2**64 - 1), min_size=1, max_size=4)),
    st.lists(st.integers(0, 700), min_size=1, max_size=6),
)
def test_random_seeds_and_chunkings_match_numpy(seed, chunks):
    state = pcg64_states_from([seed])
    parts = []
    for m in chunks:
        part = np.empty(m)
        fill_standard_normal(state, 0, part)
        parts.append(part)
    total = sum(chunks)
    gen = np.random.default_rng(seed)
    np.testing.assert_array_equal(np.concatenate(parts), gen.standard_normal(total))
    np.testing.assert_array_equal(state[0], pcg64_state(gen))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**64 - 1), st.integers(0, 3000))
def test_written_back_state_continues_numpys_stream(seed, n):
    state = pcg64_states([seed])
    fill_standard_normal(state, 0, np.empty(n))
    gen = set_pcg64_state(np.random.default_rng(), state[0])
    full = np.random.default_rng(seed).standard_normal(n + 500)
    np.testing.assert_array_equal(gen.standard_normal(500), full[n:])


def test_rows_are_independent_streams():
    seeds = [3, 1, 4, 1, 5]
    state = pcg64_states(seeds)
    outs = [np.empty(200) for _ in seeds]
    for k in range(4):  # interleave the rows
        for r in range(len(seeds)):
            fill_standard_normal(state, r, outs[r][50 * k:50 * (k + 1)])
    for r, seed in enumerate(seeds):
        np.testing.assert_array_equal(outs[r], np.random.default_rng(seed).standard_normal(200))


def test_rows_drawn_from_parallel_threads_match_numpy():
    seeds = list(range(100, 108))
    state = pcg64_states(seeds)
    outs = np.empty((len(seeds), 200_000))
    with ThreadPoolExecutor(max_workers=4) as pool:
        list(pool.map(lambda r: fill_standard_normal(state, r, outs[r]), range(len(seeds))))
    for r, seed in enumerate(seeds):
        np.testing.assert_array_equal(outs[r], np.random.default_rng(seed).standard_normal(200_000))


def test_fill_accepts_strided_views():
    out = np.zeros(2000)
    fill_standard_normal(pcg64_states([8]), 0, out[::2])
    np.testing.assert_array_equal(out[::2], np.random.default_rng(8).standard_normal(1000))
    assert not out[1::2].any()


def test_normals_have_unit_moments():
    x = _draw(1, 200_000)
    assert abs(x.mean()) < 0.01 and abs(x.std() - 1.0) < 0.01


def test_tables_are_numpys_ziggurat():
    assert kr._KI.dtype == np.uint64 and kr._WI.dtype == np.float64 and kr._FI.dtype == np.float64
    assert kr._KI.shape == kr._WI.shape == kr._FI.shape == (256,)
    assert kr._FI[0] == 1.0 and np.all(np.diff(kr._FI) < 0)
    assert kr._NOR_R == pytest.approx(3.6541528853610088) and kr._NOR_INV_R == pytest.approx(1 / kr._NOR_R)
    assert not kr._KI.flags.writeable


def test_public_api():
    assert set(kr.__all__) == {
        "PCG64_MULTIPLIER", "fill_standard_normal", "next_double", "next_uint64", "pcg64_state",
        "pcg64_states", "pcg64_states_from", "set_pcg64_state", "standard_normal",
    }
    assert PCG64_MULTIPLIER == 0x2360ED051FC65DA44385DF649FCCF645


def test_the_loops_are_stamped_with_the_generator_they_compile():
    """numba's cache follows only a function's own file: kernel.SOURCES must change with
    kernel_random (compiled into the loops), so that the loops' cache does too."""
    import mecanum.kernel.loop as kernel

    assert kernel.SOURCES == kernel.sources_fingerprint(), f"set kernel.SOURCES = {kernel.sources_fingerprint()!r}"
