"""clip-rt-demo end to end at toy size: every stage, the table, the plots, and stage reuse."""

from __future__ import annotations

import json

import pytest

from lerobot_clip_rt.configs import CONFIG_DIR
from lerobot_clip_rt.demo import DemoConfig, run_demo
from lerobot_clip_rt.envs.tasks import TASK_SETS
from lerobot_clip_rt.pretrain import PretrainConfig, pretrain

pytestmark = pytest.mark.slow  # end to end: collection, STA, conversion, lerobot-train, lerobot-eval


def test_demo_runs_every_stage_and_reuses_them(tmp_path, capsys):
    train_config = json.loads((CONFIG_DIR / "demo_tabletop.json").read_text())
    train_config.update(batch_size=4, log_freq=1, save_freq=2)
    (tmp_path / "train.json").write_text(json.dumps(train_config))
    config = DemoConfig(
        output=tmp_path / "demo", tasks=["point"], demos_per_task=2, sta_per_demo=1, steps=2, eval_episodes=1,
        methods=["clip_rt", "zero"], train_config=tmp_path / "train.json",
    )  # fmt: skip
    results = run_demo(config)
    assert set(results) == {"random", "clip_rt", "zero"}
    assert all(results[m]["point"] in (0.0, 100.0) for m in results), results  # one episode: solved or not
    saved = json.loads((tmp_path / "demo" / "results.json").read_text())
    assert saved == results
    for plot in ("success_per_task.png", "training_loss.png", "primitive_tsne.png"):
        assert (tmp_path / "demo" / "plots" / plot).stat().st_size > 1000
    assert "| clip_rt |" in capsys.readouterr().out

    run_demo(config)  # a rerun reuses every finished stage
    assert capsys.readouterr().out.count("reusing") >= 6


def test_demo_ablation_flags_run_on_the_same_data(tmp_path):
    train_config = json.loads((CONFIG_DIR / "demo_tabletop.json").read_text())
    train_config.update(batch_size=4, log_freq=1, save_freq=1)
    (tmp_path / "train.json").write_text(json.dumps(train_config))
    config = DemoConfig(
        output=tmp_path / "demo", tasks=["point"], demos_per_task=2, sta_per_demo=1, steps=1, eval_episodes=1,
        methods=["passive", "action", "clip_rt_plus"], few_shot=[1], single_task=True,
        train_config=tmp_path / "train.json", plus_train_config=tmp_path / "plus.json",
    )  # fmt: skip
    plus_config = json.loads((CONFIG_DIR / "demo_tabletop_plus.json").read_text())
    plus_config.update(batch_size=4, log_freq=1, save_freq=1)
    (tmp_path / "plus.json").write_text(json.dumps(plus_config))
    results = run_demo(config)
    assert set(results) == {"random", "passive", "action", "clip_rt_plus", "clip_rt_1shot", "clip_rt_single"}
    passive = json.loads((tmp_path / "demo/datasets/passive/lerobot/meta/info.json").read_text())
    full = json.loads((tmp_path / "demo/datasets/full/lerobot/meta/info.json").read_text())
    one_shot = json.loads((tmp_path / "demo/datasets/fewshot_1/lerobot/meta/info.json").read_text())
    assert passive["total_episodes"] == 2 < full["total_episodes"]
    assert one_shot["total_episodes"] < full["total_episodes"]
    action_config = json.loads(
        (tmp_path / "demo/train/action/run/checkpoints/last/pretrained_model/config.json").read_text()
    )
    assert action_config["action_representation"] == "tokens"
    plus_run = tmp_path / "demo/train/clip_rt_plus/run/checkpoints/last/pretrained_model"
    plus = json.loads((plus_run / "config.json").read_text())
    assert (plus["type"], plus["chunk_size"], plus["n_action_steps"]) == ("clip_rt_plus", 8, 1)


def test_single_task_policies_share_the_multi_task_policys_steps(tmp_path):
    train_config = json.loads((CONFIG_DIR / "demo_tabletop.json").read_text())
    train_config.update(batch_size=4, log_freq=1, save_freq=1)
    (tmp_path / "train.json").write_text(json.dumps(train_config))
    config = DemoConfig(
        output=tmp_path / "demo", tasks=["point", "pick"], demos_per_task=1, sta_per_demo=1, steps=2, eval_episodes=1,
        methods=[], single_task=True, train_config=tmp_path / "train.json",
    )  # fmt: skip
    results = run_demo(config)
    assert set(results["clip_rt_single"]) == {"point", "pick"}
    for task in ("point", "pick"):
        run = json.loads(
            (tmp_path / f"demo/train/single_{task}/run/checkpoints/last/pretrained_model/train_config.json").read_text()
        )
        assert (run["steps"], run["policy"]["scheduler_decay_steps"]) == (1, 1)  # 2 steps over 2 tasks


def test_sim_pretraining_feeds_zero_and_few_shot_fine_tuning(tmp_path):
    train_config = json.loads((CONFIG_DIR / "demo_tabletop.json").read_text())
    train_config.update(batch_size=4, log_freq=1, save_freq=1)
    (tmp_path / "train.json").write_text(json.dumps(train_config))
    pretrain_config = json.loads((CONFIG_DIR / "pretrain_tabletop.json").read_text())
    pretrain_config.update(batch_size=4, log_freq=1, save_freq=2)
    pretrain_config["policy"]["optimizer_lr"] = 0.002
    (tmp_path / "pretrain.json").write_text(json.dumps(pretrain_config))
    held_out = ["novel", *(task for task in TASK_SETS["common"] if task not in ("point", "pick"))]  # a set name too
    checkpoint = pretrain(PretrainConfig(output=tmp_path / "pretrain", held_out=held_out, demos_per_task=1,
                                         steps=2, train_config=tmp_path / "pretrain.json"))  # fmt: skip
    dataset = json.loads((tmp_path / "pretrain/dataset/lerobot/meta/info.json").read_text())
    assert dataset["total_episodes"] == 2  # one demo of each pretraining task
    pretrained = json.loads((checkpoint / "config.json").read_text())
    # The cosine schedule ends with the run (--steps), not at the config's 3,000 steps.
    assert (pretrained["optimizer_lr"], pretrained["scheduler_decay_steps"]) == (0.002, 2)

    config = DemoConfig(
        output=tmp_path / "demo", tasks=["knock_over"], demos_per_task=2, sta_per_demo=1, steps=1, eval_episodes=1,
        methods=["zero"], few_shot=[1], pretrained=checkpoint, train_config=tmp_path / "train.json",
    )  # fmt: skip
    results = run_demo(config)
    assert set(results) == {"random", "zero", "clip_rt_1shot"}
    run = tmp_path / "demo/train/clip_rt_1shot/run/checkpoints/last/pretrained_model"
    assert json.loads((run / "train_config.json").read_text())["policy"]["pretrained_path"] == str(checkpoint)
    # The fine-tuning run uses the demo's optimiser settings, not the pretraining run's.
    fine_tuned = json.loads((run / "config.json").read_text())
    lr = train_config["policy"]["optimizer_lr"]
    assert (fine_tuned["optimizer_lr"], fine_tuned["scheduler_decay_steps"]) == (lr, 1)
