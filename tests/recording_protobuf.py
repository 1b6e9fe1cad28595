#!/usr/bin/env python3
"""Check a protobuf recording against the JSON recording of the same
lockstep run, with the reference readers (`mcap`, `mcap-protobuf-support`):
the same topics, message counts and times, and every field of every message
equal (float fields compared at float32).

Each protobuf message is walked through its descriptor and every JSON
object key must be a field of it, so a field added to a record but not to
`proto/` (or the other way round) fails here.

A batch (`kneerig.XBatch`, several samples of one channel in columns, see
`proto/kneerig/recording.proto`) is expanded here into messages of its
sample schema `X`, one per sample with its own log time, by the rules the
.proto states, and each is compared with the JSON recording's message.

usage: recording_protobuf.py PROTOBUF.mcap JSON.mcap
"""
import json
import math
import struct
import sys
from collections import defaultdict

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.descriptor import FieldDescriptor
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

# JSON names of the fields of Foxglove's messages that differ from theirs.
RENAMED = {"google.protobuf.Timestamp": {"seconds": "sec", "nanos": "nsec"}}
# Messages whose double fields the JSON encoding writes from float32 values
# (the tracker's quaternion in Foxglove's double-precision Quaternion).
FLOAT32_IN_JSON = {"foxglove.Quaternion"}


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


def same_scalar(field, p, j, where, json_f32=False):
    if field.type == FieldDescriptor.TYPE_ENUM:
        name = field.enum_type.values_by_number[p].name
        return None if name == j else f"{where}: enum {name} != {j!r}"
    if field.type in (FieldDescriptor.TYPE_FLOAT, FieldDescriptor.TYPE_DOUBLE):
        if j is None:  # JSON writes non-finite numbers as null
            return None if not math.isfinite(p) else f"{where}: {p} != null"
        want = f32(j) if field.type == FieldDescriptor.TYPE_FLOAT or json_f32 else float(j)
        return None if p == want else f"{where}: {p!r} != {j!r}"
    if field.type == FieldDescriptor.TYPE_BOOL:
        return None if p is j else f"{where}: {p!r} != {j!r}"
    return None if p == j else f"{where}: {p!r} != {j!r}"


def repeated(field):
    if hasattr(field, "is_repeated"):  # protobuf >= 6
        return field.is_repeated
    return field.label == FieldDescriptor.LABEL_REPEATED


def compare(msg, j, where, errors):
    if not isinstance(j, dict):
        errors.append(f"{where}: JSON {j!r} is not an object")
        return
    renamed = RENAMED.get(msg.DESCRIPTOR.full_name, {})
    names = set()
    for field in msg.DESCRIPTOR.fields:
        key = renamed.get(field.name, field.name)
        names.add(key)
        w = f"{where}.{key}"
        if key not in j:
            errors.append(f"{w}: in the protobuf schema, not in the JSON")
            continue
        jv = j[key]
        if repeated(field):
            pv = list(getattr(msg, field.name))
            if not isinstance(jv, list) or len(pv) != len(jv):
                errors.append(f"{w}: {pv!r} != {jv!r}")
                continue
            for k, (a, b) in enumerate(zip(pv, jv)):
                if field.type == FieldDescriptor.TYPE_MESSAGE:
                    compare(a, b, f"{w}[{k}]", errors)
                else:
                    e = same_scalar(field, a, b, f"{w}[{k}]")
                    if e:
                        errors.append(e)
        elif field.type == FieldDescriptor.TYPE_MESSAGE:
            compare(getattr(msg, field.name), jv, w, errors)
        elif field.has_presence and not msg.HasField(field.name):
            if jv is not None:
                errors.append(f"{w}: unset in protobuf, {jv!r} in JSON")
        else:
            e = same_scalar(field, getattr(msg, field.name), jv, w, msg.DESCRIPTOR.full_name in FLOAT32_IN_JSON)
            if e:
                errors.append(e)
    for key in set(j) - names:
        errors.append(f"{where}.{key}: in the JSON, not in the protobuf schema {msg.DESCRIPTOR.full_name}")


# Batch schemas and the sample schemas they carry.
BATCHES = {
    "kneerig.QuadLoadBatch": "kneerig.QuadLoadSample",
    "kneerig.PfLoadBatch": "kneerig.PfLoadSample",
    "kneerig.VivoStateBatch": "kneerig.VivoState",
    "kneerig.TrackerFrameBatch": "kneerig.TrackerFrame",
    "kneerig.DriveFeedbackBatch": "kneerig.DriveFeedback",
    "kneerig.ControlBatch": "kneerig.Control",
    "kneerig.SimTruthBatch": "kneerig.SimTruth",
    "kneerig.JointKinematicsBatch": "kneerig.JointKinematics",
    "kneerig.LowestPointsBatch": "kneerig.LowestPoints",
}
INTEGERS = (FieldDescriptor.TYPE_UINT32, FieldDescriptor.TYPE_UINT64)


def sample_class(schema):
    pool = descriptor_pool.DescriptorPool()
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(BATCHES[schema.name]))


def undelta(values):
    out, v = [], 0
    for d in values:
        v += d
        out.append(v)
    return out


# Width and struct format of the values a `bytes` column of a float or
# double field holds.
PLANES = {FieldDescriptor.TYPE_FLOAT: (4, "f"), FieldDescriptor.TYPE_DOUBLE: (8, "d")}


def from_planes(data, field):
    """The values of a float or double column stored in byte planes: byte j
    of value k of n at j*n + k (the .proto's batch rules)."""
    width, fmt = PLANES[field.type]
    if len(data) % width:
        raise SystemExit(f"{field.full_name}: a column of {len(data)} bytes, not whole values")
    n = len(data) // width
    values = bytes(data[j * n + k] for k in range(n) for j in range(width))
    return list(struct.unpack(f"<{n}{fmt}", values))


def expand(batch, cls):
    """[(log_time, sample message)] of one batch."""
    times = undelta(batch.log_time_ns)
    n = len(times)
    columns = {}
    for field, values in batch.ListFields():
        columns[field.name] = values if field.type == FieldDescriptor.TYPE_BYTES else list(values)
    samples = [cls() for _ in range(n)]

    def fill(desc, targets, prefix):
        for field in desc.fields:
            name = prefix + field.name
            if field.type == FieldDescriptor.TYPE_MESSAGE:
                fill(field.message_type, [getattr(t, field.name) for t in targets], name + "__")
                for t in targets:  # the recorder writes nested messages even when empty
                    getattr(t, field.name).SetInParent()
                continue
            col = columns.get(name, [])
            if field.type in PLANES:
                col = from_planes(col, field)
            if field.type in INTEGERS:
                col = undelta(col)
            if repeated(field):
                stride = len(col) // n if n else 0
                for k, t in enumerate(targets):
                    getattr(t, field.name).extend(col[k * stride:(k + 1) * stride])
                continue
            if len(col) != n:
                # proto3 leaves an all-default packed column out only if empty
                col = col or [field.default_value] * n
            for t, v in zip(targets, col):
                if field.has_presence and isinstance(v, float) and math.isnan(v):
                    continue  # NaN marks an absent optional field
                setattr(t, field.name, v)

    fill(cls.DESCRIPTOR, samples, "")
    return list(zip(times, samples))


def read(path):
    """topic -> [(log_time, encoding, schema name, payload or decoded)]"""
    out = defaultdict(list)
    batches = [0]
    with open(path, "rb") as f:
        factory, decoders, classes = DecoderFactory(), {}, {}
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.message_encoding == "protobuf":
                if schema.id not in decoders:
                    decoders[schema.id] = factory.decoder_for(channel.message_encoding, schema)
                value = decoders[schema.id](message.data)
                if schema.name in BATCHES:
                    if schema.name not in classes:
                        classes[schema.name] = sample_class(schema)
                    if message.log_time != undelta(value.log_time_ns)[0]:
                        raise SystemExit(f"{channel.topic}: a batch at {message.log_time} ns starts elsewhere")
                    for t, sample in expand(value, classes[schema.name]):
                        out[channel.topic].append((t, "protobuf", BATCHES[schema.name], sample))
                    batches[0] += 1
                    continue
            else:
                value = json.loads(message.data)
            out[channel.topic].append((message.log_time, channel.message_encoding, schema.name, value))
    out[None] = batches[0]
    return out


def main():
    pb, js = read(sys.argv[1]), read(sys.argv[2])
    batches = pb.pop(None)
    js.pop(None)
    errors = []
    if batches == 0:
        errors.append("no batch in the protobuf recording")
    if sorted(pb) != sorted(js):
        errors.append(f"topics differ: {sorted(pb)} vs {sorted(js)}")
    protobuf_topics = 0
    fields_checked = 0
    for topic in sorted(set(pb) & set(js)):
        a, b = pb[topic], js[topic]
        if len(a) != len(b):
            errors.append(f"{topic}: {len(a)} protobuf messages, {len(b)} JSON")
        if b and b[0][1] != "json":
            errors.append(f"{topic}: the JSON recording has {b[0][1]}")
        if a and a[0][1] == "protobuf":
            protobuf_topics += 1
        for k, (x, y) in enumerate(zip(a, b)):
            where = f"{topic}#{k}"
            if x[0] != y[0]:
                errors.append(f"{where}: log time {x[0]} != {y[0]}")
            if x[2] != y[2]:
                errors.append(f"{where}: schema {x[2]} != {y[2]}")
            if x[1] == "protobuf":
                n = len(errors)
                compare(x[3], y[3], where, errors)
                fields_checked += 1
                if len(errors) > n and len(errors) > 50:
                    break
            elif x[3] != y[3]:
                errors.append(f"{where}: {x[3]!r} != {y[3]!r}")
            if len(errors) > 50:
                break
    if protobuf_topics == 0:
        errors.append("no protobuf channel in the protobuf recording")
    if errors:
        print("\n".join(errors[:50]))
        sys.exit(1)
    print(
        f"{len(pb)} topics, {protobuf_topics} protobuf, {batches} batches, "
        f"{fields_checked} protobuf samples equal to JSON field by field"
    )


if __name__ == "__main__":
    main()
