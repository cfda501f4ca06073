"""Values every worker of a Dask cluster holds, sent to each worker once: a worker plugin per
value, which the scheduler keeps and hands to every worker, those joining later (a restarted
one, a replacement) included. A task then carries only the value's token, not its bytes (a
data set of the building is 1.4 MB: sent with every run it cost about 14 ms a run), and no
worker loss loses it (Dask's scattered data would be lost with its last holder).

Apart from `bench.core.engine` because it imports Dask's plugin class, which a command that
runs nothing in parallel need not load.
"""

from __future__ import annotations

import pickle
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

HELD: dict[str, bytes] = {}  # a worker's held values, pickled, by token
UNPICKLED: dict[str, Any] = {}  # the last few of them used, unpickled, oldest first
KEEP_UNPICKLED = 16


def value(token: str) -> Any:
    """The value held under `token`, unpickled once (while among the last KEEP_UNPICKLED used)."""
    if token not in UNPICKLED:
        if token not in HELD:
            raise LookupError(f"this worker holds no value {token}: it was released before its last task ran")
        while len(UNPICKLED) >= KEEP_UNPICKLED:
            del UNPICKLED[next(iter(UNPICKLED))]
        UNPICKLED[token] = pickle.loads(HELD[token])
    return UNPICKLED[token]


class Holding(WorkerPlugin):
    """Holds the pickled value `data` under `token` on every worker."""

    def __init__(self, token: str, data: bytes) -> None:
        self.token, self.data = token, data

    def setup(self, worker: Any) -> None:
        HELD[self.token] = self.data

    def teardown(self, worker: Any) -> None:
        HELD.pop(self.token, None)
        UNPICKLED.pop(self.token, None)
