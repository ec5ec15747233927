"""Test-wide setup: find the local Menagerie copy and keep progress bars and torchrl quiet."""

import os
from pathlib import Path

_shared = Path(__file__).resolve().parents[2] / "shared" / "menagerie"
if "MENAGERIE_ROOT" not in os.environ and (_shared / "trossen_wx250s").is_dir():
    os.environ["MENAGERIE_ROOT"] = str(_shared)
os.environ.setdefault("SITCOM_NO_PROGRESS", "1")
os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")
