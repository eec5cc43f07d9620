"""The workers of the MuJoCo C backend: a persistent thread pool plus the calling
thread, each taking the next small contiguous chunk of envs when done with one (envs
cost more or less with their contacts; a static split idles one thread at each of the
syncs per env step). MuJoCo releases the GIL while it steps."""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor


class WorkerPool:
  """Runs ``work(k, lo, hi)`` over contiguous chunks [lo, hi) of ``num_envs`` envs on
  ``num_threads`` workers (k: the worker).

  Args:
    num_envs: Envs to cover.
    num_threads: Workers, the calling thread included.
    chunks_per_thread: About this many chunks per worker.
  """

  def __init__(
    self, num_envs: int, num_threads: int, chunks_per_thread: int = 64
  ) -> None:
    self.num_threads = num_threads
    size = max(1, math.ceil(num_envs / (chunks_per_thread * num_threads)))
    self.chunks = [(a, min(a + size, num_envs)) for a in range(0, num_envs, size)]
    self._pool = ThreadPoolExecutor(
      max(1, num_threads - 1), thread_name_prefix="mujoco-c"
    )

  def run(self, work: Callable[[int, int, int], None]) -> None:
    """``work`` on every chunk; returns when all are done (re-raising a failure)."""
    chunks = iter(self.chunks)  # next() on it is atomic under the GIL

    def worker(k: int) -> None:
      for lo, hi in chunks:
        work(k, lo, hi)

    futures = [self._pool.submit(worker, k) for k in range(1, self.num_threads)]
    worker(0)
    for f in futures:
      f.result()

  def shutdown(self) -> None:
    self._pool.shutdown(wait=False)
