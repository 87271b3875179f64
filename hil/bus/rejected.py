"""A frame a node cannot use: counted by kind, the first few of each kind reported as events.

Both sides of the wire count what they refuse the same way (``hil.drive``, ``hil.control``)."""

from __future__ import annotations

from collections.abc import Callable


def count_rejected(rejected: dict[str, int], kind: str, text: str,
                   event: Callable[[str, str], None]) -> None:
    """A frame rejected, counted by kind; the first ten of each kind are events too."""
    rejected[kind] = rejected.get(kind, 0) + 1
    if rejected[kind] <= 10:
        event("frame_rejected", f"{kind}: {text}")
