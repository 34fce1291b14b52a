#!/usr/bin/env python3
"""Print the samples of one topic of a running Lashless loop, one line per sample.

    python3 monitors/python/echo.py --namespace NS --topic TOPIC [--count N] [--json]
                                    [--timeout S]

A text line is `key=value` pairs for every field in wire order (padding left out):
numbers as Python prints them, names decoded from their zero-padded bytes (quoted when
they hold spaces or are empty), arrays as compact JSON. `--json` prints one JSON object
per line with the same keys; a non-finite float (e.g. an event's NaN value) is `null`.

It is a pure observer. It only opens services (a loop that is not running is an error,
not something to create), uses the namespace's iceoryx2 configuration exactly as the
Rust processes do (`Config::default()` with the prefix `lashless_<ns>_`), sleeps in a
WaitSet on the topic's event service, and keeps a small subscriber queue: the services
are created with safe overflow, so if this process falls behind or is stopped, its
oldest samples are overwritten and the loop is never held up.

Exit codes: 0 done (--count reached, the loop stopped, Ctrl-C or SIGTERM); 1 no loop
runs in the namespace, the loop stopped before --count samples, nothing arrived within
--timeout, or iceoryx2 failed; 2 bad input.
"""

import argparse
import gc
import json
import os
import signal
import sys
import time

import lashless_wire as wire
from lashless_wire import Exit

POLL_S = 0.01
"""How often the queue is read, s (10 samples of a 1 kHz loop a read)."""
BUFFER = 64
"""Subscriber queue depth: 64 ms of a 1 kHz loop of slack for a printing process."""
NODE_NAME = "echo-py"


def parse_args(argv):
    p = argparse.ArgumentParser(
        prog="echo.py",
        description="Print every sample of one Lashless topic (a read-only iceoryx2 subscriber).",
    )
    p.add_argument("--namespace", default="default", help="loop namespace (default: default)")
    p.add_argument("--topic", required=True, help="one of: " + ", ".join(wire.TOPICS))
    p.add_argument("--count", type=int, default=0, help="stop after N samples (0: until stopped)")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.add_argument(
        "--timeout",
        type=float,
        default=0.0,
        help="give up after S seconds without a sample (0: wait forever)",
    )
    args = p.parse_args(argv)
    try:
        wire.validate_namespace(args.namespace)
    except ValueError as e:
        raise Exit(2, f"echo.py: {e}")
    if args.topic not in wire.TOPICS:
        raise Exit(2, f"echo.py: unknown topic {args.topic!r}: use one of {', '.join(wire.TOPICS)}")
    if args.count < 0:
        raise Exit(2, f"echo.py: --count {args.count} is invalid: use 0 or more")
    if not args.timeout >= 0:
        raise Exit(2, f"echo.py: --timeout {args.timeout} is invalid: use 0 or more seconds")
    return args


def format_text(fields: dict) -> str:
    parts = []
    for key, value in fields.items():
        if isinstance(value, str):
            text = value if value and not any(c in value for c in ' ="\\') else json.dumps(value)
        elif isinstance(value, list):
            text = json.dumps(value, separators=(",", ":"))
        else:
            text = repr(value)
        parts.append(f"{key}={text}")
    return " ".join(parts)


def format_json(fields: dict) -> str:
    safe = {k: wire.json_safe(v) for k, v in fields.items()}
    return json.dumps(safe, separators=(",", ":"), allow_nan=False)


def open_error(e, what: str, args) -> Exit:
    reason = e.args[0] if e.args else repr(e)
    if reason == "DoesNotExist":
        return Exit(
            1,
            f"echo.py: no loop is running in namespace {args.namespace!r}: "
            f"{what} {wire.service_name(args.namespace, args.topic)!r} does not exist",
        )
    if reason == "IncompatibleTypes":
        ty = wire.TOPICS[args.topic].type_name()
        return Exit(
            1,
            f"echo.py: topic {args.topic!r} of namespace {args.namespace!r} does not carry "
            f"{ty} (is the loop of another Lashless version?)",
        )
    return Exit(1, f"echo.py: opening the {what} of topic {args.topic!r}: {reason}")


def echo(iox2, args, stop) -> int:
    """Opens the topic and prints samples until done; returns the exit code. Every
    iceoryx2 object lives in this frame, so all are dropped when it returns."""
    cfg = iox2.config.default()
    cfg.global_cfg.prefix = iox2.FileName.new(wire.prefix(args.namespace))
    node = (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new(NODE_NAME))
        .config(cfg)
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )
    name = iox2.ServiceName.new(wire.service_name(args.namespace, args.topic))
    payload = wire.TOPICS[args.topic]
    try:
        service = node.service_builder(name).publish_subscribe(payload).open()
    except iox2.PublishSubscribeOpenError as e:
        raise open_error(e, "service", args)
    # Polled every POLL_S without a listener: the loop's publishers notify every
    # listener after every sample, and a monitor that polls costs them nothing.
    try:
        subscriber = service.subscriber_builder().buffer_size(BUFFER).create()
    except iox2.SubscriberCreateError as e:
        raise Exit(1, f"echo.py: subscribing to {args.topic!r}: {e.args[0] if e.args else e!r}")
    fmt = format_json if args.json else format_text
    printed = 0
    last_sample = time.monotonic()
    producer_seen = False
    try:
        while not stop["now"]:
            time.sleep(POLL_S)
            got = False
            while not stop["now"]:
                sample = subscriber.receive()
                if sample is None:
                    break
                fields = sample.payload().contents.to_dict()
                sample.delete()  # hand the slot back at once (the service lends 2 per subscriber)
                print(fmt(fields), flush=True)
                got = True
                printed += 1
                if args.count and printed >= args.count:
                    return 0
                if fields.get("flags", 0) & wire.FLAG_END_OF_RUN:
                    if args.count:
                        raise Exit(
                            1,
                            f"echo.py: the run in namespace {args.namespace!r} ended after "
                            f"{printed} of {args.count} samples",
                        )
                    print(f"echo.py: the run in namespace {args.namespace!r} ended", file=sys.stderr)
                    return 0
            if got:
                last_sample = time.monotonic()
                producer_seen = True
                continue
            if service.dynamic_config.number_of_publishers > 0:
                producer_seen = True
            elif producer_seen:
                left = f"echo.py: the producer of {args.topic!r} left (the loop stopped)"
                if args.count:
                    raise Exit(1, f"{left} after {printed} of {args.count} samples")
                print(left, file=sys.stderr)
                return 0
            if args.timeout and time.monotonic() - last_sample >= args.timeout:
                raise Exit(
                    1,
                    f"echo.py: no sample on {args.topic!r} of namespace {args.namespace!r} "
                    f"within {args.timeout:g} s",
                )
        return 0
    finally:
        # The node goes last when this frame ends.
        subscriber.delete()


def remove_node_counter(iox2, namespace: str) -> None:
    """iceoryx2 keeps a 16-byte node counter per prefix in /dev/shm after the last node
    is gone. Like `lashctl cleanup`, remove it when no node of the namespace is alive, so
    looking at a loop that is not running leaves no file behind."""
    cfg = iox2.config.default()
    cfg.global_cfg.prefix = iox2.FileName.new(wire.prefix(namespace))
    try:
        if iox2.Node.list(iox2.ServiceType.Ipc, cfg):
            return
    except Exception:  # a listing failure only means we leave the counter in place
        return
    p = wire.prefix(namespace)
    try:
        names = os.listdir("/dev/shm")
    except OSError:
        return
    for f in names:
        if f.startswith(p) and f.endswith("global_mgmt"):
            try:
                os.remove(os.path.join("/dev/shm", f))
            except OSError:
                pass


def run(argv, stop) -> tuple:
    """Parses `argv` and echoes; returns the exit code, the iceoryx2 module (if it was
    loaded) and the namespace (if valid). Errors become an exit code here, so no
    traceback keeps an iceoryx2 object alive once this returns."""
    iox2 = args = None
    try:
        args = parse_args(argv)
        try:
            import iceoryx2 as iox2
        except ImportError:
            raise Exit(
                1,
                "echo.py: the iceoryx2 Python package is missing: "
                "run `python3 -m pip install -r monitors/python/requirements.txt`",
            )
        iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
        failures = tuple(
            getattr(iox2, n)
            for n in (
                "NodeCreationFailure",
                "WaitSetCreateError",
                "WaitSetAttachmentError",
                "WaitSetRunError",
                "ReceiveError",
                "ListenerWaitError",
            )
        )
        try:
            return echo(iox2, args, stop), iox2, args.namespace
        except failures as e:
            what = type(e).__name__
            raise Exit(1, f"echo.py: iceoryx2 failed on topic {args.topic!r}: {what}: {e}")
    except Exit as e:
        if e.message:
            print(e.message, file=sys.stderr)
        return e.code, iox2, args and args.namespace
    except BrokenPipeError:
        # The reader (e.g. `| head`) went away: not an error of ours. Point stdout at
        # /dev/null so the interpreter's final flush does not complain.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0, iox2, args and args.namespace


def main(argv) -> int:
    stop = {"now": False}

    def request_stop(_signum, _frame):
        stop["now"] = True

    signal.signal(signal.SIGINT, request_stop)
    signal.signal(signal.SIGTERM, request_stop)
    code, iox2, namespace = run(argv, stop)
    gc.collect()  # the node is gone now (reference counting); this only makes sure
    if iox2 is not None and namespace is not None:
        remove_node_counter(iox2, namespace)
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
