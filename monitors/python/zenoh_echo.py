#!/usr/bin/env python3
"""Print the samples of a Lashless loop that a `lashctl bridge` forwards to zenoh, from
any machine that reaches the bridge, one JSON object per line.

    python3 monitors/python/zenoh_echo.py --connect tcp/HOST:7447 [--namespace NS]
                                          [--topic TOPIC] [--count N] [--timeout S]

On zenoh each topic is the key `lashless/<namespace>/<topic>`, and each sample is the
wire type's bytes exactly as in shared memory (`#[repr(C)]`, little-endian), with the
encoding `application/octet-stream;<type name>` (`lashless.SensorSample.v2`). This
client decodes them with the ctypes mirrors of `lashless_wire.py`
(`SensorSample.from_buffer_copy(payload)`); a sample whose encoding or length is not
the expected type's is skipped and counted, never trusted. It is the template for a
client in any other language: check the encoding's schema, check the length, read the
struct.

Without `--topic` every topic is printed, each line with its `"topic"`; `status` (the
supervisor's status reply, published by the bridge once a second) is a topic too.

Exit codes: 0 done (--count reached, Ctrl-C or SIGTERM); 1 the bridge cannot be reached,
or nothing arrived within --timeout; 2 bad input.
"""

import argparse
import ctypes
import json
import signal
import sys
import time

import lashless_wire as wire
from lashless_wire import Exit

ENCODING = "application/octet-stream;"
"""The encoding prefix every sample carries; the type name follows it."""
QUEUE = 1024
"""Samples kept per subscription; the oldest are dropped when this client falls behind."""
POLL_S = 0.005

TYPES = dict(wire.TOPICS, status=wire.CommandReply)
"""Every key under the namespace and its payload type."""


def parse_args(argv):
    p = argparse.ArgumentParser(
        prog="zenoh_echo.py",
        description="Print the samples a lashctl bridge forwards to zenoh, as JSON lines.",
    )
    p.add_argument("--connect", required=True, help="the bridge's endpoint, tcp/HOST:PORT")
    p.add_argument("--namespace", default="default", help="loop namespace (default: default)")
    p.add_argument("--topic", help="one of: " + ", ".join(TYPES) + " (default: all)")
    p.add_argument("--count", type=int, default=0, help="stop after N samples (0: until stopped)")
    p.add_argument(
        "--timeout", type=float, default=0.0, help="give up after S seconds without a sample"
    )
    args = p.parse_args(argv)
    try:
        wire.validate_namespace(args.namespace)
    except ValueError as e:
        raise Exit(2, f"zenoh_echo.py: {e}")
    if args.topic is not None and args.topic not in TYPES:
        raise Exit(2, f"zenoh_echo.py: unknown topic {args.topic!r}: use one of {', '.join(TYPES)}")
    if not args.connect.startswith("tcp/"):
        raise Exit(2, f"zenoh_echo.py: --connect {args.connect[:200]!r}: use tcp/HOST:PORT")
    if args.count < 0:
        raise Exit(2, f"zenoh_echo.py: --count {args.count} is invalid: use 0 or more")
    if not args.timeout >= 0:
        raise Exit(2, f"zenoh_echo.py: --timeout {args.timeout} is invalid: use 0 or more seconds")
    return args


def decode(topic: str, encoding: str, payload: bytes):
    """The sample as a dict, or None when it is not a `TYPES[topic]`."""
    cls = TYPES[topic]
    if encoding != ENCODING + cls.type_name() or len(payload) != ctypes.sizeof(cls):
        return None
    return cls.from_buffer_copy(payload).to_dict()


def main(argv) -> int:
    args = parse_args(argv)
    import zenoh  # imported late: bad input is reported even without the package

    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("connect/exit_on_failure", "true")
    conf.insert_json5("connect/timeout_ms", "3000")
    try:
        session = zenoh.open(conf)
    except Exception as e:  # zenoh raises its own ZError
        raise Exit(1, f"zenoh_echo.py: cannot reach the bridge at {args.connect}: {e}")

    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    prefix = wire.service_name(args.namespace, "")
    topics = [args.topic] if args.topic else list(TYPES)
    subs = [
        (t, session.declare_subscriber(prefix + t, zenoh.handlers.RingChannel(QUEUE)))
        for t in topics
    ]
    seen = foreign = 0
    last = time.monotonic()
    out = sys.stdout
    try:
        while not stop:
            got = False
            for topic, sub in subs:
                while (s := sub.try_recv()) is not None:
                    fields = decode(topic, str(s.encoding), s.payload.to_bytes())
                    if fields is None:
                        foreign += 1
                        continue
                    if args.topic is None:
                        fields = {"topic": topic, **fields}
                    out.write(json.dumps(wire.json_safe(fields)) + "\n")
                    seen += 1
                    got = True
                    if args.count and seen >= args.count:
                        return 0
            if got:
                out.flush()
                last = time.monotonic()
            elif args.timeout and time.monotonic() - last > args.timeout:
                raise Exit(1, f"zenoh_echo.py: nothing arrived from {args.connect} in {args.timeout} s")
            time.sleep(POLL_S)
    except KeyboardInterrupt:
        pass
    except BrokenPipeError:
        return 0
    finally:
        if foreign:
            print(f"zenoh_echo.py: skipped {foreign} sample(s) of another type", file=sys.stderr)
        session.close()
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except Exit as e:
        if e.message:
            print(e.message, file=sys.stderr)
        sys.exit(e.code)
