"""The built wheel, not the checkout: its commands find their configs, model configs and subpackages."""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # builds the wheel into a fresh venv and runs its commands

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel_venv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv holding only the wheel; LeRobot and the other dependencies come from this
    interpreter's site-packages through a .pth line (whose own .pth files, among them the
    editable install's finder, are not processed), so nothing of the checkout is importable."""
    work = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--quiet",
                    "-w", str(work), str(ROOT)], check=True, timeout=300)  # fmt: skip
    (wheel,) = work.glob("lerobot_policy_clip_rt-*.whl")
    venv = work / "venv"
    subprocess.run([sys._base_executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    purelib = "import sysconfig; print(sysconfig.get_path('purelib'))"
    site = Path(subprocess.run([str(venv / "bin" / "python"), "-c", purelib], check=True, capture_output=True,
                               text=True).stdout.strip())  # fmt: skip
    (site / "dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), "install", "--no-deps",
                    "--quiet", str(wheel)], check=True, timeout=300)  # fmt: skip
    return venv


def _run(venv: Path, *command: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run([str(venv / "bin" / command[0]), *command[1:]], cwd=cwd, capture_output=True, text=True,
                          timeout=300, env=env)  # fmt: skip


def test_the_wheel_ships_its_configs_and_runs_its_commands(wheel_venv, tmp_path):
    where = _run(wheel_venv, "python", "-c", "import lerobot_clip_rt, lerobot_clip_rt.converters as c;"
                 "from lerobot_clip_rt.demo import DemoConfig; import lerobot_clip_rt.backbone, open_clip;"
                 "print(lerobot_clip_rt.__file__, c.__file__, DemoConfig().train_config.is_file(),"
                 "open_clip.get_model_config('clip-rt-tiny') is not None)", cwd=tmp_path)  # fmt: skip
    assert where.returncode == 0, where.stderr[-2000:]
    package, converters, has_config, has_model = where.stdout.split()
    assert package.startswith(str(wheel_venv)) and converters.startswith(str(wheel_venv)), where.stdout
    assert has_config == has_model == "True"
    demo_help = _run(wheel_venv, "clip-rt-demo", "--help", cwd=tmp_path)
    assert demo_help.returncode == 0 and "--demos_per_task" in demo_help.stdout, demo_help.stderr[-2000:]

    collect = _run(wheel_venv, "clip-rt-teleop", "--tasks=[point]", "--episodes=1", "--operator=scripted",
                   f"--output={tmp_path / 'teleop'}", "--image_size=32", cwd=tmp_path)  # fmt: skip
    assert collect.returncode == 0, collect.stderr[-2000:]
    convert = _run(wheel_venv, "clip-rt-convert", "teleop", f"--inputs=[{tmp_path / 'teleop'}]",
                   f"--output={tmp_path / 'dataset'}", cwd=tmp_path)  # fmt: skip
    assert convert.returncode == 0 and "teleop: episodes=1" in convert.stdout, convert.stderr[-2000:]
    assert (tmp_path / "dataset" / "meta" / "info.json").is_file()
