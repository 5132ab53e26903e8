"""The active list of designs still running, compacted on the device per queue
(kernels/active_list.py): it keeps exactly the running designs of each queue, in their
order, within the queue's own slots, and counts them; nothing of another queue moves."""

import numpy as np
import pytest

from pistonnes.kernels import active_list as al
from pistonnes.kernels import wp
from pistonnes.kernels.series import RUNNING, SETTLED, UNSETTLED


def _compact(device, active, spans, counts, state):
    """Run the three compaction kernels for every queue; (compacted list, running, launched)."""
    n = len(active)
    source = wp.array(active, dtype=wp.int32, device=device)
    target = wp.full(n, -1, dtype=wp.int32, device=device)
    running = wp.array(counts, dtype=wp.int32, device=device)
    launched = wp.zeros(len(spans), dtype=wp.int32, device=device)
    state_d = wp.array(state, dtype=wp.int32, device=device)
    for q, (first, capacity) in enumerate(spans):
        tile_counts = wp.zeros(al.tiles(capacity), dtype=wp.int32, device=device)
        dims = al.tiles(capacity)  # the host's upper bound: the queue's capacity
        wp.launch(al.count_running, dim=dims, inputs=[source, first, running, q, state_d, tile_counts], device=device)
        wp.launch(al.tile_offsets, dim=1, inputs=[tile_counts, running, launched, q], device=device)
        inputs = [source, first, launched, q, state_d, tile_counts, target]
        wp.launch(al.scatter_running, dim=dims, inputs=inputs, device=device)
    return target.numpy(), running.numpy(), launched.numpy()


@pytest.mark.parametrize("device", ["cpu", pytest.param("cuda:0", marks=pytest.mark.cuda)])
def test_compaction_keeps_each_queues_running_designs_in_order(device):
    """Three queues of 100, 1,150 and 3,000 slots (one shorter than a tile, the others
    several tiles and a part), each holding a prefix of still-listed designs (the rest of
    its slots left over from earlier compactions), with a random verdict per design: each
    queue's new list is its listed designs whose verdict is RUNNING, in list order, from
    the queue's first slot; the count is theirs; the slots past it and the other queues'
    are not written."""
    rng = np.random.default_rng(3)
    spans = [(0, 100), (100, 1150), (1250, 3000)]
    n = sum(c for _, c in spans)
    active = rng.permutation(n).astype(np.int32)  # threads take designs in any order
    state = rng.choice([RUNNING, SETTLED, UNSETTLED], size=n, p=[0.6, 0.3, 0.1]).astype(np.int32)
    counts = [100, 777, 2049]
    got, running, launched = _compact(device, active, spans, counts, state)
    assert list(launched) == counts
    for q, ((first, capacity), listed) in enumerate(zip(spans, counts, strict=True)):
        designs = active[first : first + listed]
        want = designs[state[designs] == RUNNING]
        assert running[q] == len(want) > 0
        np.testing.assert_array_equal(got[first : first + len(want)], want)
        assert np.all(got[first + len(want) : first + capacity] == -1)


def test_a_queue_with_no_design_listed_stays_empty():
    """A queue whose count is already 0 (all its designs done) writes nothing and stays at 0."""
    active = np.arange(10, dtype=np.int32)
    state = np.full(10, RUNNING, dtype=np.int32)
    got, running, launched = _compact("cpu", active, [(0, 10)], [0], state)
    assert running[0] == 0 and launched[0] == 0
    assert np.all(got == -1)


def test_tiles_cover_every_slot():
    """The threads of a queue's compaction cover its slots: ceil(count / TILE), at least one."""
    assert al.tiles(0) == 1
    assert al.tiles(al.TILE) == 1
    assert al.tiles(al.TILE + 1) == 2
    assert al.tiles(10 * al.TILE - 1) == 10
