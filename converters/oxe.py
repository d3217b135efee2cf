"""Open X-Embodiment RLDS datasets -> one LeRobotDataset v3 with language supervision.

Each step's action is standardised (``oxe_specs``), labelled with the vocabulary's 7D -> type
rule and becomes: ``action`` = the chosen primitive's 8D lookup vector, ``oxe_action`` = the
standardised 7D action, ``supervision`` = a paraphrase drawn with a seed per episode,
``motion_id`` = the primitive id, task = the instruction. Steps with no dominant motion are
dropped, as the paper does, and counted.

The work is split by shard into ``--jobs`` conversion jobs (datatrove tasks: local processes,
Slurm or Ray). Each job writes its own dataset under the work folder; a finished job is never
redone, so a killed conversion resumes where it stopped. The job datasets are merged in shard order with
LeRobot's ``aggregate_datasets`` and moved into place only when complete, so the result
equals a single-process conversion and the output path never holds a partial dataset.
"""

from __future__ import annotations

import hashlib
import json
import logging
import random
import shutil
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from datatrove.pipeline.base import PipelineStep
from lerobot.datasets.aggregate import aggregate_datasets
from lerobot.utils.constants import ACTION, OBS_STATE
from tqdm import tqdm

from lerobot_clip_rt.supervision import (
    IMAGE_KEY,
    MOTION_ID_KEY,
    SUPERVISION_FEATURES,
    SUPERVISION_KEY,
    TASK_KEY,
    VOCABULARY_FILE,
)
from lerobot_clip_rt.vocabulary import (
    LOOKUP_TABLE,
    NO_MOTION,
    MotionVocabulary,
    label_actions_7d,
    sample_paraphrase,
    type_to_primitive,
)

from .oxe_specs import OxeSpec, instruction, load_specs, parse_selector, select, spec_for, standardize
from .rlds import RldsDataset
from .writer import DatasetWriter, OutputConfig, image_feature, resize_square

OXE_ACTION_KEY = "oxe_action"
REPORT_NAME = "conversion_report.json"


@dataclass
class OxeConvertConfig(OutputConfig):
    # TFDS dataset folders, <data_dir>/<name>/<version>; several make one pretraining mixture.
    inputs: list[Path] = field(default_factory=list)
    # Folder the LeRobotDataset (v3) is written to.
    output: Path = Path("outputs/oxe")
    # Dataset id (<user>/<name>) in its metadata and on the hub.
    repo_id: str = "local/clip_rt_oxe"
    # TFDS split to read (its shards are <name>-<split>.tfrecord-*).
    split: str = "train"
    # Frames are resized to image_size x image_size (the authors stored OXE at 224).
    image_size: int = 224
    # Frame rate written to the dataset; required when the inputs' rates differ (CLIP-RT reads
    # single frames, so a mixture's rate is only metadata).
    fps: float | None = None
    # JSON file of extra or replacement dataset specs (see converters/oxe_specs.py).
    spec_file: Path | None = None
    # Seeds the paraphrase drawn as each frame's supervision text.
    seed: int = 0
    # Conversion jobs (datatrove tasks) the shards are split into; each writes its own part and
    # resumes on its own.
    jobs: int = 1
    # Tasks run at once (local executor: processes).
    workers: int = 1
    # Where the tasks run: local | slurm | ray.
    executor: str = "local"
    # Slurm partition for --executor=slurm (None: the cluster's default).
    slurm_partition: str | None = None
    # Slurm time limit per job.
    slurm_time: str = "24:00:00"
    # Slurm CPUs per task.
    slurm_cpus_per_task: int = 4
    # Task datasets, logs and completion markers; default: next to the output.
    work_dir: Path | None = None
    # raise: stop at the first bad record. skip: leave it out and list it in the report.
    on_error: str = "raise"

    def resolved_work_dir(self) -> Path:
        return self.work_dir or self.output.parent / f".{self.output.name}.work"


@dataclass(frozen=True)
class Source:
    """One input dataset with its spec."""

    dataset: RldsDataset
    spec: OxeSpec

    def record_keys(self) -> set[str]:
        return set(self.spec.keys_by_field().values())


def open_sources(config: OxeConvertConfig) -> list[Source]:
    if not config.inputs:
        raise ValueError("no --inputs given (TFDS dataset folders such as data/fractal20220817_data/0.1.0)")
    specs = load_specs(config.spec_file)
    sources = []
    for directory in config.inputs:
        dataset = RldsDataset(Path(directory), config.split)
        source = Source(dataset, spec_for(dataset.name, specs))
        for field_name, key in source.spec.keys_by_field().items():  # fail early, naming folder and spec field
            if key not in dataset.features:
                raise KeyError(
                    f"{directory}: features.json has no feature {key!r}, which the '{dataset.name}' spec reads as "
                    f"its {field_name!r}; give the dataset a row with the right {field_name.split('[')[0]!r} in a "
                    "--spec_file (see converters/oxe_specs.py)"
                )
        sources.append(source)
    return sources


def dataset_layout(config: OxeConvertConfig, sources: list[Source]) -> tuple[float, str, dict[str, dict]]:
    """(fps, robot_type, features) shared by every task dataset."""
    rates = {s.spec.fps for s in sources}
    if config.fps is None and len(rates) > 1:
        raise ValueError(f"the inputs run at different rates {sorted(rates)}: pass --fps for the mixture")
    fps = config.fps if config.fps is not None else rates.pop()
    robots = {s.spec.robot_type for s in sources}
    robot_type = robots.pop() if len(robots) == 1 else "oxe_mixture"
    size = config.image_size
    features = {IMAGE_KEY: image_feature((size, size, 3))}
    if len(sources) == 1 and sources[0].spec.state:  # a mixture's states differ in meaning and size
        source = sources[0]
        width = sum(_selector_width(source.dataset, s) for s in source.spec.state)
        features[OBS_STATE] = {"dtype": "float32", "shape": (width,), "names": None}
    features[ACTION] = {"dtype": "float32", "shape": (LOOKUP_TABLE.shape[1],), "names": None}
    features[OXE_ACTION_KEY] = {
        "dtype": "float32", "shape": (7,), "names": ["x", "y", "z", "roll", "pitch", "yaw", "gripper"],
    }  # fmt: skip
    features.update(SUPERVISION_FEATURES)
    return fps, robot_type, features


def _selector_width(dataset: RldsDataset, selector: str) -> int:
    key, part = parse_selector(selector)
    spec = dataset.spec(key)
    return len(range(int(np.prod(spec.shape)))[part])


def work_units(sources: list[Source]) -> list[tuple[int, int]]:
    """(source index, shard index) in TFDS read order: the order of the merged dataset."""
    return [(i, j) for i, source in enumerate(sources) for j in range(len(source.dataset.shards))]


def task_units(units: list, rank: int, tasks: int) -> list:
    """A contiguous block of units for task ``rank``, so merging tasks in rank order keeps the order."""
    bounds = np.linspace(0, len(units), tasks + 1).round().astype(int)
    return units[bounds[rank] : bounds[rank + 1]]


class EpisodeConverter:
    """One RLDS episode -> LeRobotDataset frames, with counts for the report."""

    def __init__(self, config: OxeConvertConfig, features: dict):
        self.config = config
        self.with_state = OBS_STATE in features
        self.counts: Counter = Counter()

    def frames(self, source: Source, episode, where: str) -> list[dict]:
        spec, values = source.spec, episode.values
        for selector in spec.selectors():
            block = select(values, selector)
            bad = np.argwhere(~np.isfinite(block))
            if len(bad):
                raise ValueError(f"{where}: {parse_selector(selector)[0]!r} is NaN or inf at step {bad[0][0]}")
        actions, steps = standardize(spec, values)
        types = label_actions_7d(actions)
        kept = types != NO_MOTION
        self.counts["steps"] += len(types)
        self.counts["dropped_no_motion"] += int((~kept).sum())
        if not kept.any():
            self.counts["episodes_without_motion"] += 1
            return []
        text = instruction(spec, values)
        rng = random.Random(f"{self.config.seed}:{source.dataset.name}:{episode.tfds_id}")
        state = np.concatenate([select(values, s) for s in spec.state], axis=1) if self.with_state else None
        rows = np.flatnonzero(kept)
        camera = spec.camera_key()
        images = source.dataset.decode_images([(camera, values[camera][steps[r]]) for r in rows])
        frames = []
        for row, image in zip(rows, images, strict=True):
            step, primitive = steps[row], type_to_primitive(int(types[row]))
            if image.shape[2] == 1:
                image = np.repeat(image, 3, axis=2)
            frame = {
                IMAGE_KEY: resize_square(image, self.config.image_size),
                ACTION: LOOKUP_TABLE[primitive].astype(np.float32),
                OXE_ACTION_KEY: actions[row].astype(np.float32),
                SUPERVISION_KEY: sample_paraphrase(primitive, rng),
                MOTION_ID_KEY: np.array([primitive], dtype=np.int64),
                TASK_KEY: text,
            }
            if state is not None:
                frame[OBS_STATE] = state[step].astype(np.float32)
            frames.append(frame)
        return frames


def convert_units(
    config: OxeConvertConfig, sources: list[Source], units: list[tuple[int, int]], output: Path, desc: str
) -> dict:
    """Convert the given shards into one dataset at ``output``; returns the report part."""
    fps, robot_type, features = dataset_layout(config, sources)
    converter = EpisodeConverter(config, features)
    skipped: list[str] = []
    total = sum(sources[i].dataset.shard_lengths[j] for i, j in units)
    report = {"episodes": 0, "frames": 0, "skipped": skipped}
    with tqdm(total=total, desc=desc, unit="episode") as progress:
        writer = DatasetWriter(output, config.repo_id, fps, features, robot_type, overwrite=True, allow_empty=True)
        with writer:
            for i, j in units:
                source = sources[i]
                shard = source.dataset.shards[j]
                for episode in source.dataset.episodes(
                    shard, source.record_keys(), skipped if config.on_error == "skip" else None
                ):
                    progress.update()
                    where = f"{shard}: record {episode.tfds_id.rsplit('__', 1)[1]}"
                    try:
                        frames = converter.frames(source, episode, where)
                    except (ValueError, KeyError) as err:
                        if config.on_error != "skip":
                            raise
                        skipped.append(str(err))
                        continue
                    if frames:
                        writer.add_episode(frames, where=where)
            report["episodes"], report["frames"] = writer.episodes, writer.frames
    report.update(converter.counts)
    return report


class ConvertShards(PipelineStep):
    """datatrove step: task ``rank`` converts its block of shards into ``tasks/<rank>``."""

    name = "clip-rt: OXE shards -> LeRobotDataset"
    type = "CONVERT"

    def __init__(self, config: OxeConvertConfig):
        super().__init__()
        self.config = config

    def run(self, data=None, rank: int = 0, world_size: int = 1):
        work = self.config.resolved_work_dir()
        sources = open_sources(self.config)
        units = task_units(work_units(sources), rank, world_size)
        report = convert_units(self.config, sources, units, work / "tasks" / f"{rank:05d}", desc=f"task {rank}")
        _write_json(work / "reports" / f"{rank:05d}.json", report)
        return data


class MergeTasks(PipelineStep):
    """datatrove step (one task, after ConvertShards): merge, move into place, push."""

    name = "clip-rt: merge task datasets"
    type = "MERGE"

    def __init__(self, config: OxeConvertConfig):
        super().__init__()
        self.config = config

    def run(self, data=None, rank: int = 0, world_size: int = 1):
        merge(self.config)
        return data


def _write_json(path: Path, payload: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_suffix(".tmp")
    temporary.write_text(json.dumps(payload, indent=2))
    temporary.replace(path)


def _fingerprint(config: OxeConvertConfig) -> dict:
    """What decides the task datasets' content: a work folder is only resumed with the same."""
    keys = ("inputs", "split", "image_size", "fps", "seed", "jobs", "repo_id")  # not on_error: a retry may change it
    described = {k: str(v) for k, v in asdict(config).items() if k in keys}
    if config.spec_file is not None:
        described["spec_file"] = hashlib.sha256(Path(config.spec_file).read_bytes()).hexdigest()
    return described


def merge(config: OxeConvertConfig) -> dict:
    """Aggregate the finished task datasets in rank order into the output; returns the report."""
    work = config.resolved_work_dir()
    parts = [json.loads((work / "reports" / f"{r:05d}.json").read_text()) for r in range(config.jobs)]
    roots = [work / "tasks" / f"{r:05d}" for r in range(config.jobs) if (work / "tasks" / f"{r:05d}").exists()]
    if not roots:
        raise ValueError(f"nothing to write: no episode of {[str(p) for p in config.inputs]} has a labelled step")
    report: dict = {"inputs": [str(p) for p in config.inputs], "jobs": config.jobs, "skipped": []}
    for part in parts:
        report["skipped"] += part.pop("skipped")
        for key, value in part.items():
            report[key] = report.get(key, 0) + value
    staging = config.output.parent / f".{config.output.name}.partial"
    shutil.rmtree(staging, ignore_errors=True)
    aggregate_datasets(
        [f"{config.repo_id}_task{i}" for i in range(len(roots))], config.repo_id, roots=roots, aggr_root=staging
    )
    _write_json(staging / "meta" / REPORT_NAME, report)
    MotionVocabulary.default().to_json(staging / "meta" / VOCABULARY_FILE)  # what motion_id indexes
    if config.output.exists():
        shutil.rmtree(config.output)
    shutil.move(staging, config.output)
    config.publish()
    return report


def _executor(config: OxeConvertConfig, pipeline: list, tasks: int, logs: Path, depends=None):
    if config.executor == "local":
        from datatrove.executor import LocalPipelineExecutor

        return LocalPipelineExecutor(pipeline, tasks=tasks, workers=min(config.workers, tasks), logging_dir=str(logs))
    if config.executor == "slurm":
        from datatrove.executor import SlurmPipelineExecutor

        if not config.slurm_partition:
            raise ValueError("--executor=slurm needs --slurm_partition")
        return SlurmPipelineExecutor(
            pipeline, tasks=tasks, workers=config.workers, time=config.slurm_time, partition=config.slurm_partition,
            cpus_per_task=config.slurm_cpus_per_task, logging_dir=str(logs), job_name=logs.name, depends=depends,
        )  # fmt: skip
    if config.executor == "ray":
        from datatrove.executor import RayPipelineExecutor

        return RayPipelineExecutor(pipeline, tasks=tasks, workers=config.workers, logging_dir=str(logs))
    raise ValueError(f"--executor must be local, slurm or ray, not {config.executor!r}")


def convert(config: OxeConvertConfig) -> dict:
    """Run the whole conversion (resuming a killed one); returns the report's counts."""
    if config.on_error not in ("raise", "skip"):
        raise ValueError("--on_error must be 'raise' or 'skip'")
    if config.jobs < 1 or config.workers < 1:
        raise ValueError("--jobs and --workers must be at least 1")
    if config.output.exists() and not config.overwrite:
        raise FileExistsError(f"{config.output} already exists (pass --overwrite=true to replace it)")
    sources = open_sources(config)
    dataset_layout(config, sources)  # fail before any work on an impossible layout
    work = config.resolved_work_dir()
    fingerprint = _fingerprint(config)
    stamp = work / "config.json"
    if stamp.exists() and json.loads(stamp.read_text()) != fingerprint:
        raise ValueError(f"{work} holds a conversion with other settings; delete it or pass another --work_dir")
    _write_json(stamp, fingerprint)
    logging.info("%d shards of %d dataset(s) in %d job(s)", len(work_units(sources)), len(sources), config.jobs)
    converting = _executor(config, [ConvertShards(config)], config.jobs, work / "logs" / "convert")
    if config.executor == "slurm":  # the merge waits for the conversion jobs on the cluster
        _executor(config, [MergeTasks(config)], 1, work / "logs" / "merge", depends=converting).run()
        return {"submitted_jobs": config.jobs}
    converting.run()
    report = merge(config)
    shutil.rmtree(work)
    return {k: v for k, v in report.items() if k in ("episodes", "frames", "dropped_no_motion")} | {
        "skipped": len(report["skipped"])
    }
