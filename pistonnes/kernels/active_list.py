"""The list of designs still running, compacted on the device, one queue at a time.

A batch's designs are split into queues (one per CUDA stream of the launch plan;
one on the CPU): queue q owns the slots ``first_q .. first_q + capacity_q - 1`` of the
active list, and ``running[q]`` designs of them, the first ones, still need cycles.
After settle (kernels/series.py) has said which designs are done, three small kernels,
launched on the queue's own stream, copy the slots of those still RUNNING, in their
order, from one list buffer to the other, and set ``running[q]`` to their number:

- ``count_running``: thread j counts the running designs among list entries
  j TILE .. (j + 1) TILE - 1 of the queue;
- ``tile_offsets``: one thread turns the counts into each tile's first place in the new
  list (an exclusive prefix sum), keeps the old count in ``launched[q]`` and writes the
  new one to ``running[q]``;
- ``scatter_running``: thread j copies its tile's running designs to their places.

A queue whose designs do not all fit in flight at once (Tuning.in_flight, the conveyor
of solver/launch_plan.py) then fills the places left free: ``plan_refill`` (one thread)
counts how many of its waiting designs join, and ``scatter_waiting`` copies them, in the
queue's order, after the running ones and marks the launch cycle they begin at.

Nothing here waits for the host, so a queue's next cycle starts on its stream as soon
as its compaction is done, whatever the other queues are doing (the host learns the
counts later, from copies it does not wait for: solver/runner.py). The integrator and
settle read ``running[q]`` too: a thread whose place in the list is beyond it returns
at once, so a launch may be sized by a count the host knows to be an upper bound.
"""

from __future__ import annotations

import warp as wp

from pistonnes.kernels.cpu_target import baseline
from pistonnes.kernels.series import RUNNING
from pistonnes.kernels.tuning import WARP_CPU_FLAGS

TILE = 256  # list entries a thread of count_running and scatter_running covers
# integers only, so any instruction set gives the same bits: the architecture's named
# baseline, known at import without asking Warp about the CPU (kernels/cpu_target.py)
CPU_OPTIONS = {"cpu_compiler_flags": f"-target-cpu {baseline()} {WARP_CPU_FLAGS}"}


def tiles(count: int) -> int:
    """Threads of count_running and scatter_running for a queue of ``count`` entries."""
    return max(1, -(-int(count) // TILE))


@wp.kernel(module="unique", enable_backward=False, module_options=CPU_OPTIONS)
def count_running(
    active: wp.array(dtype=wp.int32),
    first: int,
    running: wp.array(dtype=wp.int32),
    queue: int,
    state: wp.array(dtype=wp.int32),
    tile_counts: wp.array(dtype=wp.int32),
):
    """tile_counts[j]: how many of the queue's list entries j TILE .. (j + 1) TILE - 1
    (those below running[queue]) name a design whose state is RUNNING."""
    j = wp.tid()
    lo = j * TILE
    hi = wp.min(lo + TILE, running[queue])
    c = int(0)  # noqa: UP018 (Warp: a variable the loop changes)
    for t in range(lo, hi):
        if state[active[first + t]] == RUNNING:
            c += 1
    tile_counts[j] = c


@wp.kernel(module="unique", enable_backward=False, module_options=CPU_OPTIONS)
def tile_offsets(
    tile_counts: wp.array(dtype=wp.int32),
    running: wp.array(dtype=wp.int32),
    launched: wp.array(dtype=wp.int32),
    queue: int,
):
    """One thread: tile_counts becomes each tile's first place in the compacted list;
    launched[queue] keeps the entries the list had, running[queue] gets those running."""
    n = running[queue]
    total = int(0)  # noqa: UP018 (Warp: a variable the loop changes)
    for j in range((n + TILE - 1) // TILE):
        c = tile_counts[j]
        tile_counts[j] = total
        total += c
    launched[queue] = n
    running[queue] = total


@wp.kernel(module="unique", enable_backward=False, module_options=CPU_OPTIONS)
def scatter_running(
    active: wp.array(dtype=wp.int32),
    first: int,
    launched: wp.array(dtype=wp.int32),
    queue: int,
    state: wp.array(dtype=wp.int32),
    tile_counts: wp.array(dtype=wp.int32),
    compacted: wp.array(dtype=wp.int32),
):
    """Copy the running designs of tile j, in their order, to compacted[first + their
    places] (tile_offsets' places)."""
    j = wp.tid()
    lo = j * TILE
    hi = wp.min(lo + TILE, launched[queue])
    place = first + tile_counts[j]
    for t in range(lo, hi):
        i = active[first + t]
        if state[i] == RUNNING:
            compacted[place] = i
            place += 1


@wp.kernel(module="unique", enable_backward=False, module_options=CPU_OPTIONS)
def plan_refill(
    running: wp.array(dtype=wp.int32),
    queue: int,
    width: int,
    size: int,
    taken: wp.array(dtype=wp.int32),
    refill: wp.array2d(dtype=wp.int32),
):
    """One thread, after tile_offsets: of the queue's ``size`` designs, ``taken[queue]``
    have joined; as many of the others as the list has free places below ``width`` (its
    designs in flight) join now. refill[queue] gets (their first place in the list, the
    first of them in the queue's order, their count); running and taken count them."""
    n = running[queue]
    done = taken[queue]
    count = wp.max(0, wp.min(width - n, size - done))
    refill[queue, 0] = n
    refill[queue, 1] = done
    refill[queue, 2] = count
    running[queue] = n + count
    taken[queue] = done + count


@wp.kernel(module="unique", enable_backward=False, module_options=CPU_OPTIONS)
def scatter_waiting(
    order: wp.array(dtype=wp.int32),
    first: int,
    queue: int,
    refill: wp.array2d(dtype=wp.int32),
    k: int,
    begin: wp.array(dtype=wp.int32),
    compacted: wp.array(dtype=wp.int32),
):
    """Thread j: the joining designs j TILE .. (j + 1) TILE - 1 of plan_refill's count,
    from the queue's order (``order``, as the batch was loaded) to their places after
    the running ones; each begins its own cycle 0 at the batch's launch cycle k + 1."""
    j = wp.tid()
    lo = j * TILE
    hi = wp.min(lo + TILE, refill[queue, 2])
    for t in range(lo, hi):
        i = order[first + refill[queue, 1] + t]
        compacted[first + refill[queue, 0] + t] = i
        begin[i] = k + 1


KERNELS = (count_running, tile_offsets, scatter_running, plan_refill, scatter_waiting)
