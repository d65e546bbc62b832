"""One BLAS/torch thread for a block: parallel runs share the cores fairly (oversubscribed BLAS
made a 6 s fit take 46 s on 2 cores) and results do not depend on the thread count."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator


@contextlib.contextmanager
def single_threaded() -> Iterator[None]:
    import torch
    from threadpoolctl import threadpool_limits

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with threadpool_limits(limits=1):
            yield
    finally:
        torch.set_num_threads(threads)
