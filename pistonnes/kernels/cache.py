"""``built_once``: functools.cache for the functions that build Warp structs and kernels.

Two threads that build the same kernel at once (a sweep's worker threads, a service's
jobs) must get the same objects: two copies of a struct class are two types to Warp,
and a kernel built from one cannot take the other. functools.cache alone may call the
builder twice when two threads miss the cache together; one re-entrant lock, shared by
every builder (they call one another), makes each build happen once.
"""

from __future__ import annotations

import functools
import threading

_BUILD_LOCK = threading.RLock()


def built_once(builder):
    cached = functools.cache(builder)

    @functools.wraps(builder)
    def build(*args):
        with _BUILD_LOCK:
            return cached(*args)

    build.cache_clear = cached.cache_clear
    return build
