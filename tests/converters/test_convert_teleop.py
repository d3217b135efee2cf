"""clip-rt-convert teleop: our episodes and the authors' released layout -> LeRobotDataset v3."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from PIL import Image

from lerobot_clip_rt.converters.teleop import TeleopConvertConfig, convert
from lerobot_clip_rt.data.episodes import episode_directories, episode_meta, read_episode
from lerobot_clip_rt.supervision import VOCABULARY_FILE
from lerobot_clip_rt.vocabulary import LOOKUP_TABLE, PRIMITIVE_TEXTS, MotionVocabulary


def test_converts_collected_and_augmented_episodes(collected, tmp_path, assert_supervision_says_the_action):
    output = tmp_path / "dataset"
    result = subprocess.run(
        [str(Path(sys.executable).parent / "clip-rt-convert"), "teleop",
         f"--inputs=[{collected / 'teleop'},{collected / 'sta'}]", f"--output={output}", "--repo_id=local/tabletop"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    assert "libtorchcodec" not in result.stderr  # images only: LeRobot's video-decoder probe stays quiet
    dataset = LeRobotDataset("local/tabletop", root=output)
    demos = episode_directories(collected / "teleop")
    augmented = episode_directories(collected / "sta")
    assert dataset.meta.total_episodes == len(demos) + len(augmented)
    expected = sum(len(read_episode(d)) for d in demos + augmented)
    assert dataset.meta.total_frames == expected
    first_demo = read_episode(demos[0])
    frame = dataset[0]
    assert frame["supervision"] == first_demo[0].supervision
    assert frame["task"] == first_demo[0].instruction
    assert frame["augmented"].item() == 0 and frame["observation.images.image"].shape == (3, 128, 128)
    np.testing.assert_allclose(frame["action"].numpy(), first_demo[0].action)
    assert int(dataset[len(dataset) - 1]["augmented"]) == 1
    assert set(dataset.meta.tasks.index) >= {first_demo[0].instruction}
    motion_ids = np.array([int(dataset[i]["motion_id"]) for i in range(len(dataset))])
    assert (motion_ids >= 0).mean() > 0.9, "scripted and STA steps are primitives"
    saved = MotionVocabulary.from_json(output / "meta" / VOCABULARY_FILE)  # what the ids index
    assert saved.texts == PRIMITIVE_TEXTS and np.array_equal(saved.actions, LOOKUP_TABLE)
    frames = [dataset[i] for i in range(len(dataset))]
    assert_supervision_says_the_action([f["supervision"] for f in frames], [f["action"].numpy() for f in frames])


def _released_episode(directory: Path, names: list[str], actions: list[list[float]], supervisions: list[str]) -> None:
    directory.mkdir(parents=True)
    for i, (name, action, supervision) in enumerate(zip(names, actions, supervisions, strict=True)):
        Image.fromarray(np.full((24, 24, 3), 10 * i, dtype=np.uint8)).save(directory / f"{name}.png")
        pose = [0.1 * i, 0, 0.3, 0, 0, 0]
        (directory / f"{name}.json").write_text(json.dumps({
            "prev_eef_pose": pose, "eef_pose": pose, "prev_joint": [0] * 6, "joint": [0] * 6,
            "instruction": "Pick the banana", "supervision": supervision, "action": action,
            "image_path": f"{name}.png",
        }))  # fmt: skip


def test_converts_the_authors_released_layout_in_time_order(tmp_path):
    # Names sort "..._38_10" < "..._38_9": time order differs from name order.
    names = ["2024_9_11_13_38_9", "2024_9_11_13_38_10", "2024_9_11_13_39_2", "2024_9_11_13_40_0"]
    actions = [
        [0.0, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],  # recorded with the gripper state, not "keep"
        [0.0, 0.0, -0.1, 0.0, 0.0, 0.0, 0.0, 1.0],
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],  # close
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],  # the final "done" step moves nothing
    ]
    _released_episode(tmp_path / "raw" / "task_0" / "episode_0", names, actions,
                      ["move left a bit", "go down", "grab it", "done"])  # fmt: skip
    counts = convert(TeleopConvertConfig(inputs=[tmp_path], output=tmp_path / "out", repo_id="local/released"))
    assert counts == {"episodes": 1, "frames": 3, "skipped_incomplete": 0}
    dataset = LeRobotDataset("local/released", root=tmp_path / "out")
    assert [dataset[i]["supervision"] for i in range(3)] == ["move left a bit", "go down", "grab it"]
    assert [int(dataset[i]["motion_id"]) for i in range(3)] == [13, 17, 56]
    assert [float(dataset[i]["observation.state"][-1]) for i in range(3)] == [1.0, 1.0, 1.0]
    assert int(dataset[0]["augmented"]) == 0
    np.testing.assert_allclose(dataset[1]["action"].numpy(), actions[1])
    assert LOOKUP_TABLE[17][2] == pytest.approx(-0.1)


def test_bad_input_names_the_file_and_leaves_no_dataset(tmp_path):
    names = ["2024_1_1_0_0_1", "2024_1_1_0_0_2"]
    episode = tmp_path / "raw" / "task_0" / "episode_0"
    _released_episode(episode, names, [[0, 0.05, 0, 0, 0, 0, 0, -1]] * 2, ["left", "left"])
    record = json.loads((episode / f"{names[1]}.json").read_text())
    del record["supervision"]
    (episode / f"{names[1]}.json").write_text(json.dumps(record))
    with pytest.raises(ValueError, match=rf"{names[1]}\.json.*supervision"):
        convert(TeleopConvertConfig(inputs=[tmp_path], output=tmp_path / "out"))
    assert not (tmp_path / "out").exists()
    assert not list(tmp_path.glob(".out.partial*"))


def test_push_to_hub_uploads_the_finished_dataset(tmp_path, monkeypatch):
    """No network here: record what reaches the Hugging Face client instead."""
    import huggingface_hub

    calls = []
    monkeypatch.setattr(huggingface_hub.HfApi, "create_repo", lambda self, **kw: calls.append(("create_repo", kw)))
    monkeypatch.setattr(huggingface_hub.HfApi, "upload_folder", lambda self, **kw: calls.append(("upload", kw)))
    monkeypatch.setattr(huggingface_hub.HfApi, "create_tag", lambda self, *a, **kw: calls.append(("tag", kw)))
    monkeypatch.setattr(huggingface_hub.HfApi, "delete_tag", lambda self, *a, **kw: None)
    monkeypatch.setattr(huggingface_hub.DatasetCard, "push_to_hub", lambda self, **kw: calls.append(("card", kw)))
    names = ["2024_1_1_0_0_1", "2024_1_1_0_0_2"]
    _released_episode(tmp_path / "raw" / "task_0" / "episode_0", names, [[0, 0.05, 0, 0, 0, 0, 0, -1]] * 2,
                      ["left", "left"])  # fmt: skip
    convert(TeleopConvertConfig(inputs=[tmp_path], output=tmp_path / "out", repo_id="me/tabletop", push_to_hub=True))
    kinds = [kind for kind, _ in calls]
    assert kinds[:2] == ["create_repo", "upload"] and "card" in kinds
    upload = dict(calls)["upload"]
    assert upload["repo_id"] == "me/tabletop" and Path(upload["folder_path"]) == tmp_path / "out"
    assert dict(calls)["create_repo"]["repo_type"] == "dataset"


def test_human_teleop_session_records_what_the_person_says(tmp_path, assert_supervision_says_the_action):
    """`clip-rt-teleop --operator=human` on stdin: refused text executes nothing; done ends it."""
    result = subprocess.run(
        [str(Path(sys.executable).parent / "clip-rt-teleop"), "--tasks=[point]", "--episodes=1",
         "--operator=human", f"--output={tmp_path}"],
        input="help\nmove left a lot\nsing me a song\nlower arm a bit\n" + "move arm forward by 20cm\n" * 2 + "done\n",
        capture_output=True, text=True, timeout=300, env={**os.environ, "DISPLAY": ""},
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    assert "not executed" in result.stdout and "instruction: point at the" in result.stdout
    assert "\n  move arm back by 20cm; move arm back by 10cm;" in result.stdout  # help lists the vocabulary
    assert (
        "executed: move arm to the left by 20cm" in result.stdout
        and "executed: move arm forward by 10cm" in result.stdout
    )
    assert "the task is not solved: point at the" in result.stdout
    assert (tmp_path / "current_view.png").exists()
    (episode,) = episode_directories(tmp_path)
    steps = read_episode(episode)
    # The second 20 cm forward hits the workspace's front edge (x 0.75 m) after 10 cm: the frame
    # is labelled with what was executed, and the person's words are kept beside it.
    said = ["move left a lot", "lower arm a bit", "move arm forward by 20cm", "move arm forward by 10cm"]
    assert [s.supervision for s in steps] == said
    np.testing.assert_allclose(steps[0].action, LOOKUP_TABLE[15], atol=1e-4)
    assert steps[1].prev_eef_pose[1] == pytest.approx(0.2, abs=3e-3)
    assert json.loads((episode / f"{steps[3].name}.json").read_text())["utterance"] == "move arm forward by 20cm"
    assert "utterance" not in json.loads((episode / f"{steps[2].name}.json").read_text())
    assert_supervision_says_the_action([s.supervision for s in steps], [s.action for s in steps])
    assert episode_meta(episode)["success"] is False
    with pytest.raises(ValueError, match=r"none of the 1 episodes .* succeeded"):
        convert(TeleopConvertConfig(inputs=[tmp_path], output=tmp_path / "ds", successful_only=True))
    assert convert(TeleopConvertConfig(inputs=[tmp_path], output=tmp_path / "ds"))["episodes"] == 1


def test_ctrl_d_ends_human_teleop_cleanly(tmp_path):
    """EOF mid-episode: a plain message last, the unfinished episode discarded, no renderer noise."""
    result = subprocess.run(
        [str(Path(sys.executable).parent / "clip-rt-teleop"), "--tasks=[point]", "--episodes=2",
         "--operator=human", f"--output={tmp_path}"],
        input="move left a lot\ndone\nlower arm a bit\n",
        capture_output=True, text=True, timeout=300, env={**os.environ, "DISPLAY": ""},
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    assert "Traceback" not in result.stderr and "Exception ignored" not in result.stderr, result.stderr[-2000:]
    assert result.stdout.strip().splitlines()[-1].startswith("stopped: the unfinished episode was discarded")
    (episode,) = episode_directories(tmp_path)
    assert episode_meta(episode)["complete"]


@pytest.mark.slow  # three clip-rt-teleop runs
def test_task_folders_name_their_task_and_a_rerun_reports_existing_episodes(tmp_path):
    teleop = [str(Path(sys.executable).parent / "clip-rt-teleop"), "--operator=scripted", f"--output={tmp_path}"]
    first = subprocess.run([*teleop, "--tasks=[point]", "--episodes=1"], capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr[-2000:]
    assert json.loads((tmp_path / "raw" / "task_0" / "task.json").read_text()) == {"task": "point"}
    again = subprocess.run([*teleop, "--tasks=[point]", "--episodes=2"], capture_output=True, text=True, timeout=300)
    assert "point (" in again.stdout and "task_0): 1 existed, 1 new" in again.stdout, again.stdout
    swapped = subprocess.run([*teleop, "--tasks=[pick]"], capture_output=True, text=True, timeout=300)
    assert swapped.returncode != 0
    assert "holds 'point' episodes, not 'pick'" in swapped.stderr.strip().splitlines()[-1]


def test_convert_help_lists_sources_and_describes_every_option(capsys):
    from lerobot_clip_rt.scripts.clip_rt_convert import main

    main(["--help"])
    listing = capsys.readouterr().out
    assert all(f"  {source} " in listing for source in ("teleop", "oxe", "libero")), listing
    with pytest.raises(SystemExit) as exit_info:
        main(["teleop", "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    for option, words in [("--output", "LeRobotDataset"), ("--fps", "Frame rate"), ("--push_to_hub", "hub")]:
        assert words in text.split(f"\n  {option} ", 1)[1].split("\n  --", 1)[0], option
