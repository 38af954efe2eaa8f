from __future__ import annotations

import pytest

from tests.models.tiny import single_thread  # noqa: F401  (fixture)


@pytest.fixture(autouse=True)
def _one_thread(single_thread: None) -> None:  # noqa: F811
    """Every test here runs single-threaded (see ``tests.models.tiny.single_thread``)."""
