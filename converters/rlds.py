"""RLDS datasets in the TFDS on-disk format, read without TensorFlow.

A dataset folder ``<name>/<version>/`` holds ``dataset_info.json`` (splits and shard
lengths), ``features.json`` (the feature tree) and TFRecord shards whose records are one
episode each. Decoding follows what ``tfds.builder_from_directory(...).as_dataset()``
returns, pixel for pixel: JPEG frames go through libjpeg-turbo with the fast integer IDCT
(TensorFlow's default ``dct_method``), PNG frames are lossless (imagecodecs' libpng on
zlib-ng, about 2.4x faster than OpenCV's build on 480x640 frames), and float32 "images" are
4-channel PNGs holding the little-endian float bytes, as TFDS writes them. An episode's
frames are decoded on a thread pool.
"""

from __future__ import annotations

import json
import os
import zlib
from collections.abc import Collection, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import imagecodecs
import numpy as np
import simplejpeg

from .tfrecord import RecordError, parse_example, read_records

STEPS = "steps/"
IS_FIRST = "steps/is_first"  # every RLDS step has it: its length is the episode length
_TFDS_CLASSES = {
    "tensorflow_datasets.core.features.tensor_feature.Tensor": "tensor",
    "tensorflow_datasets.core.features.scalar.Scalar": "tensor",
    "tensorflow_datasets.core.features.image_feature.Image": "image",
    "tensorflow_datasets.core.features.text_feature.Text": "text",
}
_FEATURE_TREES = {
    "tensorflow_datasets.core.features.features_dict.FeaturesDict",
    "tensorflow_datasets.core.features.dataset_feature.Dataset",
    "tensorflow_datasets.core.features.sequence_feature.Sequence",
}


@dataclass(frozen=True)
class FeatureSpec:
    """One leaf of ``features.json``, flattened to its record key (``steps/observation/image``)."""

    key: str
    kind: str  # tensor | image | text
    shape: tuple[int, ...]
    dtype: str
    encoding: str  # tensors: none | bytes | zlib; images: the declared format (png when absent)

    @property
    def per_step(self) -> bool:
        return self.key.startswith(STEPS)


def _leaves(node: dict, prefix: str) -> Iterator[FeatureSpec]:
    cls = node.get("pythonClassName", "")
    if cls in _FEATURE_TREES:
        if "sequence" in node:
            yield from _leaves(node["sequence"]["feature"], prefix)
        else:
            for name, child in node["featuresDict"]["features"].items():
                yield from _leaves(child, f"{prefix}{name}/")
        return
    key = prefix.rstrip("/")
    if cls not in _TFDS_CLASSES:
        raise ValueError(f"features.json: {key}: unsupported feature class {cls!r}")
    kind = _TFDS_CLASSES[cls]
    if kind == "text":
        yield FeatureSpec(key, kind, (), "string", "none")
        return
    body = node["image"] if kind == "image" else node["tensor"]
    shape = tuple(int(d) for d in body.get("shape", {}).get("dimensions", []))
    encoding = node.get("image", {}).get("encodingFormat", "png") if kind == "image" else body.get("encoding", "none")
    yield FeatureSpec(key, kind, shape, body["dtype"], encoding)


@dataclass
class Episode:
    """One decoded record. Step tensors are (T, *shape) arrays, text is ``list[str]``, images
    stay encoded (``list[bytes]``, decode with :meth:`RldsDataset.decode_image`)."""

    tfds_id: str
    length: int
    values: dict[str, np.ndarray | list]


class RldsDataset:
    """A TFDS dataset folder: its feature specs, its shards in TFDS read order, its episodes."""

    def __init__(self, directory: Path, split: str = "train"):
        self.directory = Path(directory)
        for required in ("dataset_info.json", "features.json"):
            if not (self.directory / required).is_file():
                raise FileNotFoundError(f"{self.directory}: no {required} (expected a TFDS <name>/<version> folder)")
        info = json.loads((self.directory / "dataset_info.json").read_text())
        self.name: str = info["name"]
        self.version: str = info.get("version", self.directory.name)
        tree = json.loads((self.directory / "features.json").read_text())
        self.features = {spec.key: spec for spec in _leaves(tree, "")}
        self.split = split
        self.shards, self.shard_lengths = self._shards(info, split)

    def _shards(self, info: dict, split: str) -> tuple[list[Path], list[int]]:
        splits = {s["name"]: s for s in info.get("splits", [])}
        if split not in splits:
            raise ValueError(f"{self.directory}: no split {split!r} in dataset_info.json (has {sorted(splits)})")
        lengths = [int(n) for n in splits[split]["shardLengths"]]
        count = len(lengths)
        paths = [
            self.directory / f"{self.name}-{split}.{info.get('fileFormat', 'tfrecord')}-{i:05d}-of-{count:05d}"
            for i in range(count)
        ]
        missing = [p.name for p in paths if not p.is_file()]
        if missing:
            raise FileNotFoundError(f"{self.directory}: {len(missing)} missing shard(s), e.g. {missing[0]}")
        return paths, lengths

    @property
    def num_episodes(self) -> int:
        return sum(self.shard_lengths)

    def spec(self, key: str) -> FeatureSpec:
        if key not in self.features:
            raise KeyError(f"{self.directory}: features.json has no feature {key!r}")
        return self.features[key]

    def episodes(self, shard: Path, keys: Collection[str], skipped: list[str] | None = None) -> Iterator[Episode]:
        """Decode ``keys`` of every record of ``shard``; errors name the shard, record and key.

        With a ``skipped`` list, unreadable records are noted there and skipped instead of raising
        (after a broken length or a truncated file, the rest of the shard is unreadable).
        """
        keys = {IS_FIRST, *keys}
        specs = [self.spec(key) for key in keys]
        expected = self.shard_lengths[self.shards.index(shard)]
        count = 0
        try:
            for index, payload in read_records(shard, tolerate_corrupt=skipped is not None):
                count = index + 1
                where = f"{shard}: record {index}"
                try:
                    if isinstance(payload, RecordError):
                        raise payload
                    yield self._episode(payload, specs, where, f"{shard.name}__{index}")
                except ValueError as err:
                    if skipped is None:
                        raise
                    skipped.append(str(err))
        except RecordError as err:
            if skipped is None:
                raise
            skipped.append(f"{err}; rest of the shard skipped")
            return
        if count != expected:
            message = f"{shard}: {count} records, dataset_info.json announces {expected} (truncated shard?)"
            if skipped is None:
                raise ValueError(message)
            skipped.append(message)

    def _episode(self, payload: bytes, specs: list[FeatureSpec], where: str, tfds_id: str) -> Episode:
        raw = parse_example(payload, {spec.key for spec in specs})
        if IS_FIRST not in raw:
            raise ValueError(f"{where}: missing feature {IS_FIRST!r}")
        length = len(raw[IS_FIRST])
        if length == 0:
            raise ValueError(f"{where}: empty episode (0 steps)")
        return Episode(tfds_id, length, {spec.key: self._decode(raw, spec, length, where) for spec in specs})

    @staticmethod
    def _decode(raw: dict, spec: FeatureSpec, length: int, where: str) -> np.ndarray | list:
        if spec.key not in raw:
            raise ValueError(f"{where}: missing feature {spec.key!r}")
        value = raw[spec.key]
        count = length if spec.per_step else 1
        if spec.kind == "image":
            if len(value) != count:
                raise ValueError(f"{where}: {spec.key!r} has {len(value)} images for {count} steps")
            return value
        if spec.kind == "text" or spec.dtype == "string":
            if len(value) != count:
                raise ValueError(f"{where}: {spec.key!r} has {len(value)} strings for {count} steps")
            return [v.decode("utf-8") for v in value]
        shape = (count, *spec.shape) if spec.per_step else spec.shape
        if spec.encoding in ("bytes", "zlib"):
            chunks = [zlib.decompress(v) if spec.encoding == "zlib" else v for v in value]
            array = np.frombuffer(b"".join(chunks), dtype=np.dtype(spec.dtype).newbyteorder("<"))
        elif spec.encoding == "none":
            array = np.asarray(value).astype(spec.dtype, copy=False)
        else:
            raise ValueError(f"{where}: {spec.key!r}: unsupported tensor encoding {spec.encoding!r}")
        if array.size != int(np.prod(shape)):
            raise ValueError(f"{where}: {spec.key!r} holds {array.size} values, expected shape {shape}")
        return array.reshape(shape)

    def decode_images(self, frames: list[tuple[str, bytes]]) -> list[np.ndarray]:
        """Decode many (key, encoded frame) pairs on a thread pool (the decoders release the GIL)."""
        if len(frames) < 2:
            return [self.decode_image(key, data) for key, data in frames]
        return list(_decoder_pool().map(lambda item: self.decode_image(*item), frames))

    def decode_image(self, key: str, data: bytes) -> np.ndarray:
        """Encoded frame -> HWC array exactly as TFDS returns it (dtype from the spec)."""
        spec = self.spec(key)
        channels = spec.shape[-1] if spec.shape else 3
        if spec.dtype == "float32":  # TFDS stores float frames as RGBA PNG holding the float bytes
            rgba = _decode_png(data)
            return np.ascontiguousarray(rgba).view("<f4").reshape(*rgba.shape[:2], 1)
        if data[:3] == b"\xff\xd8\xff":
            image = simplejpeg.decode_jpeg(data, colorspace="GRAY" if channels == 1 else "RGB", fastdct=True)
        elif data[:8] == b"\x89PNG\r\n\x1a\n":
            image = _decode_png(data)
        else:
            raise ValueError(f"{key}: neither JPEG nor PNG data")
        if image.ndim == 2:
            image = image[:, :, None]
        if image.shape[-1] != channels:
            raise ValueError(f"{key}: decoded {image.shape[-1]} channels, features.json declares {channels}")
        return image


@cache
def _decoder_pool() -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=len(os.sched_getaffinity(0)), thread_name_prefix="rlds-decode")


def _decode_png(data: bytes) -> np.ndarray:
    try:
        return imagecodecs.png_decode(data)
    except imagecodecs.PngError as error:
        raise ValueError(f"corrupt PNG data ({error})") from None
