"""Spec TOML round trip (written by tomli-w) for odd strings and keys, and the pin files."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gmpc.errors import ValidationError
from gmpc.spec import Spec

ROOT = Path(__file__).parents[1]

# any text, with the characters a hand-written TOML writer gets wrong over-represented
ODD = st.text(alphabet=st.sampled_from('\n\r\t"\'\\ =[]{}#.ab\u00e9\u03bc\U0001f600\x00\x7f'),
              max_size=12) | st.text(max_size=12)
SCALARS = (ODD | st.booleans() | st.integers(-2**63, 2**63 - 1)
           | st.floats(allow_nan=False) | st.lists(st.integers(-5, 5), max_size=3))
# option names are non-empty strings (Spec validation refuses an empty one)
KEYS = ODD.filter(bool)
OPTIONS = st.dictionaries(KEYS, SCALARS | st.dictionaries(KEYS, SCALARS, max_size=3), max_size=5)


@settings(max_examples=200, deadline=None)
@given(OPTIONS)
def test_solver_options_with_any_strings_and_keys_round_trip(options):
    spec = Spec(solver_options=options)
    text = spec.to_toml()
    back = Spec.from_toml(text)
    assert back == spec
    assert back.solver_options == options
    assert tomllib.loads(text).get("solver_options", {}) == options


def test_round_trip_of_newlines_quotes_and_backslashes_is_exact():
    opts = {'print_level"\n': 'a\\b"c\nd', "a.b": {"c\\": "\t"}, " ": "", "inf": math.inf}
    spec = Spec(Q=(1.0, 2.5, 1e-300), solver_options=opts, robot="turtlebot3")
    text = spec.to_toml()
    assert Spec.from_toml(text) == spec
    assert '[solver_options]' in text and "Q = [" in text


def test_an_option_toml_cannot_hold_is_one_validation_error():
    # None has no TOML form: refused when the spec is made, naming the option
    with pytest.raises(ValidationError, match="solver_options.max_iter"):
        Spec(solver_options={"max_iter": None})


def _pins(path: Path) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for line in path.read_text().splitlines():
        m = re.match(r"([A-Za-z0-9_.-]+)==([^ ;]+)", line)
        if m:
            out.setdefault(m[1].lower().replace("_", "-"), set()).add(m[2])
    return out


def _requirements() -> list[tuple[str, str, str]]:
    """``(group, name, lower bound)`` of every dependency with ``>=`` in pyproject.toml."""
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    groups = {"core": meta["dependencies"], **meta["optional-dependencies"]}
    out = []
    for group, reqs in groups.items():
        for req in reqs:
            m = re.match(r"([A-Za-z0-9_.-]+)(\[[^\]]*\])?>=([^,; ]+)", req)
            if m:
                out.append((group, m[1].lower(), m[3]))
    return out


def test_floors_file_pins_every_lower_bound_exactly():
    """constraints/floors.txt (``make lock``) installs exactly the floors of pyproject.toml."""
    floors = _pins(ROOT / "constraints" / "floors.txt")
    checked = 0
    for group, name, low in _requirements():
        if group == "docs":  # the docs builder is not installed by `make test-min`
            continue
        pins = floors.get(name)
        assert pins is not None, f"{name} ({group}) is not in constraints/floors.txt"
        # a floor such as 1.13 resolves to its first release, 1.13.0
        assert any(p == low or p.startswith(low + ".") or p == low + ".0" for p in pins), (
            f"{name}: floor {low} but floors.txt pins {pins}; run `make lock`")
        checked += 1
    assert checked >= 15


def test_lock_pins_every_dependency_within_its_bounds():
    lock = _pins(ROOT / "constraints" / "lock.txt")
    for group, name, low in _requirements():
        assert name in lock, f"{name} ({group}) is not in constraints/lock.txt; run `make lock`"
        lowest = tuple(int(x) for x in re.findall(r"\d+", low)[:3])
        for pin in lock[name]:
            assert tuple(int(x) for x in re.findall(r"\d+", pin)[:3]) >= lowest, (name, pin)
