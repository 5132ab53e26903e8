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
"""

from __future__ import annotations

import itertools
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..kernels import Tuning, wp
from ..kernels import active_list as al

MIN_STREAM_DESIGNS = 16384  # fewer designs than this a stream: one stream (no tail to fill)
LEAD = 2  # cycles a queue's launches may run ahead of the last count the host has read
RING = LEAD + 2  # pinned slots a queue's count copies rotate through


@dataclass
class Queue:
    """Designs active[first] .. active[first + capacity - 1] of a batch, launched on
    ``stream`` (None: the device's own, the CPU); ``known``, the count of them still
    running that the host last read (an upper bound of the device's)."""

    index: int
    first: int
    capacity: int
    stream: object
    known: int
    tile_counts: object
    events: list = field(default_factory=list)  # one a ring slot (CUDA)
    pending: deque = field(default_factory=deque)  # (cycle, ring slot) copies not yet read


class LaunchPlan:
    """The queues, slices and list buffers of one batch on one device (see the module
    docstring). ``lists`` are two int32 arrays of the batch's slots, the first loaded
    in the order threads take the designs; compaction copies from one to the other.
    ``state`` [n] int32 is settle's verdict per slot (kernels/series.py)."""

    def __init__(self, tuning: Tuning, device: str, n: int, starts: np.ndarray, lists, state):
        self.device = device
        self.is_cuda = wp.get_device(device).is_cuda
        self.slices = max(1, min(tuning.slices, int(np.diff(starts, axis=1).min())))
        streams = max(1, min(tuning.streams, n // MIN_STREAM_DESIGNS))
        own = self.is_cuda and streams > 1
        bounds = np.linspace(0, n, streams + 1).astype(int)
        spans = [(int(a), int(b - a)) for a, b in itertools.pairwise(bounds)]
        self.queues = [
            Queue(
                index=q,
                first=first,
                capacity=count,
                stream=wp.Stream(device) if own else wp.get_stream(device) if self.is_cuda else None,
                known=count,
                tile_counts=wp.zeros(al.tiles(count), dtype=wp.int32, device=device),
            )
            for q, (first, count) in enumerate(spans)
        ]
        for q in self.queues if self.is_cuda else ():
            q.events = [wp.Event(device) for _ in range(RING)]
        self.running = wp.array([q.capacity for q in self.queues], dtype=wp.int32, device=device)
        self.launched = wp.zeros(len(self.queues), dtype=wp.int32, device=device)
        self.readback = (
            wp.zeros(RING * len(self.queues), dtype=wp.int32, device="cpu", pinned=True) if self.is_cuda else None
        )
        self.lists, self.state = lists, state
        self.current = 0  # which of ``lists`` the next launches read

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
        if not self.is_cuda:
            q.known = int(self.running.numpy()[q.index])
            return
        slot = k % RING
        place = slot * len(self.queues) + q.index
        wp.copy(self.readback, self.running, dest_offset=place, src_offset=q.index, count=1, stream=q.stream)
        q.stream.record_event(q.events[slot])
        q.pending.append((k, slot))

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
            q.known = int(self.readback.numpy()[slot * len(self.queues) + q.index])
            q.pending.popleft()
