"""How a batch's engine cycles are launched: queues, slices, and the active list.

A batch's designs are split into queues, one per CUDA stream (Tuning.streams, none
shorter than MIN_STREAM_DESIGNS; one queue on the CPU). A queue runs on its own stream
for the whole batch, cycle after cycle, each cycle in Tuning.slices launches; from the
first cycle that can end a design's window on, each cycle ends with settle and the
compaction of the queue's part of the active list (kernels/active_list.py), on the same
stream. Nothing in that chain waits for the host or for another queue: while one
queue's last wave of a cycle drains, the others' launches fill the SMs it leaves idle.

The host sizes each launch by the count of running designs it last read (an upper
bound: a thread beyond the device's count returns at once). Those counts come back by
copies into pinned memory that the host does not wait for, except to stay at most
LEAD cycles ahead of a queue (so that its launches never run far past its designs'
needs). On the CPU every launch is synchronous, and the count is read after each
compaction.

The conveyor. A batch whose designs need very different numbers of cycles (a lightly
damped pendulum warms up for up to max_warmup_cycles, a damped one for 20-40:
solver/warmup.py) would run its last cycles with a few long designs on an emptying GPU.
So a queue keeps at most ``width`` designs in flight (Tuning.in_flight, over the
queues): they start with those of the longest least warm-up (``longest_first``: the
batch's designs dealt to the queues in turn, so each queue gets its share of long ones),
and each compaction hands the places it frees to the next waiting designs
(kernels/active_list.py), which begin their own cycle 0 at the next launch cycle (the
kernels run each design's own cycle, k - begin). What a design computes does not
depend on when it starts: the bits are those of every design in flight at once
(tests/test_tuning.py). On the CPU all designs are in flight (a thread runs them one
after another anyway), unless a tuning says otherwise.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from pistonnes.kernels import Tuning, wp
from pistonnes.kernels import active_list as al
from pistonnes.kernels.tuning import IN_FLIGHT_WAVES

MIN_STREAM_DESIGNS = 16384  # fewer designs than this a stream: one stream (no tail to fill)
LEAD = 2  # cycles a queue's launches may run ahead of the last count the host has read
RING = LEAD + 2  # pinned slots a queue's count copies rotate through


def designs_a_wave(tuning: Tuning, device: str) -> int:
    """Designs a CUDA device's SMs hold at once for the kernel of ``tuning``: its SMs x
    min_blocks blocks of block_dim threads (2,048 threads an SM where the tuning asks no
    blocks an SM)."""
    per_sm = tuning.min_blocks * tuning.block_dim if tuning.min_blocks else 2048
    return wp.get_device(device).sm_count * per_sm


def queue_sizes(tuning: Tuning, n: int) -> list[int]:
    """Designs of each queue (stream) of a batch of n: Tuning.streams queues (none of
    fewer than MIN_STREAM_DESIGNS designs), sizes within one of each other."""
    streams = max(1, min(tuning.streams, n // MIN_STREAM_DESIGNS))
    return [n // streams + (q < n % streams) for q in range(streams)]


def in_flight(tuning: Tuning, device: str, n: int) -> int:
    """Designs of a batch of n in flight at once (Tuning.in_flight, resolved: None is
    IN_FLIGHT_WAVES waves on a CUDA device, all on the CPU)."""
    if tuning.in_flight is None:
        return n if not wp.get_device(device).is_cuda else min(n, IN_FLIGHT_WAVES * designs_a_wave(tuning, device))
    return n if tuning.in_flight == 0 else min(n, tuning.in_flight)


def longest_first(least: np.ndarray, sizes: list[int]) -> np.ndarray:
    """The conveyor's order of a batch's slots: slot order stably sorted by least warm-up
    ``least`` [cycles], longest first, then dealt to the queues of ``sizes`` in turn (so
    each queue takes its share of the long ones), each queue's part contiguous."""
    ranked = np.argsort(-np.asarray(least, dtype=np.int64), kind="stable").astype(np.int32)
    queues = len(sizes)
    return np.concatenate([ranked[q::queues] for q in range(queues)]).astype(np.int32)


@dataclass
class Queue:
    """The designs order[first] .. order[first + capacity - 1] of a batch, launched on
    ``stream`` (None: the device's own, the CPU), at most ``width`` of them in flight in
    active[first] .. active[first + width - 1]; ``known``, the count of them still
    running that the host last read (an upper bound of the device's: ``width`` while
    some may still join), ``waiting`` whether the host last read designs yet to join."""

    index: int
    first: int
    capacity: int
    width: int
    stream: object
    known: int
    tile_counts: object
    waiting: bool = False
    events: list = field(default_factory=list)  # one a ring slot (CUDA)
    pending: deque = field(default_factory=deque)  # (cycle, ring slot) copies not yet read


class LaunchPlan:
    """The queues, slices and list buffers of one batch on one device (see the module
    docstring). ``lists`` are two int32 arrays of the batch's slots, the first loaded
    in the order threads take the designs (``order``: the conveyor's, self.load_order,
    when it runs); compaction copies from one to the other. ``state`` [n] int32 is settle's
    verdict per slot (kernels/series.py), ``begin`` [n] int32 the launch cycle each
    design's cycle 0 runs at (zero when loaded)."""

    def __init__(self, tuning: Tuning, device: str, n: int, starts: np.ndarray, lists, state, order, begin):
        self.device = device
        self.is_cuda = wp.get_device(device).is_cuda
        self.slices = max(1, min(tuning.slices, int(np.diff(starts, axis=1).min())))
        sizes = queue_sizes(tuning, n)
        own = self.is_cuda and len(sizes) > 1
        flying = in_flight(tuning, device, n)
        self.conveyor = flying < n
        firsts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(int)
        self.queues = []
        for q, (first, count) in enumerate(zip(firsts, sizes, strict=True)):
            width = count if not self.conveyor else max(1, min(count, -(-flying * count // n)))
            self.queues.append(
                Queue(
                    index=q,
                    first=int(first),
                    capacity=count,
                    width=width,
                    stream=wp.Stream(device) if own else wp.get_stream(device) if self.is_cuda else None,
                    known=width,
                    waiting=width < count,
                    tile_counts=wp.zeros(al.tiles(width), dtype=wp.int32, device=device),
                )
            )
        self.sizes = sizes
        for q in self.queues if self.is_cuda else ():
            q.events = [wp.Event(device) for _ in range(RING)]
        self.running = wp.array([q.width for q in self.queues], dtype=wp.int32, device=device)
        self.taken = wp.array([q.width for q in self.queues], dtype=wp.int32, device=device)
        self.refill = wp.zeros((len(self.queues), 3), dtype=wp.int32, device=device)
        self.launched = wp.zeros(len(self.queues), dtype=wp.int32, device=device)
        self.readback = (
            wp.zeros(2 * RING * len(self.queues), dtype=wp.int32, device="cpu", pinned=True) if self.is_cuda else None
        )
        self.lists, self.state, self.order_d, self.begin = lists, state, order, begin
        self.current = 0  # which of ``lists`` the next launches read

    def load_order(self, least: np.ndarray) -> np.ndarray | None:
        """The order to load the batch's slots in: the conveyor's (longest_first) when it
        runs, else None (slot order)."""
        return longest_first(least, self.sizes) if self.conveyor else None

    @property
    def turns(self) -> int:
        """Designs one place of the active list may run one after another (a queue's
        capacity / width, rounded up): the batch takes at most this many times the run's
        cycles of launch cycles."""
        return max(-(-q.capacity // q.width) for q in self.queues)

    @property
    def active(self):
        return self.lists[self.current]

    @property
    def finished(self) -> bool:
        return all(q.known == 0 for q in self.queues)

    def live(self, k: int):
        """The queues with designs to launch at cycle k, after each has caught up to
        within LEAD cycles of the counts the device wrote."""
        for q in self.queues:
            self._read(q, k - LEAD)
            if q.known > 0:
                yield q

    def compact(self, q: Queue, k: int) -> None:
        """After settle of cycle k on q's stream: copy its running designs into the other
        list buffer (kernels/active_list.py) and start the copy of their count home."""
        source, target = self.active, self.lists[1 - self.current]
        dims = al.tiles(q.known)
        common = dict(device=self.device, stream=q.stream)
        wp.launch(
            al.count_running,
            dim=dims,
            inputs=[source, q.first, self.running, q.index, self.state, q.tile_counts],
            **common,
        )
        wp.launch(al.tile_offsets, dim=1, inputs=[q.tile_counts, self.running, self.launched, q.index], **common)
        wp.launch(
            al.scatter_running,
            dim=dims,
            inputs=[source, q.first, self.launched, q.index, self.state, q.tile_counts, target],
            **common,
        )
        if q.waiting:  # the places left free go to the queue's next designs
            wp.launch(
                al.plan_refill,
                dim=1,
                inputs=[self.running, q.index, q.width, q.capacity, self.taken, self.refill],
                **common,
            )
            wp.launch(
                al.scatter_waiting,
                dim=al.tiles(q.width),
                inputs=[self.order_d, q.first, q.index, self.refill, k, self.begin, target],
                **common,
            )
        if not self.is_cuda:
            self._take(q, int(self.running.numpy()[q.index]), int(self.taken.numpy()[q.index]))
            return
        slot = k % RING
        place = 2 * (slot * len(self.queues) + q.index)
        for offset, counts in enumerate((self.running, self.taken)):
            wp.copy(self.readback, counts, dest_offset=place + offset, src_offset=q.index, count=1, stream=q.stream)
        q.stream.record_event(q.events[slot])
        q.pending.append((k, slot))

    @staticmethod
    def _take(q: Queue, running: int, taken: int) -> None:
        """The host's bound on q's running designs from counts the device wrote."""
        q.waiting = taken < q.capacity
        q.known = q.width if q.waiting else running

    def swap(self) -> None:
        """The next cycle reads the list the compactions wrote."""
        self.current = 1 - self.current

    def _read(self, q: Queue, upto: int) -> None:
        """Take the counts of q's finished copies, waiting for those of cycles <= upto."""
        while q.pending:
            cycle, slot = q.pending[0]
            if cycle <= upto:
                wp.synchronize_event(q.events[slot])
            elif not q.events[slot].is_complete:
                return
            place = 2 * (slot * len(self.queues) + q.index)
            running, taken = (int(x) for x in self.readback.numpy()[place : place + 2])
            self._take(q, running, taken)
            q.pending.popleft()
