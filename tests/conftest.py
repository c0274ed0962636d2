"""Shared pytest hooks.

A test marked ``@pytest.mark.extra("mujoco")`` (or ``"dask"``, ``"parquet"``) needs that
optional dependency group; where it is not installed the test skips with the one-line
message of :func:`gmpc.errors.require_extra`, which names the extra to install.
"""

from __future__ import annotations

import pytest

from gmpc.errors import MissingExtraError, require_extra


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        for mark in item.iter_markers("extra"):
            try:
                require_extra(mark.args[0], item.name)
            except MissingExtraError as exc:
                item.add_marker(pytest.mark.skip(reason=str(exc)))
