"""Hypothesis strategies shared by the tests: mutated scenario documents."""

from __future__ import annotations

import copy
import tomllib
from importlib import resources

from hypothesis import strategies as st

from mecanum.scenario.files import builtin_scenarios


def _doc(name: str = "paper") -> dict:
    text = resources.files("mecanum").joinpath("scenarios").joinpath(f"{name}.toml").read_text("utf-8")
    return tomllib.loads(text)


leaf = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**20), 10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
)
values = st.recursive(leaf, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=3), max_leaves=8)


def _paths(doc, prefix=()):
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, prefix + (i,))


@st.composite
def mutated(draw):
    doc = copy.deepcopy(_doc(draw(st.sampled_from(sorted(builtin_scenarios())))))
    for _ in range(draw(st.integers(1, 4))):
        paths = [p for p in _paths(doc) if p]
        path = draw(st.sampled_from(paths))
        parent = doc
        for part in path[:-1]:
            parent = parent[part]
        action = draw(st.sampled_from(["set", "delete", "add"]))
        if action == "delete":
            del parent[path[-1]]
        elif action == "add" and isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=10))] = draw(values)
        else:
            value = draw(values)
            if value is None and isinstance(parent, dict):
                del parent[path[-1]]
            elif value is not None:
                parent[path[-1]] = value
    return doc


