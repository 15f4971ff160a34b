"""Where the files the package ships (``config/``, ``launch/``) are, however it was installed."""

from __future__ import annotations

import sys
from pathlib import Path

PACKAGE = "fivesix_tracking"


def shipped_file(relative: str) -> Path | None:
    """A file the package ships (e.g. ``config/workcell.yaml``): from the source tree (a clone
    or an editable install), else the ament index's share directory (a colcon install), else
    ``<sys.prefix>/share/fivesix_tracking`` (a pip install); None if none has it."""
    here = Path(__file__).resolve().parents[1] / relative
    if here.is_file():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory

        p = Path(get_package_share_directory(PACKAGE)) / relative
        if p.is_file():
            return p
    except Exception:  # noqa: BLE001 - not in an ament index, or ament_index_python missing
        pass
    p = Path(sys.prefix) / "share" / PACKAGE / relative
    return p if p.is_file() else None
