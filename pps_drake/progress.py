"""Progress bars on stderr: off where the caller asks (``progress=False``) and where the
command runs quiet (``pps-drake -q`` sets tqdm's own ``TQDM_DISABLE``, which the processes it
starts inherit)."""

from __future__ import annotations

import os
import sys

from tqdm import tqdm


def bar(total: int, initial: int = 0, desc: str = "", progress: bool = True, unit: str = "it"):
    """A tqdm bar of ``total`` items, ``initial`` of them done (a resumed batch)."""
    quiet = os.environ.get("TQDM_DISABLE", "").lower() not in ("", "0", "false")
    return tqdm(
        total=total,
        initial=initial,
        desc=desc,
        unit=unit,
        disable=quiet or not progress,
        file=sys.stderr,
    )
