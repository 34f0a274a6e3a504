"""sdfc.heap: the start-up objects frozen out of the cyclic collector's full collections."""
import gc
import re

from sdfc import heap


def test_freeze_moves_the_objects_alive_before_it_into_the_permanent_generation():
    gc.unfreeze()
    try:
        before = [[i] for i in range(5000)]              # tracked objects that outlive the call
        line = heap.freeze_startup_objects()
        frozen = gc.get_freeze_count()
        assert frozen >= len(before)
        m = re.fullmatch(r"gc: (\d+) start-up objects frozen \(collected in \d+ ms, before tick 0\)", line)
        assert m and int(m.group(1)) == frozen
        after = [[i] for i in range(100)]               # made since: not frozen, the collector still sees them
        gc.collect()
        assert gc.get_freeze_count() == frozen
        assert gc.is_tracked(after[0])
    finally:
        gc.unfreeze()
