"""Integrity check for checkpoint files, shared by every loader (no heavy imports).

``torch.save`` writes a zip archive whose entries carry CRC-32 checksums, but
``torch.load`` does not verify them: a flipped bit in a weight tensor loads silently
as a different number. :func:`verify_torch_archive` reads every entry and checks its
CRC first, so a damaged checkpoint fails with a ``ValueError`` instead.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path


def verify_torch_archive(path: str | os.PathLike) -> None:
    """Raises ``ValueError`` when ``path`` is not an intact zip archive (``torch.save``'s format).

    Reads the whole file once (CRC-32 is checked at several GB/s, so this costs little next
    to unpickling). Files in torch's legacy (non-zip) format are rejected too: the project
    never writes them, and a truncated zip looks like one.
    """
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            bad_entry = archive.testzip()
    except Exception as err:  # BadZipFile, or OSError/ValueError/EOFError on mangled headers
        raise ValueError(f"Checkpoint {path} is truncated or corrupted (not an intact zip archive: "
                         f"{type(err).__name__}: {err}).") from err
    if bad_entry is not None:
        raise ValueError(f"Checkpoint {path} is corrupted: entry {bad_entry!r} fails its CRC-32 check.")
