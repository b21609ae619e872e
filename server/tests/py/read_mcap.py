"""Reads an omicam recording with the `mcap` Python package (no omicam code): lists topics with
message counts and decodes the first /omicam/frame message with the schema embedded in the file.
A file whose writer died has no summary, so it is read front to back, in file order, until the
cut.
Prints one JSON object. Usage: python3 read_mcap.py FILE.mcap"""
import json
import sys

from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Channel
from mcap.stream_reader import StreamReader
from mcap_protobuf.decoder import DecoderFactory


def read(reader, out, **order):
    for schema, channel, message, decoded in reader.iter_decoded_messages(**order):
        out["topics"][channel.topic] = out["topics"].get(channel.topic, 0) + 1
        out["schemas"][channel.topic] = schema.name
        if channel.topic == "/omicam/frame" and "frame" not in out:
            out["frame"] = {
                "frame_number": decoded.frame_number,
                "detections": len(decoded.detections),
                "has_localisation": decoded.HasField("localisation"),
            }
        if channel.topic == "/omicam/track" and "track" not in out:
            columns = {c.name: list(c.values) for c in decoded.frames}
            out["track"] = {
                "frames": len(columns.get("flags", [])),
                "first_frame": columns.get("frame_number", [0])[0],
                "columns": sorted(columns),
                "detection_columns": sorted(c.name for c in decoded.detections),
            }
        if channel.topic == "/camera/image" and "image_format" not in out:
            out["image_format"] = decoded.format
            out["image_bytes"] = len(decoded.data)


def main(path):
    out = {"topics": {}, "schemas": {}, "summary": True, "stopped": None}
    with open(path, "rb") as f:
        try:
            read(make_reader(f, decoder_factories=[DecoderFactory()]), out)
        except Exception:
            out = {"topics": {}, "schemas": {}, "summary": False, "stopped": None}
            f.seek(0)
            try:
                # In file order: sorting by time would read to the end before yielding anything.
                read(NonSeekingReader(f, decoder_factories=[DecoderFactory()]), out, log_time_order=False)
            except Exception as e:  # the cut tail
                out["stopped"] = f"{type(e).__name__}: {e}"
    # The channels declared, whether or not they carry messages (read up to any cut).
    out["channels"] = []
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Channel) and record.topic not in out["channels"]:
                    out["channels"].append(record.topic)
        except Exception:
            pass
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1])
