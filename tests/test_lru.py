"""The bounded least-recently-used map behind the caches of images met again."""

from __future__ import annotations

import pytest

from companion.lru import Lru


def test_a_hit_renews_its_entry_and_the_oldest_goes_first() -> None:
    lru: Lru[str, int] = Lru(2)
    lru.put("a", 1)
    lru.put("b", 2)
    assert lru.get("a") == 1  # "b" is now the oldest
    lru.put("c", 3)
    assert (lru.get("a"), lru.get("b"), lru.get("c")) == (1, None, 3)
    lru.put("a", 4)  # a new value for a kept key renews it too
    lru.put("d", 5)
    assert (lru.get("a"), lru.get("c"), lru.get("d"), len(lru)) == (4, None, 5, 2)
    lru.clear()
    assert len(lru) == 0 and lru.get("a") is None


def test_size_zero_keeps_nothing_and_a_negative_size_is_refused() -> None:
    lru: Lru[str, int] = Lru(0)
    lru.put("a", 1)
    assert lru.get("a") is None and len(lru) == 0
    with pytest.raises(ValueError, match="size"):
        Lru(-1)
