"""The documentation site builds with ``mkdocs build --strict``: no broken link, missing anchor,
unlisted page, or docstring the API reference cannot parse; and the reference documents the
public objects (a ``::: module`` directive silently skips a listed member that no longer exists)."""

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
# API page -> objects it must document (mkdocstrings gives each one an element id of its path).
API_OBJECTS = {
    "wrapper": ["sitcom_gym.wrapper.SITCOM", "sitcom_gym.wrapper.make_sitcom_env"],
    "planning": ["sitcom_gym.planning.policy_guided.PolicyGuidedPlanner", "sitcom_gym.planning.trajopt.SamplingPlanner",
                 "sitcom_gym.planning.envsim.SimBackend", "sitcom_gym.planning.imagined.WorldModelBackend",
                 "sitcom_gym.planning.rewards.OracleReward"],
    "world_model": ["sitcom_gym.world_model.env.WorldModelEnv", "sitcom_gym.world_model.dynamics.load_packaged"],
    "policies": ["sitcom_gym.policies.protocol.Policy", "sitcom_gym.policies.adapters.CallablePolicy",
                 "sitcom_gym.policies.adapters.SB3Policy", "sitcom_gym.policies.vla.VLAPolicy"],
    # sitcom_gym.envs lives in envs/: the reference finds it through setup.cfg's package_dir
    "envs": ["sitcom_gym.envs.base.WidowXEnv", "sitcom_gym.envs.dmc.DMControlEnv",
             "sitcom_gym.envs.expert.ScriptedExpert"],
    "data": ["sitcom_gym.data.episodes.write_episode", "sitcom_gym.data.episodes.read_episode"],
    "eval": ["sitcom_gym.eval.cli.EvalConfig"],
}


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
    for page, objects in API_OBJECTS.items():
        html = (site / "api" / page / "index.html").read_text(encoding="utf-8")
        missing = [name for name in objects if f'id="{name}"' not in html]
        assert not missing, f"docs/api/{page}.md documents none of {missing}"
    wrapper = (site / "api" / "wrapper" / "index.html").read_text(encoding="utf-8")
    assert "SITCOM" in wrapper and "Plans every step" in wrapper  # the class docstring, rendered
    assert ":class:" not in wrapper  # Sphinx roles become inline code
    world_model = (site / "api" / "world_model" / "index.html").read_text(encoding="utf-8")
    assert "<code>action_high</code>" in world_model  # "action_low, action_high: ..." gives one entry each
