"""Independent check of a seeker recording with the reference Python MCAP reader.

Reads every message of the file given as the only argument through the summary-indexed reader,
decodes protobuf messages with their embedded descriptors (mcap-protobuf-support) and JSON
messages with json.loads, checks the framing of seeker.ipc replay records, and prints {"topic": count, ...} as one JSON object. Any message that
fails to decode makes the script exit non-zero with the reason.
"""

import json
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def main(path: str) -> int:
    counts: dict[str, int] = {}
    with open(path, "rb") as f:
        pb = DecoderFactory()
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            print(f"{path}: no summary with statistics", file=sys.stderr)
            return 2
        protobuf = 0
        for schema, channel, message in reader.iter_messages():
            if channel.message_encoding == "protobuf":
                decoder = pb.decoder_for(channel.message_encoding, schema)
                if decoder is None or decoder(message.data) is None:
                    print(f"{channel.topic}: protobuf message did not decode", file=sys.stderr)
                    return 3
                protobuf += 1
            elif channel.message_encoding == "json":
                json.loads(message.data)
            elif channel.message_encoding == "seeker.ipc":
                # Replay channels: a little-endian u32 header size, then header and payload.
                size = int.from_bytes(message.data[:4], "little") if len(message.data) >= 4 else -1
                if size <= 0 or len(message.data) < 4 + size:
                    print(f"{channel.topic}: replay record shorter than its header", file=sys.stderr)
                    return 3
            else:
                print(f"{channel.topic}: unexpected encoding {channel.message_encoding}", file=sys.stderr)
                return 4
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        if sum(counts.values()) != summary.statistics.message_count:
            print(
                f"decoded {sum(counts.values())} messages, summary says {summary.statistics.message_count}",
                file=sys.stderr,
            )
            return 5
    print(json.dumps({"counts": counts, "protobuf": protobuf}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
