"""Tests of psychoclick.adaptive.checks: what each check accepts and its messages."""

from __future__ import annotations

import re

import numpy as np
import pytest

from psychoclick.adaptive.checks import (
    as_history,
    as_int,
    as_level,
    as_real,
    as_response,
    check_bounds,
    clip,
)
from psychoclick.errors import ParameterError


@pytest.mark.parametrize("value", [True, False, np.bool_(True), 0, 1, np.int64(1)])
def test_response_accepts_bools_and_the_integers_0_and_1(value):
    assert as_response(value, "") is bool(value)


@pytest.mark.parametrize("value", ["no", "yes", 2, -1, 1.0, None])
def test_response_rejects_anything_else(value):
    # bool("no") is True: a string must never pass as an answer
    with pytest.raises(ParameterError, match=re.escape(f"(got trial 3 response={value!r})")):
        as_response(value, "trial 3 ")


def test_real_and_int_reject_bools_and_non_finite_values():
    assert as_real("x", 1) == 1.0 and isinstance(as_real("x", 1), float)
    with pytest.raises(ParameterError, match=r"'x' must be a number \(got x=True\)"):
        as_real("x", True)
    with pytest.raises(ParameterError, match=r"'x' must be finite \(got x=inf\)"):
        as_real("x", float("inf"))
    assert as_int("n", np.int64(3), 1) == 3
    with pytest.raises(ParameterError, match=r"'n' must be an integer \(got n=False\)"):
        as_int("n", False, 0)


def test_level_must_be_positive_only_where_asked():
    assert as_level(0.0, "", positive=False) == 0.0
    with pytest.raises(ParameterError, match=r"'level' must be greater than 0 .*\(got level=0.0\)"):
        as_level(0.0, "", positive=True)


def test_history_is_normalised_to_a_tuple_of_pairs():
    assert as_history([[1, 1], (0.5, np.bool_(False))], positive=False) == (
        (1.0, True),
        (0.5, False),
    )
    with pytest.raises(ParameterError, match=r"'history' must be a sequence .*history='ab'"):
        as_history("ab", positive=False)


def test_clip_and_bounds():
    assert clip(0.5, None, None) == 0.5
    assert clip(-1.0, 0.0, 1.0) == 0.0 and clip(2.0, 0.0, 1.0) == 1.0
    with pytest.raises(
        ParameterError,
        match=re.escape("'start' must be at least 'min_value' (got start=-0.1, min_value=0.0)"),
    ):
        check_bounds(_Bounds(min_value=0.0, max_value=1.0, start=-0.1), "start")


class _Bounds:
    def __init__(self, **kw):
        self.__dict__.update(kw)
