"""Reads an MCAP file with the official `mcap` reader and checks it, independently of zo.

Usage: mcap_check.py FILE.mcap OUT.json [--partial]

Every message is decoded with its channel's schema: protobuf messages (the recordings since
format zo-recording/2) by the official `mcap-protobuf-support` decoder from the schema the
file embeds, and each `foxglove.*` message also by Foxglove's own classes
(`foxglove-schemas-protobuf`), which must read it back to the very bytes; JSON messages (the
older recordings) are parsed and validated against the channel's JSON Schema (jsonschema).
Log times must never decrease. Writes
{"messages": {topic: count}, "schemas": {topic: name}, "metadata": {...}, "attachments":
[names], "summary": bool, "first_seq": {...}, "last_seq": {...}, "frames": {child_frame_id:
{"count": n, "last": [x, y, z]}}, "scene": [{"id", "frame_id", "primitives": {kind: n}}]} to
OUT.json (frames: from foxglove.FrameTransforms messages; scene: from foxglove.SceneUpdate;
plus "fields": {topic: its message's field names}; "encodings": {topic: message encoding};
"schedule": the schedule attachment's header and summary, decompressed if it is
`schedule.json.zst`). With --partial
the file may lack its summary (a run cut short), and is read as a stream; "torn_tail_bytes" is
then how many bytes follow its last whole record (0: the file ends at a record's end).
"""
import json
import sys

import jsonschema
from google.protobuf.json_format import MessageToDict
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap_protobuf.decoder import DecoderFactory


def official_class(name):
    """Foxglove's own protobuf class for a foxglove.* schema name."""
    import importlib
    short = name.split(".", 1)[1]
    return getattr(importlib.import_module(f"foxglove_schemas_protobuf.{short}_pb2"), short)


def main():
    path, out = sys.argv[1], sys.argv[2]
    partial = "--partial" in sys.argv
    counts, schemas, first, last, frames, scene, fields = {}, {}, {}, {}, {}, [], {}
    metadata, attachments, schedule = {}, [], None
    validators = {}
    last_log = -1
    summary = False
    torn_tail = None

    decoders, encodings = {}, {}

    def decode(schema, channel, data):
        """The message as a dict, and its field names."""
        if schema.encoding == "jsonschema" and channel.message_encoding == "json":
            if channel.topic not in validators:
                validators[channel.topic] = jsonschema.Draft7Validator(json.loads(schema.data))
            value = json.loads(data)
            validators[channel.topic].validate(value)
            return value, sorted(value) if isinstance(value, dict) else []
        if schema.encoding == "protobuf" and channel.message_encoding == "protobuf":
            if channel.topic not in decoders:
                decoders[channel.topic] = DecoderFactory().decoder_for("protobuf", schema)
            msg = decoders[channel.topic](data)
            if schema.name.startswith("foxglove."):
                official = official_class(schema.name).FromString(data)
                if official.SerializeToString() != data:
                    raise SystemExit(f"{channel.topic}: Foxglove's {schema.name} does not read the message back")
            value = MessageToDict(msg, preserving_proto_field_name=True, always_print_fields_with_no_presence=True)
            for f in msg.DESCRIPTOR.fields:
                # JSON mapping writes 64-bit integers as strings.
                if f.name in value and f.type in (f.TYPE_UINT64, f.TYPE_INT64) and not isinstance(value[f.name], list):
                    value[f.name] = int(value[f.name])
            return value, sorted(f.name for f in msg.DESCRIPTOR.fields)
        raise SystemExit(f"{channel.topic}: unexpected encodings {schema.encoding}/{channel.message_encoding}")

    def check(schema, channel, message):
        nonlocal last_log
        value, names = decode(schema, channel, message.data)
        encodings[channel.topic] = channel.message_encoding
        if message.log_time < last_log:
            raise SystemExit(f"{channel.topic}: log time went backwards")
        last_log = message.log_time
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        fields.setdefault(channel.topic, names)
        schemas[channel.topic] = schema.name
        if schema.name == "foxglove.SceneUpdate":
            for e in value["entities"]:
                scene.append({"id": e["id"], "frame_id": e["frame_id"],
                              "primitives": {k: len(e.get(k, [])) for k in ("cubes", "spheres", "cylinders", "arrows", "lines")}})
        if schema.name == "foxglove.FrameTransforms":
            for t in value["transforms"]:
                f = frames.setdefault(t["child_frame_id"], {"count": 0})
                f["count"] += 1
                f["last"] = [t["translation"][k] for k in ("x", "y", "z")]
        if isinstance(value, dict) and "seq" in value:
            first.setdefault(channel.topic, value["seq"])
            last[channel.topic] = value["seq"]

    with open(path, "rb") as f:
        if partial:
            from mcap.records import Channel, Message, Schema, Metadata, Attachment, Footer
            sch, chans = {}, {}
            # Where the last whole record ended: a file cut at a record's end reads to it,
            # and the bytes past it are a torn record.
            read_to = 0
            try:
                for record in StreamReader(f, skip_magic=False).records:
                    read_to = f.tell()
                    if isinstance(record, Schema):
                        sch[record.id] = record
                    elif isinstance(record, Channel):
                        chans[record.id] = record
                    elif isinstance(record, Message):
                        c = chans[record.channel_id]
                        check(sch[c.schema_id], c, record)
                    elif isinstance(record, Metadata):
                        metadata[record.name] = dict(record.metadata)
                    elif isinstance(record, Attachment):
                        attachments.append(record.name)
                    elif isinstance(record, Footer):
                        summary = True
            except Exception as e:  # a file's end without a footer ends the stream
                print(f"stream ended: {type(e).__name__}", file=sys.stderr)
            torn_tail = f.seek(0, 2) - read_to - (8 if summary else 0)  # the closing magic
        else:
            reader = make_reader(f)
            s = reader.get_summary()
            summary = s is not None and s.statistics is not None
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                check(schema, channel, message)
            for m in reader.iter_metadata():
                metadata[m.name] = dict(m.metadata)
            for a in reader.iter_attachments():
                attachments.append(a.name)
                if a.name.startswith("schedule.json"):
                    data = a.data
                    if a.name.endswith(".zst"):
                        import zstandard
                        data = zstandard.ZstdDecompressor().decompress(data)
                    s = json.loads(data)
                    schedule = {"header": s.get("header"), "summary": s.get("summary")}
    json.dump({"messages": counts, "schemas": schemas, "metadata": metadata, "attachments": attachments,
               "summary": summary, "first_seq": first, "last_seq": last, "frames": frames, "scene": scene,
               "fields": fields, "encodings": encodings, "schedule": schedule,
               "torn_tail_bytes": torn_tail},
              open(out, "w"))


if __name__ == "__main__":
    main()
