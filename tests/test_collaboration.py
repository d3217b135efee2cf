"""clip-rt-rollout: corrections (scripted and human) and LLM guidance against a real local endpoint."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_clip_rt.collaboration import GuidanceConfig, GuidanceError, LLMGuide, RolloutConfig, run
from lerobot_clip_rt.converters.teleop import TeleopConvertConfig, convert
from lerobot_clip_rt.data.episodes import episode_directories, episode_meta, read_episode
from lerobot_clip_rt.envs.configuration_tabletop import ClipRTTabletopEnv
from lerobot_clip_rt.llm import LLMConfig
from lerobot_clip_rt.policies.clip_rt.configuration_clip_rt import ClipRTConfig
from lerobot_clip_rt.policies.clip_rt.modeling_clip_rt import ClipRTPolicy
from lerobot_clip_rt.policies.clip_rt.processor_clip_rt import make_clip_rt_pre_post_processors
from lerobot_clip_rt.scripts.clip_rt_plot import main as plot_main
from lerobot_clip_rt.vocabulary import PRIMITIVE_TEXTS

VALID = "{'Appropriate': ['move arm to the left'], 'Inappropriate': ['move arm to the right', 'move arm back']}"


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """An untrained tiny CLIP-RT saved the way lerobot-train saves one (weights, config, processors)."""
    folder = tmp_path_factory.mktemp("policy")
    config = ClipRTConfig(
        clip_model="clip-rt-tiny", device="cpu",
        input_features={"observation.images.image": PolicyFeature(FeatureType.VISUAL, (3, 128, 128))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (8,))},
    )  # fmt: skip
    torch.manual_seed(0)
    ClipRTPolicy(config).save_pretrained(folder)
    for pipeline in make_clip_rt_pre_post_processors(config):
        pipeline.save_pretrained(folder)
    return folder


def guide(**config) -> LLMGuide:
    return LLMGuide(GuidanceConfig(enable=True, **config), PRIMITIVE_TEXTS)


@pytest.mark.parametrize(
    "reply",
    [VALID, json.dumps({"Appropriate": ["move arm to the left"], "Inappropriate": ["move arm back"]}),
     f"Looking at the image, the cup is on the left.\n```python\n{VALID}\n```"],
)  # fmt: skip
def test_guidance_replies_are_read(reply):
    appropriate, inappropriate = guide().parse(reply)
    assert appropriate == ["move arm to the left"] and "move arm back" in inappropriate


@pytest.mark.parametrize(
    "reply",
    ["move left", "{'Appropriate': 'move arm to the left'}", "{'Appropriate': ['jump'], 'Inappropriate': []}",
     "{'Appropriate': ['move arm to the left'], 'Inappropriate': [}"],
)  # fmt: skip
def test_malformed_guidance_is_refused(reply):
    with pytest.raises(GuidanceError):
        guide().parse(reply)


def test_scores_are_multiplied_by_one_plus_or_minus_alpha_to_the_t():
    scores = torch.full((len(PRIMITIVE_TEXTS),), 0.5)
    left, right = (
        PRIMITIVE_TEXTS.index("move arm to the left by 1cm"),
        PRIMITIVE_TEXTS.index("move arm to the right by 20cm"),
    )
    new = guide().reweight(scores, ["move arm to the left"], ["move arm to the right"], t=2)
    assert new[left] == pytest.approx(0.5 * 1.49) and new[right] == pytest.approx(0.5 * 0.51)
    assert (new[PRIMITIVE_TEXTS.index("raise arm up by 5cm")] == 0.5).item()
    assert int(new.argmax()) in {i for i, t in enumerate(PRIMITIVE_TEXTS) if t.startswith("move arm to the left ")}
    with pytest.raises(ValueError, match="names no primitive"):
        guide(candidates=["wave hello"])


def _config(checkpoint: Path, **overrides) -> RolloutConfig:
    env = ClipRTTabletopEnv(task="point", distractors=0)
    return RolloutConfig(policy_path=checkpoint, env=env, **{"episodes": 3, **overrides})


def test_llm_guidance_steers_the_rollout_and_survives_bad_replies(checkpoint, caplog, chat_server):
    llm = LLMConfig(base_url=chat_server.base_url, model="vision-test", api_key="sk-test-secret", timeout_s=1.0)
    config = _config(checkpoint, episodes=1, guidance=GuidanceConfig(enable=True, llm=llm))
    chat_server.reply = VALID
    events = run(config)["None"]["episodes"][0]["events"]
    assert all(e["executed"].startswith("move arm to the left") for e in events[:3])  # t=0: x2 and x0
    request = chat_server.requests[0]["body"]
    content = request["messages"][1]["content"]
    assert "point at the" in content[0]["text"] and content[1]["image_url"]["url"].startswith("data:image/png")
    assert "move arm to the right" in request["messages"][0]["content"]
    chat_server.raw_body = b"{not json"
    result = run(config)["None"]
    assert result["guidance_failures"] == result["episodes"][0]["steps"] > 0
    chat_server.raw_body, chat_server.delay_s = None, 1.5
    start = time.monotonic()  # every step now waits out the 1 s timeout: a 4-step episode will do
    result = run(replace(config, env=ClipRTTabletopEnv(task="point", distractors=0, episode_length=4)))["None"]
    steps = result["episodes"][0]["steps"]
    assert result["guidance_failures"] == steps and time.monotonic() - start < steps * 1.5 + 30
    assert "CLIP-RT's own scores used" in caplog.text and "sk-test-secret" not in caplog.text


def test_scripted_corrections_respect_the_budget_and_are_saved_as_supervision(
    checkpoint, tmp_path, assert_supervision_says_the_action
):
    config = _config(checkpoint, corrector="scripted", budgets=[0, 2, 1000], record_to=tmp_path / "rollouts")
    results = run(config)
    assert results["0"]["mean_corrections"] == 0
    assert all(e["corrections"] <= 2 for e in results["2"]["episodes"])
    assert results["1000"]["success_rate"] == 1.0  # corrected whenever it strays: the operator's own success
    dataset = tmp_path / "dataset"
    convert(TeleopConvertConfig(inputs=[config.record_to], output=dataset, repo_id="local/rollouts"))
    frames = LeRobotDataset("local/rollouts", root=dataset)
    # --record defaults to corrections: only corrected steps are kept, each with its correction.
    episodes = [ep for budget in ("0", "2", "1000") for ep in results[budget]["episodes"]]
    corrections = [e["correction"] for ep in episodes for e in ep["events"] if "correction" in e]
    assert corrections and frames.meta.total_frames == len(corrections)
    assert frames.meta.total_episodes == sum(1 for ep in episodes if ep["corrections"])
    assert sorted(frames[i]["supervision"] for i in range(len(frames))) == sorted(corrections)
    (tmp_path / "rollout_results.json").write_text(json.dumps(results))
    plot_main(["success", str(tmp_path / "rollout_results.json"), str(tmp_path / "plots" / "budgets.png")])
    assert (tmp_path / "plots" / "budgets.png").stat().st_size > 1000
    recorded = [frames[i] for i in range(len(frames))]
    assert_supervision_says_the_action([f["supervision"] for f in recorded], [f["action"].numpy() for f in recorded])


def test_a_person_corrects_through_the_terminal(checkpoint, tmp_path):
    result = subprocess.run(
        [str(Path(sys.executable).parent / "clip-rt-rollout"), f"--policy_path={checkpoint}",
         "--env.type=clip_rt_tabletop", "--env.task=point", "--episodes=1", "--corrector=human",
         "--max_corrections=1", f"--record_to={tmp_path}", "--record=all"],
        input="raise the arm a tiny bit\n" + "\n" * 40, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    episode = json.loads((tmp_path / "rollout_results.json").read_text())["1"]["episodes"][0]
    assert episode["corrections"] == 1 and episode["events"][0]["correction"] == "raise the arm a tiny bit"
    assert "Enter = accept" in result.stdout
    (directory,) = episode_directories(tmp_path)  # --record=all: every step, the policy's own included
    steps = read_episode(directory)
    assert len(steps) == episode["steps"] and [s.source for s in steps].count("correction") == 1
    assert steps[0].supervision == "raise the arm a tiny bit" and episode_meta(directory)["recorded"] == "all"
