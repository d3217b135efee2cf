"""LeRobot's own robot-command tests, run on the plugin's robots and teleoperator.

``tests/test_control_robot.py`` (calibrate, teleoperate, record and resume, record and replay) and
``tests/test_rollout.py`` come from the source distribution of the installed LeRobot on the
package index, downloaded here at test time. They import LeRobot's mocks (``tests.mocks``), which
that distribution does not ship; the stand-ins written below hand them ``clip_rt_tabletop`` or
``clip_rt_arm`` (the sim arm in joint mode) and the ``clip_rt_language`` teleoperator instead.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tarfile
from pathlib import Path

import lerobot
import pytest

UPSTREAM_TESTS = ("test_control_robot.py", "test_rollout.py")
MOCK_ONLY = "not thread_safe_robot"
"""Tests that assert the mock robot's own motor names and robot name."""

STAND_INS = {
    "__init__.py": "",
    "fixtures/__init__.py": "",
    "fixtures/constants.py": 'DUMMY_REPO_ID = "dummy/repo"\n',
    "mocks/__init__.py": "",
    "mocks/mock_robot.py": '''"""LeRobot's MockRobot, played by the robot $CLIP_RT_ROBOT names."""
import os
from lerobot_clip_rt.robots import ClipRTArmConfig, ClipRTTabletopConfig


def MockRobotConfig(**_):
    if os.environ["CLIP_RT_ROBOT"] == "clip_rt_arm":
        return ClipRTArmConfig(arm=ClipRTTabletopConfig(control="joints", image_size=32))
    return ClipRTTabletopConfig(image_size=32)
''',
    "mocks/mock_teleop.py": '''"""LeRobot's MockTeleop, played by the language teleoperator reading $CLIP_RT_SAID."""
import os
from lerobot_clip_rt.teleoperators import ClipRTLanguageConfig


def MockTeleopConfig(**_):
    return ClipRTLanguageConfig(input=os.environ["CLIP_RT_SAID"])
''',
}


@pytest.fixture(scope="session")
def upstream_tests(tmp_path_factory) -> Path:
    """A folder holding LeRobot's two test files under ``tests/`` with the stand-in mocks."""
    folder = tmp_path_factory.mktemp("lerobot_upstream")
    subprocess.run([sys.executable, "-m", "pip", "download", f"lerobot=={lerobot.__version__}", "--no-binary",
                    ":all:", "--no-deps", "--quiet", "--dest", str(folder)], check=True)  # fmt: skip
    (sdist,) = folder.glob("lerobot-*.tar.gz")
    with tarfile.open(sdist) as archive:
        members = [m for m in archive.getmembers() if Path(m.name).parent.name == "tests" and
                   Path(m.name).name in UPSTREAM_TESTS]  # fmt: skip
        assert len(members) == len(UPSTREAM_TESTS), f"{sdist.name} lacks {UPSTREAM_TESTS}"
        for member in members:
            member.name = f"tests/{Path(member.name).name}"
            archive.extract(member, folder, filter="data")
    for name, text in STAND_INS.items():
        (folder / "tests" / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / "tests" / name).write_text(text)
    return folder


@pytest.mark.slow  # LeRobot's record, replay and rollout commands, end to end
@pytest.mark.parametrize("robot", ["clip_rt_tabletop", "clip_rt_arm"])
def test_lerobots_robot_command_tests_pass_on_the_plugins_robots(upstream_tests, robot, tmp_path):
    said = tmp_path / "said.txt"
    # One motion, then silence (HOLD, no sim step): LeRobot's test_record_and_resume wants three
    # frames in 0.1 s at 30 fps, and a tabletop motion with its observation takes about 30 ms.
    said.write_text("move left a bit\n")
    env = {**os.environ, "CLIP_RT_ROBOT": robot, "CLIP_RT_SAID": str(said), "HF_LEROBOT_HOME": str(tmp_path)}
    result = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-k", MOCK_ONLY,
         *(f"tests/{name}" for name in UPSTREAM_TESTS)],
        cwd=upstream_tests, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout[-5000:] + result.stderr[-2000:]
    assert " passed" in result.stdout and "skipped" not in result.stdout, result.stdout[-2000:]
