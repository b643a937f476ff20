#!/usr/bin/env python3
"""A minimal Foxglove WebSocket protocol client (foxglove.websocket.v1, which the SDK now
names foxglove.sdk.v1: channel advertisements with inline schemas), written from the protocol's spec with the `websockets` package, independently of the Foxglove SDK that serves
`zo replay/live --foxglove`: connects, waits for the channels it is asked for to be
advertised, subscribes, and decodes the binary message frames (opcode 1, subscription id,
timestamp, payload): protobuf payloads with the official protobuf runtime from the schema
the channel advertises (a base64 FileDescriptorSet), JSON payloads as JSON.

Usage: foxglove_ws_client.py ws://HOST:PORT TOPIC[=N] ... [--timeout S] [--until-close]
Prints {"server": name, "subprotocol": the one agreed, "advertised": [topics], "received":
{topic: count}, "last": {topic: decoded message}, "close": {"code": n} or null}; with
--until-close it reads on until the server ends the connection, and "close" is null when the
server ended it without a close frame. Exits 1 if a topic got fewer than N messages (default 1).
"""
import asyncio
import base64
import json
import struct
import sys

import websockets
from google.protobuf.json_format import MessageToDict
from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory


def decoder(channel):
    """bytes → dict for an advertised channel."""
    if channel.get("encoding") == "json":
        return json.loads
    schema = Schema(id=channel["id"], name=channel["schemaName"], encoding=channel["schemaEncoding"],
                    data=base64.b64decode(channel["schema"]))
    decode = DecoderFactory().decoder_for(channel["encoding"], schema)
    if decode is None:
        raise SystemExit(f"{channel['topic']}: cannot decode {channel['encoding']}/{channel['schemaEncoding']}")

    def to_dict(data):
        msg = decode(data)
        value = MessageToDict(msg, preserving_proto_field_name=True, always_print_fields_with_no_presence=True)
        for f in msg.DESCRIPTOR.fields:
            # JSON mapping writes 64-bit integers as strings.
            if f.name in value and f.type in (f.TYPE_UINT64, f.TYPE_INT64) and not isinstance(value[f.name], list):
                value[f.name] = int(value[f.name])
        return value
    return to_dict


async def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    timeout = 20.0
    if "--timeout" in sys.argv:
        timeout = float(sys.argv[sys.argv.index("--timeout") + 1])
        args = [a for a in args if a != sys.argv[sys.argv.index("--timeout") + 1]]
    url, wanted = args[0], {}
    for spec in args[1:]:
        topic, _, n = spec.partition("=")
        wanted[topic] = int(n or 1)
    server, advertised, channels, subs = None, [], {}, {}
    received, last, decoders, close = {t: 0 for t in wanted}, {}, {}, None
    until_close = "--until-close" in sys.argv
    deadline = asyncio.get_event_loop().time() + timeout
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], max_size=None) as ws:
        subprotocol = ws.subprotocol
        while asyncio.get_event_loop().time() < deadline:
            if all(received[t] >= n for t, n in wanted.items()) and not until_close:
                break
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=max(0.1, deadline - asyncio.get_event_loop().time()))
            except asyncio.TimeoutError:
                break
            except websockets.exceptions.ConnectionClosed as e:
                close = {"code": e.rcvd.code} if e.rcvd is not None else None
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "serverInfo":
                    server = msg.get("name")
                elif msg.get("op") == "advertise":
                    new = []
                    for c in msg["channels"]:
                        advertised.append(c["topic"])
                        channels[c["id"]] = c
                        if c["topic"] in wanted and c["topic"] not in subs.values():
                            sub_id = len(subs) + 1
                            subs[sub_id] = c["topic"]
                            decoders[sub_id] = decoder(c)
                            new.append({"id": sub_id, "channelId": c["id"]})
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
            else:
                opcode = frame[0]
                if opcode != 1:
                    continue
                sub_id, _timestamp = struct.unpack_from("<IQ", frame, 1)
                topic = subs.get(sub_id)
                if topic is None:
                    continue
                last[topic] = decoders[sub_id](bytes(frame[13:]))
                received[topic] += 1
    print(json.dumps({"server": server, "subprotocol": subprotocol, "advertised": advertised, "received": received,
                      "last": last, "close": close}))
    sys.exit(0 if all(received[t] >= n for t, n in wanted.items()) else 1)


if __name__ == "__main__":
    asyncio.run(main())
