"""psychoclick.cli.main.limit_malloc_arenas: the process's malloc setting (issue 15)."""

import sys

import pytest

from psychoclick.cli.main import limit_malloc_arenas


def test_a_users_own_setting_is_left_alone() -> None:
    assert limit_malloc_arenas({"MALLOC_ARENA_MAX": "8"}) is False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_set_on_linux_otherwise() -> None:
    assert limit_malloc_arenas({}) is True
