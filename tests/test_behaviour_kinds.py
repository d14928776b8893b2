"""Behaviour counts by kind (issue 18 item 6): what performing each observed behaviour takes."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from behaviours.instances import BehaviourInstance
from behaviours.report import behaviour_kind, kind_counts, kind_text


def instance(start: int, end: int, moves_items: bool) -> BehaviourInstance:
    return BehaviourInstance(layout=0, item=0, shape="ball", label="rolling", start_slice=0,
                             start=start, end=end, stop_reward=np.zeros(4),
                             moves_items=moves_items)


def learned(inst: BehaviourInstance, reached: bool):
    return SimpleNamespace(instance=inst, attempt=SimpleNamespace(reached=reached))


def test_each_instance_has_one_kind():
    assert behaviour_kind(instance(0, 3, True)) == "moves_item"
    assert behaviour_kind(instance(0, 3, False)) == "moves_cart"
    assert behaviour_kind(instance(2, 2, False)) == "starts_at_end"


def test_counts_and_reached_per_kind():
    items = [learned(instance(0, 3, True), False), learned(instance(0, 3, True), True),
             learned(instance(0, 1, False), True), learned(instance(1, 1, False), True),
             learned(instance(2, 2, False), True), learned(instance(3, 3, False), False)]
    counts = kind_counts(items)
    assert counts == {"moves_item": {"count": 2, "reached": 1},
                      "moves_cart": {"count": 1, "reached": 1},
                      "starts_at_end": {"count": 3, "reached": 2}}
    assert kind_text(counts) == ("2 move an item (1 reached), 1 moves only the cart (1 reached), "
                                 "3 start at their end (2 reached)")
    assert kind_counts([])["moves_item"] == {"count": 0, "reached": 0}
