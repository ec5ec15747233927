"""The documentation site builds with ``mkdocs build --strict``: no broken link, missing anchor,
unlisted page, or docstring the API reference cannot parse."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("mkdocs", reason="the docs extra is not installed (pip install -e '.[docs]')")
pytest.importorskip("material", reason="mkdocs-material is not installed (pip install -e '.[docs]')")
pytest.importorskip("mkdocstrings_handlers.python", reason="mkdocstrings[python] is not installed "
                                                           "(pip install -e '.[docs]')")

ROOT = Path(__file__).resolve().parents[1]
GUIDES = ("wrapping", "planning", "world_model", "rewards", "training", "evaluation", "guarantees")


def test_site_builds_strictly_with_guides_and_api_reference(tmp_path):
    site = tmp_path / "site"
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    build = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
                           cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, f"mkdocs build --strict failed:\n{build.stdout}\n{build.stderr}"

    assert (site / "index.html").is_file()
    for guide in GUIDES:
        assert (site / "guide" / guide / "index.html").is_file(), f"guide page {guide!r} missing"
    for page in ("RESULTS", "CHANGELOG"):
        assert (site / page / "index.html").is_file(), f"{page} missing"
    wrapper = (site / "api" / "wrapper" / "index.html").read_text(encoding="utf-8")
    assert "SITCOM" in wrapper and "make_sitcom_env" in wrapper  # rendered from the docstrings
    assert ":class:" not in wrapper  # Sphinx roles become inline code
    envs = (site / "api" / "envs" / "index.html").read_text(encoding="utf-8")
    assert "DMControlEnv" in envs  # sitcom_gym.envs lives in envs/: found through setup.cfg's package_dir
    world_model = (site / "api" / "world_model" / "index.html").read_text(encoding="utf-8")
    assert "<code>action_high</code>" in world_model  # "action_low, action_high: ..." gives one entry each
