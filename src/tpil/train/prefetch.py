"""The next training batches, drawn from the sampler in a background thread while the model trains on the
current one."""

from __future__ import annotations

import queue
import threading
from typing import Any

from tpil.data.samplers import MultiViewSampler


class Prefetch:
    """Draws the next batches on a background thread while the current step computes (a streamed split's
    reads overlap the convolutions). Exactly ``count`` batches, in the sampler's order, each with the
    sampler's state after its draw, which the checkpoint saves: the numbers are those of drawing inline."""

    def __init__(self, sampler: MultiViewSampler, count: int, depth: int = 2) -> None:
        self.queue: queue.Queue[Any] = queue.Queue(maxsize=depth)
        self.halt = threading.Event()

        def produce() -> None:
            try:
                for _ in range(count):
                    item = (sampler.sample(), sampler.state())
                    while not self.halt.is_set():
                        try:
                            self.queue.put(item, timeout=0.1)
                            break
                        except queue.Full:
                            continue
                    if self.halt.is_set():
                        return
            except BaseException as e:  # handed to the training thread
                self.queue.put(e)

        self.thread = threading.Thread(target=produce, name="tpil-prefetch", daemon=True)
        self.thread.start()

    def next(self) -> tuple[Any, dict[str, Any]]:
        item = self.queue.get()
        if isinstance(item, BaseException):
            raise item
        return item

    def stop(self) -> None:
        self.halt.set()
        self.thread.join(timeout=5)
