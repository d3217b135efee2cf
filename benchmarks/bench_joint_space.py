"""CLIP-RT on a joint-space dataset, as most LeRobot datasets are: vocabulary, training, rollout.

The demo's scripted point demonstrations (``outputs/demo/teleop``, from ``make demo``) are written
as an SO-101-style recording: ``observation.state`` the arm's six joint angles (degrees) and its
gripper position (0 open, 100 closed), ``action`` the absolute joint targets the next step reached,
with the joint-mode sim robot's names (``--robot.type=clip_rt_tabletop --robot.control=joints``).
``clip-rt-convert vocabulary`` derives the primitives from those actions (per-axis k-means on the
offsets from the state), ``lerobot-train`` trains CLIP-RT with ``--policy.use_relative_actions``,
and the policy then drives the sim arm in joint space on unseen scenes, against primitives of the
same vocabulary drawn uniformly at random.

Run: ``make demo`` once, then ``.venv/bin/python benchmarks/bench_joint_space.py``.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_pre_post_processors
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_clip_rt.configs import CONFIG_DIR
from lerobot_clip_rt.converters.vocabulary import VocabularyConvertConfig, convert
from lerobot_clip_rt.converters.writer import DatasetWriter, image_feature
from lerobot_clip_rt.data.episodes import episode_directories, episode_meta, read_episode
from lerobot_clip_rt.envs.tabletop import TabletopEnv
from lerobot_clip_rt.pipeline import EVAL_SEED, Stages, train_stage
from lerobot_clip_rt.policies.clip_rt.modeling_clip_rt import ClipRTPolicy
from lerobot_clip_rt.robots.clip_rt_tabletop import joint_state, step_joint_targets
from lerobot_clip_rt.robots.config_clip_rt_tabletop import GRIPPER_CLOSED, JOINT_NAMES
from lerobot_clip_rt.supervision import IMAGE_KEY
from lerobot_clip_rt.vocabulary import gripper_commands_to_states, gripper_states_before


def joint_dataset(teleop: Path, task: str, output: Path) -> Path:
    """The teleop episodes of ``task`` as joint-space frames (state before, targets after each step)."""
    episodes = [folder for folder in episode_directories(teleop) if episode_meta(folder).get("task") == task]
    if not episodes:
        raise ValueError(f"{teleop}: no '{task}' episodes (run `make demo` first)")
    names = {"names": list(JOINT_NAMES)}
    size = read_episode(episodes[0])[0].image().shape
    features = {IMAGE_KEY: image_feature(size), OBS_STATE: {"dtype": "float32", "shape": (7,), **names},
                ACTION: {"dtype": "float32", "shape": (7,), **names}}  # fmt: skip
    with DatasetWriter(output, "local/joints", 5, features, robot_type="clip_rt_tabletop", overwrite=True) as writer:
        for folder in episodes:
            steps = read_episode(folder)
            commands = np.array([step.action[7] for step in steps], dtype=np.float32)
            open_before, open_after = gripper_states_before(commands), gripper_commands_to_states(commands)
            frames = []
            for step, before, after in zip(steps, open_before, open_after, strict=True):
                state = np.append(np.degrees(step.prev_joint), GRIPPER_CLOSED * (1 - before))
                target = np.append(np.degrees(step.joint), GRIPPER_CLOSED * (1 - after))
                frames.append({IMAGE_KEY: step.image(), OBS_STATE: state.astype(np.float32),
                               ACTION: target.astype(np.float32), "task": step.instruction})  # fmt: skip
            writer.add_episode(frames, where=str(folder))
    return output


def rollout(checkpoint: Path | None, vocabulary: np.ndarray, task: str, episodes: int, size: int) -> int:
    """Scenes solved in joint space: the policy's absolute targets, or a random primitive's offset."""
    env, rng, solved = TabletopEnv(task, size, size, distractors=0), np.random.default_rng(0), 0
    policy = ClipRTPolicy.from_pretrained(checkpoint) if checkpoint else None
    if policy is not None:
        preprocessor, postprocessor = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    for episode in range(episodes):
        observation, _ = env.reset(seed=EVAL_SEED + episode)
        if policy is not None:
            policy.reset()
        terminated = truncated = False
        while not (terminated or truncated):
            state = joint_state(env).astype(np.float32)
            if policy is None:
                primitive = vocabulary[rng.integers(len(vocabulary))]  # offsets, and the gripper's position
                target = np.append(state[:6] + primitive[:6], primitive[6])
            else:
                image = torch.from_numpy(observation["pixels"]["image"]).permute(2, 0, 1)[None].float() / 255
                batch = {IMAGE_KEY: image, OBS_STATE: torch.from_numpy(state)[None], "task": [env.task_description]}
                with torch.no_grad():
                    target = postprocessor(policy.select_action(preprocessor(batch)))[0].numpy()
            observation, _, terminated, truncated, _ = step_joint_targets(env, target)
        solved += bool(terminated)
    env.close()
    return solved


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demo", type=Path, default=Path("outputs/demo"), help="a clip-rt-demo output folder")
    parser.add_argument("--output", type=Path, default=Path("outputs/bench_joint_space"))
    parser.add_argument("--task", default="point")
    parser.add_argument("--k", type=int, default=8)
    parser.add_argument("--steps", type=int, help="training steps (default: the demo recipe's)")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--redo", action="store_true")
    args = parser.parse_args()
    stages = Stages(args.output, args.redo, command="bench-joint-space")
    recorded = stages.run("recorded", lambda f: joint_dataset(args.demo / "teleop", args.task, f / "lerobot"),
                          title="1/4 joint-space recording") / "lerobot"  # fmt: skip

    def labelled(folder: Path) -> None:
        counts = convert(VocabularyConvertConfig(dataset=recorded, output=folder / "lerobot", repo_id="local/joints",
                                                 k=args.k, overwrite=True))  # fmt: skip
        (folder / "counts.json").write_text(json.dumps(counts))

    words = stages.run("labelled", labelled, title="2/4 clip-rt-convert vocabulary")
    checkpoint = train_stage(stages, "clip_rt", words / "lerobot", CONFIG_DIR / "demo_tabletop.json", args.steps, 0,
                             overrides={"policy.use_relative_actions": "true"},
                             title="3/4 lerobot-train")  # fmt: skip
    table = json.loads((words / "lerobot" / "meta" / "clip_rt_vocabulary.json").read_text())
    vocabulary = np.array(list(table.values()), dtype=np.float32)
    size = LeRobotDataset("local/joints", root=recorded).meta.features[IMAGE_KEY]["shape"][0]
    results = {"clip_rt": rollout(checkpoint, vocabulary, args.task, args.episodes, size),
               "random primitive": rollout(None, vocabulary, args.task, args.episodes, size)}  # fmt: skip
    counts = json.loads((words / "counts.json").read_text())
    print(f"\n{counts['frames']} frames, {counts['vocabulary']} primitives, L1 {counts['l1_to_original']} degrees")
    print(f"| method | {args.task} (joint space) |\n|---|---|")
    for method, k in results.items():
        print(f"| {method} | {k}/{args.episodes} |")
    (args.output / "results.json").write_text(json.dumps(results))


if __name__ == "__main__":
    main()
