"""The paper's 18 tabletop tasks: nine Common (``common.py``) and nine Novel (``novel.py``).

A task is one class: its scene (object kinds drawn from the env's seed), its instruction (phrased
like the paper's: "point at the yellow cup", "push the red dice to the blue dice"), its success
rule, and the scripted operator's plan for it. Adding a task: ``docs/tabletop_sim.md``.
"""

from __future__ import annotations

from lerobot_clip_rt.envs.tasks.base import KIND_OF, REST_HEIGHT, UPSIDE_DOWN_WXYZ, Episode, Task
from lerobot_clip_rt.envs.tasks.common import (
    FlipTask,
    KnockOverTask,
    MoveTask,
    PickTask,
    PlaceTask,
    PointTask,
    PullTask,
    PushTask,
    SlideTask,
)
from lerobot_clip_rt.envs.tasks.novel import (
    CloseLaptopTask,
    DrawLineTask,
    EraseWhiteboardTask,
    HideTask,
    OpenCabinetTask,
    OpenTrashcanTask,
    PlayCarTask,
    PourTask,
    StampTask,
)

__all__ = ["KIND_OF", "REST_HEIGHT", "TASKS", "TASK_SETS", "UPSIDE_DOWN_WXYZ", "Episode", "Task", "expand_task_sets"]

TASKS: dict[str, Task] = {
    task.name: task
    for task in (
        PointTask(), PickTask(), PlaceTask(), PushTask(), MoveTask(), KnockOverTask(), FlipTask(), SlideTask(),
        PullTask(), CloseLaptopTask(), PlayCarTask(), OpenTrashcanTask(), StampTask(), HideTask(),
        DrawLineTask(), EraseWhiteboardTask(), PourTask(), OpenCabinetTask(),
    )
}  # fmt: skip
"""Task name (``--env.task``) -> task."""


TASK_SETS: dict[str, tuple[str, ...]] = {
    "common": ("point", "pick", "place", "push", "move", "knock_over", "flip", "slide", "pull"),
    "novel": (
        "draw_line",
        "pour",
        "open_cabinet",
        "play_car",
        "close_laptop",
        "erase_whiteboard",
        "open_trashcan",
        "stamp",
        "hide",
    ),
}
"""The paper's task sets by name (Fig. 4, in Appendix H's order)."""


def expand_task_sets(names: list[str]) -> list[str]:
    """Task names with every set name (``common``) replaced by its tasks, in order, without repeats."""
    expanded: list[str] = []
    for name in names:
        for task in TASK_SETS.get(name, (name,)):
            if task not in expanded:
                expanded.append(task)
    return expanded
