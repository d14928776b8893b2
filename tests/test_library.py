"""The behaviour library: relative encoding, round trip on disk, clear errors."""

import numpy as np
import pytest

from behaviours.library import (
    LIBRARY_FILE,
    N_CODES,
    N_GENERIC_ACTIONS,
    Library,
    LibraryEntry,
    Table,
    load_library,
    save_library,
)
from world.errors import ImitateError


def entry(label: str, shape: str, seed: int) -> LibraryEntry:
    rng = np.random.default_rng(seed)
    shape_q = (N_CODES, N_GENERIC_ACTIONS + 1)
    perform, guide = (Table(rng.normal(size=shape_q), rng.integers(0, 3, size=shape_q))
                      for _ in range(2))
    return LibraryEntry(label, shape, perform, guide, 4, (0, 1))


def test_round_trip_keeps_policies(tmp_path):
    lib = Library((entry("carried", "ball", 0), entry("falling", "block", 1)))
    save_library(lib, tmp_path / "lib")
    back = load_library(tmp_path / "lib")
    assert [e.key for e in back.entries] == [e.key for e in lib.entries]
    for a, b in zip(lib.entries, back.entries, strict=True):
        for role in ("perform", "guide"):
            mine, theirs = getattr(a, role), getattr(b, role)
            assert np.array_equal(mine.q, theirs.q) and np.array_equal(mine.visits, theirs.visits)
        assert not np.array_equal(b.perform.q, b.guide.q), "each table is kept as its own"
        assert a.layouts == b.layouts and a.n_instances == b.n_instances
    assert back.get("falling", "block") is not None and back.get("falling", "ball") is None
    assert [p.name for p in (tmp_path / "lib").iterdir()] == [LIBRARY_FILE]  # no temp left


def test_missing_library_is_a_clear_error(tmp_path):
    with pytest.raises(ImitateError, match="no behaviour library"):
        load_library(tmp_path)


def test_corrupt_library_is_a_clear_error(tmp_path):
    (tmp_path / LIBRARY_FILE).write_bytes(b"not a zip file")
    with pytest.raises(ImitateError, match="damaged"):
        load_library(tmp_path)


def test_wrong_shape_is_a_clear_error(tmp_path):
    good = entry("carried", "ball", 0).perform
    wrong = Table(np.zeros((3, 3)), np.zeros((3, 3), dtype=int))
    bad = LibraryEntry("carried", "ball", good, wrong, 1, (0,))
    save_library(Library((bad,)), tmp_path)
    with pytest.raises(ImitateError, match="guide Q of shape"):
        load_library(tmp_path)
