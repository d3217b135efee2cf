"""clip-rt-demo end to end at toy size: every stage, the table, the plots, and stage reuse."""

from __future__ import annotations

import json
from pathlib import Path

from lerobot_clip_rt.demo import DemoConfig, run_demo

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def test_demo_runs_every_stage_and_reuses_them(tmp_path, capsys):
    train_config = json.loads((CONFIGS / "demo_tabletop.json").read_text())
    train_config.update(batch_size=4, log_freq=1, save_freq=2)
    (tmp_path / "train.json").write_text(json.dumps(train_config))
    config = DemoConfig(
        output=tmp_path / "demo", tasks=["point"], demos_per_task=2, sta_per_demo=1, steps=2, eval_episodes=1,
        methods=["clip_rt", "zero"], train_config=tmp_path / "train.json",
    )  # fmt: skip
    results = run_demo(config)
    assert set(results) == {"random", "clip_rt", "zero"}
    assert all(0 <= results[m]["point"] <= 100 for m in results)
    saved = json.loads((tmp_path / "demo" / "results.json").read_text())
    assert saved == results
    for plot in ("success_per_task.png", "training_loss.png", "primitive_tsne.png"):
        assert (tmp_path / "demo" / "plots" / plot).stat().st_size > 1000
    assert "| clip_rt |" in capsys.readouterr().out

    run_demo(config)  # a rerun reuses every finished stage
    assert capsys.readouterr().out.count("reusing") >= 6
