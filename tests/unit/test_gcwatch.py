"""The service's garbage-collector watch: collections counted and timed, start-up frozen."""

import gc

from auvftc.service.gcwatch import GcWatch


def test_collections_are_counted_and_timed_while_installed():
    watch = GcWatch()
    with watch:
        gc.collect(2)
        gc.collect(0)
    gc.collect(2)  # uninstalled: not counted
    s = watch.stats()
    assert s["collections"][2] == 1 and s["collections"][0] >= 1
    assert s["pause_ms"][2] > 0 and s["max_pause_ms"] >= s["pause_ms"][2]  # the only full collection
    assert gc.callbacks.count(watch._callback) == 0


def test_freeze_takes_every_survivor_out_of_later_full_collections():
    watch = GcWatch()
    try:
        watch.freeze()
        assert watch.stats()["frozen_objects"] == gc.get_freeze_count() > 1000
        survivors = len(gc.get_objects(generation=2))
        assert survivors < watch.frozen / 10  # a full collection now walks a small remainder only
    finally:
        gc.unfreeze()
