"""clip-rt-convert oxe: RLDS shards read without TensorFlow, standardised, labelled, converted in parallel."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_clip_rt.converters.oxe import REPORT_NAME, OxeConvertConfig, convert
from lerobot_clip_rt.converters.oxe_specs import OXE_SPECS, OxeSpec, standardize
from lerobot_clip_rt.converters.rlds import RldsDataset
from lerobot_clip_rt.converters.tfrecord import parse_example, read_records, serialize_example, write_records
from lerobot_clip_rt.vocabulary import LOOKUP_TABLE, label_actions_7d, phrase_to_primitive

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "oxe_rlds"
NAMES = ("fractal20220817_data", "berkeley_autolab_ur5", "taco_play", "viola", "jaco_play")


def folder(name: str) -> Path:
    return FIXTURES / name / "0.1.0"


def copy_fixture(name: str, tmp_path: Path) -> Path:
    target = tmp_path / "data" / name / "0.1.0"
    shutil.copytree(folder(name), target)
    for path in target.iterdir():
        path.chmod(0o644)
    return target


def rewrite_record(shard: Path, index: int, edit) -> None:
    """Parse every record of ``shard``, let ``edit`` change record ``index``, write them back."""
    examples = [parse_example(payload) for _, payload in read_records(shard)]
    edit(examples[index])
    write_records(shard, [serialize_example(example) for example in examples])


def frames_of(root: Path) -> list[dict]:
    dataset = LeRobotDataset("local/oxe", root=root)
    return [dataset[i] for i in range(len(dataset))]


def assert_same_frames(first: list[dict], second: list[dict]) -> None:
    assert len(first) == len(second)
    for a, b in zip(first, second, strict=True):
        assert a.keys() == b.keys()
        for key in a:
            if hasattr(a[key], "numpy"):
                np.testing.assert_array_equal(a[key].numpy(), b[key].numpy(), err_msg=key)
            else:
                assert a[key] == b[key], key


@pytest.mark.parametrize("name", NAMES)
def test_reader_reproduces_what_tensorflow_decodes(name):
    expected = json.loads((FIXTURES / f"{name}.expected.json").read_text())
    dataset = RldsDataset(folder(name))
    image_keys = [k for k, spec in dataset.features.items() if spec.kind == "image"]
    action_keys = [k for k in dataset.features if k.startswith("steps/action")]
    keys = [*image_keys, *action_keys, expected["language_key"], "steps/is_last", "steps/is_terminal", "steps/reward"]
    episodes = [e for shard in dataset.shards for e in dataset.episodes(shard, keys)]
    assert len(episodes) == len(expected["episodes"]) == dataset.num_episodes
    for episode, reference in zip(episodes, expected["episodes"], strict=True):
        assert episode.tfds_id == reference["tfds_id"]
        assert episode.length == reference["num_steps"]
        assert episode.values[expected["language_key"]][0] == reference["language_instruction"]
        for flag in ("is_first", "is_last", "is_terminal"):
            assert episode.values[f"steps/{flag}"].tolist() == reference[flag]
        assert episode.values["steps/reward"].astype(np.float64).tolist() == reference["reward"]
        for t, action in enumerate(reference["actions"]):
            parts = action if isinstance(action, dict) else {"": action}
            for part, value in parts.items():
                key = f"steps/action/{part}" if part else "steps/action"
                np.testing.assert_array_equal(episode.values[key][t].astype(np.float64), np.asarray(value, np.float64))
        for key in image_keys:  # JPEG frames must match TF's fast integer IDCT bit for bit
            decoded = [dataset.decode_image(key, data) for data in episode.values[key]]
            assert [hashlib.sha256(image.tobytes()).hexdigest() for image in decoded] == reference["image_sha256"][key]
            assert decoded[0].dtype == np.dtype(reference["image_dtype"][key])
            assert list(decoded[0].shape) == reference["image_shape"][key]


def test_tfrecord_framing_round_trips_and_checks_both_crcs(tmp_path):
    shard = tmp_path / "x.tfrecord"
    write_records(shard, [b"first", b"second record"])
    assert [payload for _, payload in read_records(shard)] == [b"first", b"second record"]
    data = bytearray(shard.read_bytes())
    data[3] ^= 1  # inside the first length
    shard.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"x\.tfrecord: record 0: length CRC"):
        list(read_records(shard))


@pytest.mark.parametrize(
    ("convention", "stored", "absolute"),
    [
        ("close_event", [0, 0, 1, 0, 0, -1, 0], [1, 1, 0, 0, 0, 1, 1]),
        ("close_event", [0, 0, -1, 0], [0, 0, 1, 1]),  # opened first: it started closed
        ("close_event", [0, 0, 0], [1, 1, 1]),
        ("closed", [-1, -1, 1, 1, -1], [1, 1, 0, 0, 1]),
        ("open", [-1, 1, 1, -1], [0, 1, 1, 0]),
    ],
)
def test_gripper_conventions_become_one_open_zero_closed(convention, stored, absolute):
    spec = OxeSpec(camera="image", fps=10, robot_type="r", translation="action[0:3]", gripper="action[3:4]",
                   gripper_convention=convention)  # fmt: skip
    stored = np.asarray(stored, dtype=np.float64)
    action = np.concatenate([np.zeros((len(stored), 3)), stored[:, None]], axis=1)
    actions, steps = standardize(spec, {"steps/is_first": np.zeros(len(stored)), "steps/action": action})
    assert actions[:, 6].tolist() == absolute and steps.tolist() == list(range(len(stored)))


def test_state_deltas_and_quaternions_standardise():
    pose = np.array([[0, 0, 0, 0, 0, 3.1], [0.05, 0, 0, 0, 0, -3.1], [0.05, 0.02, 0, 0, 0, -3.1]])
    bridge = OXE_SPECS["bridge"]
    values = {"steps/is_first": np.zeros(3), "steps/observation/state": np.concatenate([pose, np.ones((3, 1))], 1),
              "steps/action/world_vector": np.zeros((3, 3)), "steps/action/rotation_delta": np.zeros((3, 3)),
              "steps/action/open_gripper": np.ones(3)}  # fmt: skip
    actions, steps = standardize(bridge, values)
    assert steps.tolist() == [1]  # the first step dropped, the last has no next pose
    np.testing.assert_allclose(actions[0], [0, 0.02, 0, 0, 0, 0, 1], atol=1e-9)
    quaternion = OXE_SPECS["furniture_bench_dataset_converted_externally_to_rlds"]
    half_turn_z = [0, 0, np.sin(0.25), np.cos(0.25), 0]
    values = {"steps/is_first": np.zeros(1), "steps/action": np.array([[0.1, 0, 0, *half_turn_z]])}
    actions, _ = standardize(quaternion, values)
    np.testing.assert_allclose(actions[0], [0.1, 0, 0, 0, 0, 0.5, 1], atol=1e-9)


def test_converts_one_dataset_with_language_supervision(tmp_path):
    output = tmp_path / "fractal"
    result = subprocess.run(
        [str(Path(sys.executable).parent / "clip-rt-convert"), "oxe", f"--inputs=[{folder(NAMES[0])}]",
         f"--output={output}", "--repo_id=local/oxe", "--image_size=32"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    report = json.loads((output / "meta" / REPORT_NAME).read_text())
    dataset = LeRobotDataset("local/oxe", root=output)
    assert dataset.meta.fps == 3 and dataset.meta.robot_type == "google_robot"
    assert report["steps"] == 35 and dataset.meta.total_frames == 35 - report["dropped_no_motion"] > 0
    source = RldsDataset(folder(NAMES[0]))
    spec = OXE_SPECS[NAMES[0]]
    expected_frames = []
    for shard in source.shards:
        for episode in source.episodes(shard, ["steps/action/world_vector", "steps/action/rotation_delta",
                                               "steps/action/gripper_closedness_action"]):  # fmt: skip
            actions, _ = standardize(spec, episode.values)
            expected_frames += [a for a, t in zip(actions, label_actions_7d(actions), strict=True) if t >= 0]
    phrases = phrase_to_primitive()
    for i, expected in enumerate(expected_frames):
        frame = dataset[i]
        np.testing.assert_allclose(frame["oxe_action"].numpy(), expected, rtol=1e-6)
        motion = int(frame["motion_id"])
        np.testing.assert_array_equal(frame["action"].numpy(), LOOKUP_TABLE[motion])
        assert phrases[frame["supervision"].lower()] == motion
        assert frame["observation.images.image"].shape == (3, 32, 32) and frame["observation.state"].shape == (8,)
    assert dataset[0]["task"] == "move blue chip bag near apple"


def test_parallel_jobs_and_a_mixture_equal_one_process(tmp_path):
    inputs = [folder(name) for name in ("viola", "jaco_play", "taco_play")]
    common = {"inputs": inputs, "image_size": 24, "fps": 10, "repo_id": "local/oxe"}
    convert(OxeConvertConfig(output=tmp_path / "one", **common))
    convert(OxeConvertConfig(output=tmp_path / "three", jobs=3, workers=2, **common))
    single, parallel = frames_of(tmp_path / "one"), frames_of(tmp_path / "three")
    assert_same_frames(single, parallel)
    assert "observation.state" not in single[0]  # a mixture's states differ in size and meaning
    instructions = {json.loads((FIXTURES / f"{p.parent.name}.expected.json").read_text())["episodes"][0]
                    ["language_instruction"] for p in inputs}  # fmt: skip
    assert instructions <= {f["task"] for f in single}
    assert not (tmp_path / ".three.work").exists()
    with pytest.raises(ValueError, match="different rates"):
        convert(OxeConvertConfig(output=tmp_path / "no_fps", **{**common, "fps": None}))


@pytest.mark.slow  # starts a local Ray cluster
def test_the_ray_executor_converts_frame_by_frame_like_the_local_one(tmp_path):
    import ray

    common = {"inputs": [folder("viola"), folder("jaco_play")], "image_size": 24, "fps": 10, "repo_id": "local/oxe"}
    convert(OxeConvertConfig(output=tmp_path / "local", **common))
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)  # a local Ray instance on this machine
    try:
        convert(OxeConvertConfig(output=tmp_path / "ray", executor="ray", jobs=2, workers=2, **common))
    finally:
        ray.shutdown()
    assert_same_frames(frames_of(tmp_path / "local"), frames_of(tmp_path / "ray"))


def test_the_slurm_executor_submits_an_array_job_and_a_dependent_merge(tmp_path, monkeypatch):
    """No cluster here: a stand-in `sbatch` on PATH records what datatrove hands it and answers
    as sbatch does; the jobs are not run."""
    bin_dir, calls = tmp_path / "bin", tmp_path / "calls"
    bin_dir.mkdir()
    calls.mkdir()
    (bin_dir / "sbatch").write_text(
        "#!/bin/sh\nn=$(ls " + str(calls) + " | wc -l)\n"
        "for last; do :; done\n"
        f'{{ echo "$@"; cat "$last"; }} > {calls}/call_$n\n'
        'echo "Submitted batch job $((41 + n))"\n'
    )
    (bin_dir / "sbatch").chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}:{os.environ['PATH']}")
    config = OxeConvertConfig(inputs=[folder("viola")], output=tmp_path / "out", image_size=24, jobs=2, workers=2,
                              executor="slurm", slurm_partition="gpu", slurm_time="02:00:00",
                              slurm_cpus_per_task=3)  # fmt: skip
    assert convert(config) == {"submitted_jobs": 2}
    jobs = [path.read_text() for path in sorted(calls.iterdir())]  # datatrove adds a stats job after each
    (convert_job,) = [job for job in jobs if "#SBATCH --job-name=convert" in job and "launch_pickled" in job]
    (merge_job,) = [job for job in jobs if "#SBATCH --job-name=merge" in job and "launch_pickled" in job]
    for directive in ("--partition=gpu", "--time=02:00:00", "--cpus-per-task=3", "--array=0-1%2"):  # 2 tasks, 2 at once
        assert f"#SBATCH {directive}\n" in convert_job, convert_job
    assert "--array=0-0%" in merge_job and "--dependency=afterok:41" in merge_job.splitlines()[0], merge_job
    assert not config.output.exists()  # written only when the merge job has run on the cluster


def test_a_killed_conversion_resumes_only_unfinished_tasks(tmp_path, capfd):
    source = copy_fixture("viola", tmp_path)
    shard = source / "viola-train.tfrecord-00001-of-00002"
    intact = shard.read_bytes()
    shard.write_bytes(intact[: len(intact) // 2])  # the second task dies on a truncated shard
    config = OxeConvertConfig(inputs=[source], output=tmp_path / "out", image_size=24, jobs=2, repo_id="local/oxe")
    with pytest.raises(Exception, match="truncated"):
        convert(config)
    assert not config.output.exists()
    assert (config.resolved_work_dir() / "tasks" / "00000" / "meta").is_dir()
    shard.write_bytes(intact)
    capfd.readouterr()
    config.on_error = "skip"  # a retry may choose another on_error: it does not change finished tasks
    convert(config)
    assert "Skipping 1 already completed tasks" in capfd.readouterr().err
    assert not config.resolved_work_dir().exists()
    reference = OxeConvertConfig(inputs=[folder("viola")], output=tmp_path / "ref", image_size=24, repo_id="local/oxe")
    convert(reference)
    assert_same_frames(frames_of(config.output), frames_of(reference.output))


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        ("crc", r"record 1: data CRC mismatch"),
        ("missing", r"record 1: missing feature 'steps/observation/agentview_rgb'"),
        ("nan", r"record 1: 'steps/action/world_vector' is NaN or inf at step 2"),
        ("empty", r"record 1: empty episode"),
    ],
)
def test_bad_input_names_shard_record_and_key_and_can_be_skipped(tmp_path, damage, message):
    source = copy_fixture("viola", tmp_path)
    shard = source / "viola-train.tfrecord-00000-of-00002"
    if damage == "crc":
        data = bytearray(shard.read_bytes())
        data[-10] ^= 0xFF  # inside the last record's payload
        shard.write_bytes(bytes(data))
    elif damage == "missing":
        rewrite_record(shard, 1, lambda example: example.pop("steps/observation/agentview_rgb"))
    elif damage == "nan":
        rewrite_record(shard, 1, lambda example: example["steps/action/world_vector"].__setitem__(7, np.nan))
    else:
        rewrite_record(shard, 1, lambda example: [example.__setitem__(k, v[:0]) for k, v in example.items()])
    config = OxeConvertConfig(inputs=[source], output=tmp_path / "out", image_size=24, repo_id="local/oxe")
    with pytest.raises(Exception, match=f"{shard.name}: {message}"):
        convert(config)
    assert not config.output.exists() and not (tmp_path / ".out.partial").exists()
    shutil.rmtree(config.resolved_work_dir())
    config.on_error = "skip"
    counts = convert(config)
    report = json.loads((config.output / "meta" / REPORT_NAME).read_text())
    assert counts["skipped"] == 1 and counts["episodes"] == 2
    assert len(report["skipped"]) == 1 and shard.name in report["skipped"][0]


def test_a_spec_field_naming_a_missing_feature_is_named_with_the_fix(tmp_path):
    """As for a dataset that stores its instruction at steps/language_instruction and a row that says otherwise."""
    row = {"camera": "agentview_rgb", "fps": 20, "robot_type": "franka", "translation": "action/world_vector",
           "rotation": "action/rotation_delta", "gripper": "action/gripper_closedness_action",
           "gripper_convention": "closed", "language": "language_instruction"}  # fmt: skip
    (tmp_path / "specs.json").write_text(json.dumps({"viola": row}))
    config = OxeConvertConfig(inputs=[folder("viola")], output=tmp_path / "out", spec_file=tmp_path / "specs.json")
    with pytest.raises(KeyError, match=r"no feature 'steps/language_instruction', which the 'viola' spec reads as "
                                       r"its 'language'; .*'language'.* --spec_file"):  # fmt: skip
        convert(config)
    assert not config.output.exists()


def test_dataset_without_a_spec_is_refused_until_a_spec_file_adds_it(tmp_path):
    source = copy_fixture("viola", tmp_path)
    info = json.loads((source / "dataset_info.json").read_text())
    renamed = tmp_path / "data" / "my_robot" / "0.1.0"
    renamed.parent.mkdir(parents=True)
    shutil.move(source, renamed)
    for shard in renamed.glob("viola-*"):
        shard.rename(renamed / shard.name.replace("viola", "my_robot"))
    (renamed / "dataset_info.json").write_text(json.dumps({**info, "name": "my_robot"}))
    config = OxeConvertConfig(inputs=[renamed], output=tmp_path / "out", image_size=24, repo_id="local/oxe")
    with pytest.raises(KeyError, match=r"no OXE spec for dataset 'my_robot'.*--spec_file"):
        convert(config)
    spec_file = tmp_path / "specs.json"
    spec_file.write_text(json.dumps({"my_robot": {
        "camera": "eye_in_hand_rgb", "fps": 20, "robot_type": "my_arm", "translation": "action/world_vector",
        "gripper": "action/gripper_closedness_action", "gripper_convention": "closed", "translation_scale": 0.05,
    }}))  # fmt: skip
    config.spec_file = spec_file
    counts = convert(config)
    dataset = LeRobotDataset("local/oxe", root=config.output)
    assert counts["episodes"] == 3 and dataset.meta.robot_type == "my_arm"
    assert (dataset[0]["oxe_action"][3:6] == 0).all()  # no rotation selector: zeros


@pytest.mark.slow  # two-process accelerate training
def test_pretraining_config_trains_on_two_processes_with_accelerate(tmp_path):
    dataset = tmp_path / "oxe"
    convert(OxeConvertConfig(inputs=[folder("viola"), folder("jaco_play")], output=dataset, image_size=32, fps=10))
    bin_dir = Path(sys.executable).parent
    config = Path(__file__).resolve().parents[2] / "configs" / "pretrain_oxe.json"
    result = subprocess.run(
        [str(bin_dir / "accelerate"), "launch", "--multi_gpu", "--num_processes=2", "--num_machines=1",
         "--mixed_precision=no", "--dynamo_backend=no", str(bin_dir / "lerobot-train"), f"--config_path={config}",
         "--policy.clip_model=clip-rt-tiny", "--policy.clip_pretrained=null", "--policy.device=cpu",
         "--policy.use_amp=false", f"--dataset.root={dataset}", "--steps=3", "--batch_size=4", "--num_workers=0",
         "--log_freq=1", "--save_freq=3", f"--output_dir={tmp_path / 'train'}"],
        capture_output=True, text=True, timeout=600, env={**os.environ, "ACCELERATE_USE_CPU": "1"},
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    log = result.stdout + result.stderr
    assert "Effective batch size: 4 x 2 = 8" in log
    # the loss compares the batch gathered from both processes
    sizes = [float(part.split(":")[1]) for part in log.split() if part.startswith("contrastive_batch:")]
    assert sizes == [8.0, 8.0, 8.0]
    assert (tmp_path / "train" / "checkpoints" / "000003" / "pretrained_model" / "model.safetensors").is_file()
