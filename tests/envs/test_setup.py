"""Installation layout, headless GL selection and the Menagerie model lookup."""

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_wheel_keeps_envs_and_trainers_inside_the_namespace(tmp_path):
    # Build from a copy so the build/ folder setuptools leaves never lands in the checkout.
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".venv", ".git", "outputs", "build", "*.egg-info",
                                                             "__pycache__", "*.hdf5"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                    "-w", str(tmp_path), str(src)], check=True)
    (wheel,) = tmp_path.glob("sitcom_gym-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names}
    assert "envs" not in tops and "trainers" not in tops, tops
    assert "sitcom_gym/envs/base.py" in names and "sitcom_gym/envs/tasks/put_carrot_on_plate.py" in names
    assert "sitcom_gym/trainers/common.py" in names
    shipped = sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "sitcom_gym" / "checkpoints").glob("*.pt"))
    assert all(name in names for name in shipped), shipped  # package data travels with the wheel


def test_import_is_light():
    code = "import sys, sitcom_gym; print(sorted(m for m in ('torch', 'mujoco', 'torchrl') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_gl_backend_is_chosen_when_unset():
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    code = "import os, sitcom_gym.envs; print(os.environ['MUJOCO_GL'])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env).stdout
    assert out.strip() in ("egl", "osmesa")


def test_gl_error_says_how_to_fix(monkeypatch):
    from sitcom_gym.envs import gl

    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(gl, "_loadable", lambda backend: False)
    with pytest.raises(RuntimeError, match="libegl1"):
        gl.select_backend()


def test_missing_menagerie_model_says_how_to_fix(monkeypatch, tmp_path):
    from sitcom_gym.envs.robot import load_arm_spec

    monkeypatch.setenv("MENAGERIE_ROOT", str(tmp_path))
    with pytest.raises(FileNotFoundError, match="MENAGERIE_ROOT"):
        load_arm_spec()


def test_renders_when_another_library_imported_mujoco_first():
    # torchrl imports mujoco (binding its GL context class) before sitcom_gym picks a backend.
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    code = ("import torchrl.envs, sys; assert 'mujoco' in sys.modules\n"
            "from sitcom_gym.envs import WidowXEnv\n"
            "obs, _ = WidowXEnv('put_carrot_on_plate', image_size=32).reset(seed=0)\n"
            "print(obs['image'].std() > 0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0 and out.stdout.strip() == "True", out.stderr[-2000:]
