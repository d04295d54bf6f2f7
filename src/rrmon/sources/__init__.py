"""Frame sources: each yields ``rrmon.frames.Frame`` objects and knows nothing of breathing.

``open_source`` turns a command-line SOURCE into a source object with ``name``,
``expected_frames`` (or None), ``warnings``, ``first_frame(i)`` and iteration over frames.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rrmon.errors import UsageError
from rrmon.sources.file import FileSource


def open_source(spec: str | Path, **options: Any) -> FileSource:
    """Open SOURCE: a video file path (other forms are added by the live sources)."""
    unused = [k for k, v in options.items() if v is not None]
    if unused:
        raise UsageError(f"{spec}: option(s) {', '.join(unused)} do not apply to a video file")
    return FileSource(spec)
