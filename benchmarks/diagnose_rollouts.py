"""Where a trained CLIP-RT fails: roll a checkpoint out in the tabletop sim and print, for every
episode, how it ended and the last primitives it chose.

A failed episode is described by the tool's offset from the target object (x, y, z in metres),
whether the fingers are open and whether the target is held: enough to tell a policy that
cycles over the object from one that closes in the wrong place or never descends. Episodes use
the seeds ``lerobot-eval`` uses in the demo (from 1,000,000), so the first 20 are the demo's.
``--every_target`` (point and pick, with distractors) rolls each scene out once per object in it,
the instruction naming that object: a policy that reads the instruction solves them alike, one
that memorised where a scene's demo went solves only the object the scene drew as its target.

Run: ``.venv/bin/python benchmarks/diagnose_rollouts.py outputs/demo/train/clip_rt/run/checkpoints/last/pretrained_model
--task pick --episodes 40`` (about a second per episode).
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch
from lerobot.envs.utils import preprocess_observation
from lerobot.policies.factory import make_pre_post_processors

from lerobot_clip_rt.envs.tabletop import TabletopEnv, count_successes
from lerobot_clip_rt.pipeline import EVAL_SEED
from lerobot_clip_rt.policies.clip_rt import ClipRTPolicy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", help="a pretrained_model folder of a clip_rt policy")
    parser.add_argument("--task", default="pick")
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--image_size", type=int, default=96, help="the camera size the policy was trained on")
    parser.add_argument("--distractors", type=int, default=0)
    parser.add_argument("--last", type=int, default=4, help="how many of the final primitives to print")
    parser.add_argument("--first_seed", type=int, default=EVAL_SEED, help="the first scene (teleop's: 0, 10000, ...)")
    parser.add_argument("--every_target", action="store_true", help="each scene once per object, naming it")
    args = parser.parse_args()

    policy = ClipRTPolicy.from_pretrained(args.checkpoint)
    policy.eval()
    preprocessor, _ = make_pre_post_processors(policy.config, pretrained_path=args.checkpoint)
    env = TabletopEnv(args.task, observation_width=args.image_size, observation_height=args.image_size,
                      distractors=args.distractors)  # fmt: skip
    chosen: list[str] = []

    def act(observation: dict, instruction: str) -> np.ndarray:
        batch = preprocess_observation({"pixels": {"image": observation["pixels"]["image"][None]}})
        primitive = int(policy.score_primitives(preprocessor({**batch, "task": [instruction]}))[0].argmax())
        chosen.append(policy.vocabulary.texts[primitive])
        return policy.actions_of(torch.tensor([primitive]))[0].cpu().numpy()

    solved = rolled_named = solved_named = 0
    for episode in range(args.episodes):
        seed = args.first_seed + episode
        if args.every_target:
            env.reset(seed=seed)  # to count the scene's objects
        for target in range(env.target_choices if args.every_target else 1):
            policy.reset()
            chosen.clear()
            success = count_successes(env, act, 1, seed, target) == 1  # the env is left in its end state
            solved += success and target == 0
            rolled_named += target > 0
            solved_named += success and target > 0
            offset = env.robot.tcp_pose()[0] - env.robot.body_pose(env.episode.target)[0]
            fingers = "open" if env.robot.gripper_open else "closed"
            held = ", holding it" if env.robot.attached == env.episode.target else ""
            ending = "solved" if success else f"tool - target {np.round(offset, 2).tolist()} m, fingers {fingers}{held}"
            print(f"{episode:3d} {env.task_description!r}: {ending}; last: {chosen[-args.last :]}")
    env.close()
    print(f"solved {solved}/{args.episodes}")
    if args.every_target:
        print(f"the instruction naming another object of the scene: solved {solved_named}/{rolled_named}")


if __name__ == "__main__":
    main()
