"""Request batching for the policy server: requests from several clients that arrive together share
one forward.

One inference thread takes the oldest pending request, then waits a bounded time (`max_wait_s`, a few
ms) for the other requests in progress on the server, and samples them all in one batched forward of
the shared network. Each request brings its own prepared observation and its own starting noise (drawn
from its connection's stream before it was queued), so what a client gets does not depend on who it was
batched with: the same chunk it would get alone, up to float rounding of a batched matmul. With a
single client nothing waits (the wait ends as soon as every request in progress is queued).
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field

import numpy as np
import torch

from deco.runtime import PolicyRuntime

log = logging.getLogger("deco.serve")


@dataclass
class Sampled:
    """One request's chunk and how it was computed."""

    chunk: np.ndarray  # [T, A] float32, not yet checked for finiteness
    queued: float  # perf_counter when submitted
    begin: float  # forward start
    end: float  # forward end
    batch_size: int  # requests in that forward


@dataclass
class _Job:
    batch: dict[str, torch.Tensor]
    noise: torch.Tensor  # [T, A]
    queued: float = field(default_factory=time.perf_counter)
    future: Future = field(default_factory=Future)


class Batcher:
    """The server's inference thread. `in_progress()` says how many requests the server holds that
    may still be submitted (it bounds the wait: once that many are queued there is nothing to wait for).
    """

    def __init__(
        self,
        runtime: PolicyRuntime,
        *,
        max_batch: int = 16,
        max_wait_s: float = 0.005,
        in_progress: Callable[[], int] = lambda: 1,
    ) -> None:
        if max_batch < 1:
            raise ValueError(f"max_batch must be >= 1, got {max_batch}")
        if not 0 <= max_wait_s <= 1:
            raise ValueError(f"the batching wait must be in [0, 1] s, got {max_wait_s}")
        self.runtime = runtime
        self.max_batch = max_batch
        self.max_wait_s = max_wait_s
        self._in_progress = in_progress
        self._jobs: queue.SimpleQueue[_Job | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="deco-infer", daemon=True)
        self._thread.start()

    def submit(self, batch: dict[str, torch.Tensor], noise: torch.Tensor) -> Future:
        """Queue one prepared observation (`PolicyRuntime.to_batch`) with its noise [T, A]; the future
        gives a Sampled."""
        job = _Job(batch, noise)
        self._jobs.put(job)
        return job.future

    def close(self) -> None:
        self._jobs.put(None)
        self._thread.join()

    def _collect(self, first: _Job) -> tuple[list[_Job], bool]:
        jobs, deadline = [first], time.perf_counter() + self.max_wait_s
        while len(jobs) < self.max_batch:
            remaining = deadline - time.perf_counter()
            try:
                if len(jobs) >= self._in_progress() or remaining <= 0:
                    job = self._jobs.get_nowait()  # take what is already queued, wait no more
                else:
                    job = self._jobs.get(timeout=remaining)
            except queue.Empty:
                break
            if job is None:
                return jobs, True
            jobs.append(job)
        return jobs, False

    def _run(self) -> None:
        while True:
            first = self._jobs.get()
            if first is None:
                return
            jobs, stop = self._collect(first)
            self._forward(jobs)
            if stop:
                return

    def _forward(self, jobs: list[_Job]) -> None:
        begin = time.perf_counter()
        try:
            chunks = self.runtime.predict_batch([j.batch for j in jobs], torch.stack([j.noise for j in jobs]))
        except Exception as err:  # the network failed on checked input: every request of it is told
            log.exception("inference failed on a batch of %d", len(jobs))
            for j in jobs:
                j.future.set_exception(err)
            return
        end = time.perf_counter()
        for j, chunk in zip(jobs, chunks):
            j.future.set_result(Sampled(chunk, j.queued, begin, end, len(jobs)))
