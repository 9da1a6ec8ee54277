"""How a fanned-out job's parts are sent to the workers."""

from __future__ import annotations

from collections.abc import Callable

EnqueuePart = Callable[[str, int], None]
"""(job id, part) → the part's task is on the queue."""
