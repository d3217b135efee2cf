"""``clip-rt-rollout``: a trained CLIP-RT in the sim with human corrections or LLM guidance
(``lerobot_clip_rt.collaboration``); prints success per correction budget.

Examples::

    clip-rt-rollout --policy_path=outputs/demo/train/clip_rt/run/checkpoints/last/pretrained_model \\
        --env.type=clip_rt_tabletop --env.task=point --corrector=scripted --budgets='[0,2,4]' --episodes=20
    clip-rt-rollout --help
"""

from __future__ import annotations

import json
import logging

from lerobot_clip_rt.collaboration import RolloutConfig, run
from lerobot_clip_rt.errors import parse_config


def main(argv: list[str] | None = None) -> None:
    logging.basicConfig(level=logging.INFO)
    config = parse_config(RolloutConfig, args=argv)
    results = run(config)
    print(f"{'max corrections':>15s} {'success':>8s} {'mean corrections':>17s} {'guidance failures':>18s}")
    for budget, result in results.items():
        print(f"{budget:>15s} {result['success_rate']:8.0%} {result['mean_corrections']:17.1f} "
              f"{result['guidance_failures']:18d}")  # fmt: skip
    if config.record_to:
        config.record_to.mkdir(parents=True, exist_ok=True)
        (config.record_to / "rollout_results.json").write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
