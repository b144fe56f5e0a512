"""Independent jobs on a few threads, for work that releases the GIL (DuckDB queries,
numpy, file reads)."""

from __future__ import annotations


def map_threads(fn, items, threads: int) -> list:
    """``[fn(x) for x in items]`` on ``threads`` threads (in order; the first error raised)."""
    items = list(items)
    if threads <= 1 or len(items) <= 1:
        return [fn(x) for x in items]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(min(threads, len(items))) as pool:
        return list(pool.map(fn, items))
