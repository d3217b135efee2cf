"""TFRecord files and ``tf.train.Example`` records, read without TensorFlow.

A record is framed as: uint64 little-endian length, uint32 masked CRC32C of those 8 bytes,
the payload, uint32 masked CRC32C of the payload. Both CRCs are checked, as TensorFlow does.
The Example schema (Example -> Features -> map<string, Feature>; a Feature is a BytesList,
FloatList or Int64List) is declared here as a descriptor, so protobuf's C parser does the work.
"""

from __future__ import annotations

import struct
from collections.abc import Collection, Iterator
from pathlib import Path

import google_crc32c
import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

_MASK_DELTA = 0xA282EAD8
_HEADER = struct.Struct("<QI")
_FOOTER = struct.Struct("<I")


class RecordError(ValueError):
    """A record that cannot be read; the message names the file and record index."""


def masked_crc32c(data: bytes) -> int:
    crc = google_crc32c.value(data)
    return (((crc >> 15) | (crc << 17)) + _MASK_DELTA) & 0xFFFFFFFF


def read_records(path: Path, tolerate_corrupt: bool = False) -> Iterator[tuple[int, bytes | RecordError]]:
    """Yield (index, payload) for every record of a TFRecord file, verifying both CRCs.

    With ``tolerate_corrupt``, a record whose data CRC fails is yielded as its RecordError
    instead of raising (its length was verified, so the records after it are still framed
    correctly). A broken length or a truncated file always raises.
    """
    with open(path, "rb") as file:
        index = 0
        while header := file.read(_HEADER.size):
            where = f"{path}: record {index}"
            if len(header) < _HEADER.size:
                raise RecordError(f"{where}: truncated header ({len(header)} of {_HEADER.size} bytes)")
            length, length_crc = _HEADER.unpack(header)
            if masked_crc32c(header[:8]) != length_crc:
                raise RecordError(f"{where}: length CRC mismatch (corrupt file)")
            payload = file.read(length)
            footer = file.read(_FOOTER.size)
            if len(payload) < length or len(footer) < _FOOTER.size:
                raise RecordError(f"{where}: truncated record ({length} bytes announced, {len(payload)} present)")
            if masked_crc32c(payload) == _FOOTER.unpack(footer)[0]:
                yield index, payload
            elif tolerate_corrupt:
                yield index, RecordError(f"{where}: data CRC mismatch (corrupt record)")
            else:
                raise RecordError(f"{where}: data CRC mismatch (corrupt record)")
            index += 1


def write_records(path: Path, payloads: list[bytes]) -> None:
    """Write payloads in TFRecord framing (tests and tools that make shards)."""
    with open(path, "wb") as file:
        for payload in payloads:
            header = struct.pack("<Q", len(payload))
            file.write(header + struct.pack("<I", masked_crc32c(header)))
            file.write(payload + struct.pack("<I", masked_crc32c(payload)))


def _example_class() -> type:
    field = descriptor_pb2.FieldDescriptorProto
    proto = descriptor_pb2.FileDescriptorProto(name="clip_rt_example.proto", package="clip_rt.tf", syntax="proto3")
    lists = (("BytesList", field.TYPE_BYTES), ("FloatList", field.TYPE_FLOAT), ("Int64List", field.TYPE_INT64))
    for name, kind in lists:
        message = proto.message_type.add(name=name)
        message.field.add(name="value", number=1, type=kind, label=field.LABEL_REPEATED)
    feature = proto.message_type.add(name="Feature")
    feature.oneof_decl.add(name="kind")
    for number, (name, message) in enumerate(
        (("bytes_list", "BytesList"), ("float_list", "FloatList"), ("int64_list", "Int64List")), start=1
    ):
        feature.field.add(
            name=name, number=number, type=field.TYPE_MESSAGE, label=field.LABEL_OPTIONAL,
            type_name=f".clip_rt.tf.{message}", oneof_index=0,
        )  # fmt: skip
    features = proto.message_type.add(name="Features")
    entry = features.nested_type.add(name="FeatureEntry")
    entry.options.map_entry = True
    entry.field.add(name="key", number=1, type=field.TYPE_STRING, label=field.LABEL_OPTIONAL)
    entry.field.add(
        name="value", number=2, type=field.TYPE_MESSAGE, label=field.LABEL_OPTIONAL, type_name=".clip_rt.tf.Feature"
    )
    features.field.add(
        name="feature", number=1, type=field.TYPE_MESSAGE, label=field.LABEL_REPEATED,
        type_name=".clip_rt.tf.Features.FeatureEntry",
    )  # fmt: skip
    example = proto.message_type.add(name="Example")
    example.field.add(
        name="features", number=1, type=field.TYPE_MESSAGE, label=field.LABEL_OPTIONAL, type_name=".clip_rt.tf.Features"
    )
    pool = descriptor_pool.DescriptorPool()
    pool.Add(proto)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("clip_rt.tf.Example"))


Example = _example_class()
"""The ``tf.train.Example`` message class (wire-compatible with TensorFlow's)."""

Value = np.ndarray | list[bytes]


def parse_example(payload: bytes, keys: Collection[str] | None = None) -> dict[str, Value]:
    """Serialized Example -> {key: float32 array | int64 array | list of bytes}, for ``keys`` or all."""
    example = Example()
    example.ParseFromString(payload)
    parsed: dict[str, Value] = {}
    for key, feature in example.features.feature.items():
        if keys is not None and key not in keys:
            continue
        kind = feature.WhichOneof("kind")
        if kind == "float_list":
            values = feature.float_list.value
            parsed[key] = np.fromiter(values, dtype=np.float32, count=len(values))
        elif kind == "int64_list":
            values = feature.int64_list.value
            parsed[key] = np.fromiter(values, dtype=np.int64, count=len(values))
        elif kind == "bytes_list":
            parsed[key] = list(feature.bytes_list.value)
        else:  # an empty Feature: TF reads it as an empty list of the spec's type
            parsed[key] = []
    return parsed


def serialize_example(values: dict[str, Value]) -> bytes:
    """The inverse of :func:`parse_example` (tests and tools that make shards)."""
    example = Example()
    for key, value in values.items():
        feature = example.features.feature[key]
        if isinstance(value, list):
            feature.bytes_list.value.extend(value)
        elif np.issubdtype(np.asarray(value).dtype, np.floating):
            feature.float_list.value.extend(np.asarray(value, dtype=np.float32).ravel().tolist())
        else:
            feature.int64_list.value.extend(np.asarray(value, dtype=np.int64).ravel().tolist())
    return example.SerializeToString()
