#!/usr/bin/env python3
"""A Lashless plant driver in Python: the template a hardware integrator copies.

    python3 drivers/python/plant.py [--namespace NS] [--config run.toml]
                                    [--clock lockstep|realtime] [--duration S] [--rate HZ]

It speaks the plant's side of the loop exactly as plant-proc does (docs/driver-guide.md):
per tick k it publishes `sensor` (the encoder angles at t_k = k·Ts, the torque applied
over the last period, the deadline-miss count, the end-of-run flag on the last tick) and
applies the `actuator` command of tick k over [t_k, t_{k+1}).

- lockstep: it waits for the command of tick k, re-sending `sensor` every 20 ms, and
  only then advances (deterministic; as fast as the loop answers).
- realtime: tick 0 waits for its answer (the whole loop is there), then the wall clock
  rules: a command that has not come by the end of its tick is a deadline miss, and the
  watchdog holds the last command, then ramps it to zero (a command given in a traversal
  is held briefly, then dropped; a traversal's planned torques are followed first).

The "hardware" here is the two-mass drive with a dead zone of eqs. (1)-(2) of Ling et
al., integrated per mode with the exact flow (matrix exponential, numpy), the mode
changes located to a sixteenth of a substep. With Coulomb friction ([plant]
coulomb_motor_nm, coulomb_load_nm > 0) each body sticks and slips as in the Rust
simulator (shared/src/model/plant.rs): sliding, it feels -fc·sign(ω) as part of the held
input; stuck, its speed is held at exactly zero while the torque on it stays within ±fc;
every event (an edge, a body stopping, a stuck one breaking away) is located by regula
falsi to 1e-12 s. To drive real hardware, replace `Drive` (sense: read both encoders;
actuate: write the torque) and keep the rest.

Exit codes: 0 run finished (or Ctrl-C, SIGTERM); 1 runtime failure (the supervisor gone,
iceoryx2 failed); 2 bad input (the message names the value).
"""

import argparse
import collections
import math
import os
import signal
import sys
import time
import tomllib

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "monitors", "python"))

import lashless_wire as wire  # noqa: E402  (the ctypes mirrors of the wire types)
from lashless_wire import Exit  # noqa: E402

RETRANSMIT_S = 0.020
"""Lockstep: an unanswered sensor sample is sent again after this long."""
LIVENESS_S = 0.2
"""How often the supervisor's presence is checked while waiting."""
MODE_CONTACT = 0
"""`ModeCode::Contact`: a command given in contact (held, then ramped)."""
EVENT_TOLERANCE_S = 1e-12
"""With Coulomb friction: the width in time to which an event is located (as the Rust
simulator's default `edge_tolerance_s`)."""
MAX_EVENTS_PER_SUBSTEP = 16
"""With Coulomb friction: events handled within one substep; the rest wait for the next."""

QOS = wire.QOS
"""The services' QoS, as the Rust side creates them (whichever process comes first, the
others can open what it created)."""
DATA_READY = wire.DATA_READY


def parse_args(argv):
    p = argparse.ArgumentParser(prog="plant.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--namespace", default="default", help="loop namespace (default: default)")
    p.add_argument("--config", help="run configuration (TOML), e.g. launch.sh's run.toml")
    p.add_argument("--clock", default="lockstep", help="lockstep (default) or realtime")
    p.add_argument("--duration", type=float, help="run length, s (0: until stopped)")
    p.add_argument("--rate", type=float, help="control rate, Hz")
    args = p.parse_args(argv)
    try:
        wire.validate_namespace(args.namespace)
    except ValueError as e:
        raise Exit(2, f"plant.py: {e}")
    if args.clock not in ("lockstep", "realtime"):
        raise Exit(2, f"plant.py: --clock {args.clock[:200]!r} is invalid: use lockstep or realtime")
    return args


def load_config(args) -> dict:
    """The run configuration: config/default.toml under the file given, then the flags."""
    def read(path):
        try:
            with open(path, "rb") as f:
                return tomllib.load(f)
        except OSError as e:
            raise Exit(2, f"plant.py: --config {path}: {e.strerror}")
        except tomllib.TOMLDecodeError as e:
            raise Exit(2, f"plant.py: --config {path}: {e}")

    cfg = read(os.path.join(ROOT, "config", "default.toml"))
    if args.config:
        for section, values in read(args.config).items():
            if isinstance(values, dict):
                cfg.setdefault(section, {}).update(values)
    t = cfg["timing"]
    if args.rate is not None:
        if not (math.isfinite(args.rate) and 1.0 <= args.rate <= 1e6):
            raise Exit(2, f"plant.py: --rate {args.rate} is invalid: use 1 to 1e6 Hz")
        t["period_s"] = 1.0 / args.rate
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration >= 0):
            raise Exit(2, f"plant.py: --duration {args.duration} is invalid: use seconds >= 0")
        t["duration_s"] = args.duration
    plant = cfg["plant"]
    for key in ("inertia_motor_kgm2", "inertia_load_kgm2", "stiffness_nm_per_rad", "backlash_rad"):
        v = plant.get(key)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise Exit(2, f"plant.py: plant.{key} = {v!r} is invalid: must be a finite number > 0")
    # Negative viscous friction_*_nms_per_rad is accepted on purpose: a test plant that runs away.
    for key in ("coulomb_motor_nm", "coulomb_load_nm"):
        v = plant.get(key, 0.0)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise Exit(2, f"plant.py: plant.{key} = {v!r} is invalid: must be a finite number >= 0")
    noise = plant.get("encoder_noise_rad", 0.0)
    if not (isinstance(noise, (int, float)) and math.isfinite(noise) and 0 <= noise <= 0.01):
        raise Exit(2, f"plant.py: plant.encoder_noise_rad = {noise!r} is invalid: use 0 to 0.01 rad")
    return cfg


def expm(m):
    """exp(m) by scaling and squaring with a Taylor series (m small and well-scaled)."""
    import numpy as np

    norm = float(np.abs(m).sum(axis=1).max())
    s = max(0, int(math.ceil(math.log2(norm))) + 1) if norm > 0.5 else 0
    a = m / (2.0 ** s)
    out = np.eye(m.shape[0])
    term = np.eye(m.shape[0])
    for n in range(1, 20):
        term = term @ a / n
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


def illinois(g, flow_at, start, end, span, tolerance=EVENT_TOLERANCE_S):
    """Where g crosses zero on a flow over [0, span] (`flow_at(τ)`: the state at τ), with
    g(start) <= 0 < g(end): Illinois (modified regula falsi). Returns the first bracket
    point past the root (within `tolerance` s) and the state there."""
    lo, g_lo = 0.0, min(g(start), 0.0)
    hi, g_hi, x_hi = span, g(end), end
    moved_hi_last = None
    for _ in range(100):
        if hi - lo <= tolerance:
            break
        t = hi - g_hi * (hi - lo) / (g_hi - g_lo)
        if not lo < t < hi:
            t = 0.5 * (lo + hi)
        x = flow_at(t)
        gt = g(x)
        # Illinois: when the same end survives twice, halve its g so it moves next time.
        if gt > 0:
            hi, g_hi, x_hi = t, gt, x
            if moved_hi_last is True:
                g_lo *= 0.5
            moved_hi_last = True
        else:
            lo, g_lo = t, gt
            if moved_hi_last is False:
                g_hi *= 0.5
            moved_hi_last = False
    return hi, x_hi


class Drive:
    """The simulated drive: x = [θm, θl, ωm, ωl] of eqs. (3)-(5), the motor torque held
    over each control period. `sense` and `actuate` are what a hardware driver
    replaces."""

    def __init__(self, cfg: dict):
        import numpy as np

        self.np = np
        p, t = cfg["plant"], cfg["timing"]
        jm, jl = p["inertia_motor_kgm2"], p["inertia_load_kgm2"]
        cm, cl = p["friction_motor_nms_per_rad"], p["friction_load_nms_per_rad"]
        k, c = p["stiffness_nm_per_rad"], p["damping_nms_per_rad"]
        self.a = p["backlash_rad"]
        self.k, self.c = k, c
        self.period = t["period_s"]
        self.substeps = int(p.get("substeps", 8))
        self.counts = int(p.get("encoder_counts_per_rev", 0))
        self.noise = float(p.get("encoder_noise_rad", 0.0))
        self.rng = np.random.default_rng(int(p.get("encoder_noise_seed", 0)))
        self.delay = collections.deque(maxlen=int(p.get("sensor_delay_ticks", 0)) + 1)
        gap = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, -cm / jm, 0], [0, 0, 0, -cl / jl]], float)
        contact = np.array(
            [
                [0, 0, 1, 0],
                [0, 0, 0, 1],
                [-k / jm, k / jm, -(cm + c) / jm, c / jm],
                [k / jl, -k / jl, c / jl, -(cl + c) / jl],
            ],
            float,
        )
        b = np.array([0, 0, 1 / jm, 0], float)
        e = np.array([0, 0, k / jm, -k / jl], float)  # times the mode's offset ±a
        h = self.period / self.substeps
        # flows[fine][mode]: (Φ, Γt, Γc) over a substep (fine: a sixteenth of one).
        self.flows = [
            [self._flow(gap, b, 0 * e, tau), self._flow(contact, b, e, tau)]
            for tau in (h, h / 16)
        ]
        self.x = np.zeros(4)
        self.applied = 0.0

        # Coulomb friction [motor, load], N·m. Without any, `actuate` takes the path
        # above; with some, `_dry_substep`, which starts both bodies stuck (at rest).
        self.fc = (float(p.get("coulomb_motor_nm", 0.0)), float(p.get("coulomb_load_nm", 0.0)))
        self.dry = self.fc[0] > 0 or self.fc[1] > 0
        if self.dry:
            self.h = h
            self.inertia = (jm, jl)
            # The frictionless ẋ = A x + b·T + e·offset, [gap, contact]: the torque on a body.
            self.models = [(gap, b, 0 * e), (contact, b, e)]
            bl = np.array([0, 0, 0, 1 / jl], float)  # the load's friction torque
            # held[contact][stuck] (stuck: bit 0 the motor, bit 1 the load): A and the
            # inputs [Bm, Bl, e] with each stuck body's speed row zeroed.
            self.held = [
                [self._held(a, b, bl, e_, stuck) for stuck in range(4)] for a, _, e_ in self.models
            ]
            self.dry_flows = [[self._dry_flow(model, h) for model in row] for row in self.held]
            self.mode = 0  # the offset sign -1, 0, +1; changed only by a located edge crossing
            self.slide = [0, 0]  # per body: 0 stuck, +1 / -1 sliding forward / backward

    def _flow(self, a, b, e, tau):
        np = self.np
        m = np.zeros((6, 6))
        m[:4, :4] = a * tau
        m[:4, 4] = b * tau
        m[:4, 5] = e * tau
        f = expm(m)
        return f[:4, :4].copy(), f[:4, 4].copy(), f[:4, 5].copy()

    def _offset(self, x) -> float:
        """The mode at x: 0 in the gap, +a / -a in positive / negative contact."""
        d = x[0] - x[1]
        return self.a if d > self.a else -self.a if d < -self.a else 0.0

    def _advance(self, x, torque, fine):
        off = self._offset(x)
        phi, gt, gc = self.flows[fine][off != 0.0]
        return phi @ x + gt * torque + gc * off

    def actuate(self, torque: float) -> None:
        """Applies `torque` over one period; a substep whose mode changes is redone in
        sixteenths, each in the mode it starts in (with Coulomb friction: event by event)."""
        if self.dry:
            for _ in range(self.substeps):
                self._dry_substep(torque)
            self.applied = torque
            return
        x = self.x
        for _ in range(self.substeps):
            nxt = self._advance(x, torque, 0)
            if self._offset(nxt) != self._offset(x):
                for _ in range(16):
                    x = self._advance(x, torque, 1)
                nxt = x
            x = nxt
        self.x = x
        self.applied = torque

    # Coulomb friction: the same hybrid flow as the Rust simulator's `Plant::step`.

    @staticmethod
    def _held(a, bm, bl, e, stuck):
        """(A, (Bm, Bl, e)) with the speed row of each body in `stuck` (bits) zeroed."""
        a, bm, bl, e = a.copy(), bm.copy(), bl.copy(), e.copy()
        for body in (0, 1):
            if stuck >> body & 1:
                row = 2 + body
                a[row, :] = 0.0
                bm[row] = bl[row] = e[row] = 0.0
        return a, (bm, bl, e)

    def _dry_flow(self, model, tau):
        """(Φ, [Γm, Γl, Γc]) of a held model over `tau`: exp of the augmented matrix."""
        a, inputs = model
        m = self.np.zeros((7, 7))
        m[:4, :4] = a * tau
        for i, column in enumerate(inputs):
            m[:4, 4 + i] = column * tau
        f = expm(m)
        return f[:4, :4].copy(), [f[:4, 4 + i].copy() for i in range(3)]

    @staticmethod
    def _apply(flow, x, inputs):
        phi, gamma = flow
        return phi @ x + gamma[0] * inputs[0] + gamma[1] * inputs[1] + gamma[2] * inputs[2]

    def _stuck(self) -> int:
        """Which bodies are stuck: bit 0 the motor, bit 1 the load."""
        return sum(1 << body for body in (0, 1) if self.fc[body] > 0 and self.slide[body] == 0)

    def _dry_inputs(self, torque):
        """The held inputs: the motor torque less the motor's sliding friction, the load's
        sliding friction (a stuck body's is zero: its row is held), the contact offset."""
        return torque - self.fc[0] * self.slide[0], -self.fc[1] * self.slide[1], self.mode * self.a

    def _net_torque(self, body, x, torque) -> float:
        """The torque on `body` (0 motor, 1 load) at x other than its dry friction, N·m:
        its inertia times the acceleration it would have if free to slide."""
        a, b, e = self.models[self.mode != 0]
        row = 2 + body
        acceleration = a[row] @ x + b[row] * torque + e[row] * (self.mode * self.a)
        return float(acceleration) * self.inertia[body]

    def _hold(self, start, x):
        """Keeps a stuck body exactly where it was at `start` (no rounding creep)."""
        for body in (0, 1):
            if self.fc[body] > 0 and self.slide[body] == 0:
                x[body] = start[body]
                x[2 + body] = 0.0

    def _settle(self, x, torque):
        """Puts each body in the state its speed and the torque on it say: a stuck body
        breaks away once the torque exceeds its friction; one that has just come to rest
        sticks unless the torque already exceeds it."""
        for body in (0, 1):
            fc = self.fc[body]
            if fc <= 0:
                continue
            net = self._net_torque(body, x, torque)
            if self.slide[body] == 0:
                x[2 + body] = 0.0
                if abs(net) > fc:
                    self.slide[body] = 1 if net > 0 else -1
            elif x[2 + body] == 0.0:
                self.slide[body] = 0 if abs(net) <= fc else 1 if net > 0 else -1

    def _exit(self, d):
        """(edge, direction, next mode) if θd = d has left the mode's region (strictly)."""
        a, mode = self.a, self.mode
        if mode == 0 and d > a:
            return a, 1.0, 1
        if mode == 0 and d < -a:
            return -a, -1.0, -1
        if mode == 1 and d < a:
            return a, -1.0, 0
        if mode == -1 and d > -a:
            return -a, 1.0, 0
        return None

    def _first_event(self, start, end, torque, span):
        """The earliest event on the flow from `start` over `span` (to `end`): (τ, the
        state just past it, event), the event ("edge", next mode), ("stop", body) or
        ("breakaway", body, direction); None if there is none."""
        model = self.held[self.mode != 0][self._stuck()]
        inputs = self._dry_inputs(torque)
        first = None

        def flow_at(t):
            return self._apply(self._dry_flow(model, t), start, inputs)

        def consider(event, g):
            nonlocal first
            tau, at = illinois(g, flow_at, start, end, span)
            if first is None or tau < first[0]:
                first = (tau, at, event)

        crossing = self._exit(end[0] - end[1])
        if crossing:
            edge, direction, nxt = crossing
            consider(("edge", nxt), lambda x: direction * ((x[0] - x[1]) - edge))
        for body in (0, 1):
            fc = self.fc[body]
            if fc <= 0:
                continue
            if self.slide[body] == 0:
                net = self._net_torque(body, end, torque)
                if abs(net) > fc:
                    sign = 1 if net > 0 else -1
                    g = lambda x: sign * self._net_torque(body, x, torque) - fc  # noqa: E731
                    consider(("breakaway", body, sign), g)
            elif self.slide[body] * end[2 + body] < 0:
                sign = self.slide[body]
                consider(("stop", body), lambda x: -sign * x[2 + body])
        return first

    def _dry_substep(self, torque: float) -> None:
        """One substep with Coulomb friction: the flow of the current mode and friction
        states up to the first event, the event, and on with the rest of the substep."""
        x, remaining = self.x.copy(), self.h
        self._settle(x, torque)
        for events in range(MAX_EVENTS_PER_SUBSTEP + 1):
            contact, stuck = self.mode != 0, self._stuck()
            if remaining == self.h:
                flow = self.dry_flows[contact][stuck]
            else:
                flow = self._dry_flow(self.held[contact][stuck], remaining)
            end = self._apply(flow, x, self._dry_inputs(torque))
            self._hold(x, end)
            # Budget spent: keep the flow's end; the next substep's tests pick it up.
            found = None
            if events < MAX_EVENTS_PER_SUBSTEP:
                found = self._first_event(x, end, torque, remaining)
            if found is None:
                x = end
                break
            tau, at, event = found
            self._hold(x, at)
            x, remaining = at.copy(), remaining - tau
            if event[0] == "edge":
                self.mode = event[1]
            elif event[0] == "stop":
                x[2 + event[1]] = 0.0  # exactly at rest; `_settle` says whether it sticks
            else:
                self.slide[event[1]] = event[2]
            self._settle(x, torque)
            if remaining <= 0:
                break
        self.x = x

    def _encoder(self, theta: float) -> float:
        if self.noise > 0:
            theta += self.noise * float(self.rng.standard_normal())
        if self.counts:
            step = 2 * math.pi / self.counts
            theta = math.floor(theta / step) * step
        return theta

    def sense(self, tick: int) -> "wire.SensorSample":
        x = self.x
        self.delay.append((self._encoder(x[0]), self._encoder(x[1])))
        theta_m, theta_l = self.delay[0]
        d, dw = x[0] - x[1], x[2] - x[3]
        off = self._offset(x)
        shaft = self.k * (d - off) + self.c * dw if off else 0.0
        return wire.SensorSample(
            tick=tick,
            t=tick * self.period,
            theta_m=theta_m,
            theta_l=theta_l,
            truth_theta_m=float(x[0]),
            truth_theta_l=float(x[1]),
            truth_omega_m=float(x[2]),
            truth_omega_l=float(x[3]),
            truth_shaft_torque=shaft,
            applied_torque=self.applied,
            truth_contact=1 if off > 0 else -1 if off < 0 else 0,
            flags=wire.FLAG_TRUTH,
        )


class Watchdog:
    """What reaches the motor when no command came by the deadline (realtime): the last
    command's plan first, then a contact command held for `hold` ticks and ramped to
    zero over `ramp`; a traversal command held `traversal_hold` ticks, then zero."""

    def __init__(self, cfg: dict):
        w, ts = cfg["watchdog"], cfg["timing"]["period_s"]
        ticks = lambda s: max(0, round(s / ts))  # noqa: E731
        self.hold, self.ramp = ticks(w["hold_s"]), ticks(w["ramp_s"])
        self.traversal_hold = ticks(w["traversal_hold_s"])
        self.last, self.in_contact, self.plan, self.missed = 0.0, True, [], 0

    def command(self, a) -> float:
        self.missed = 0
        self.last, self.in_contact = a.torque, a.mode == MODE_CONTACT
        plan = list(a.horizon[: min(a.horizon_len, wire.HORIZON)])
        self.plan = plan if all(math.isfinite(t) for t in plan) else []
        return a.torque

    def miss(self) -> float:
        self.missed += 1
        if self.missed <= len(self.plan):
            return self.plan[self.missed - 1]
        last, in_contact = (self.plan[-1], True) if self.plan else (self.last, self.in_contact)
        n = self.missed - len(self.plan)
        hold = self.hold if in_contact else self.traversal_hold
        if n <= hold:
            return last
        into = n - hold
        if in_contact and into < self.ramp:
            return last * (1.0 - into / self.ramp)
        return 0.0


class Loop:
    """The plant's two topics: `sensor` out (with its wake-up notifier), `actuator` in
    (with a listener in a WaitSet)."""

    def __init__(self, iox2, namespace: str):
        self.iox2 = iox2
        cfg = iox2.config.default()
        cfg.global_cfg.prefix = iox2.FileName.new(wire.prefix(namespace))
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new("plant-py"))
            .config(cfg)
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
        self.sensor, self.sensor_wake = self._topic(namespace, "sensor", wire.SensorSample)
        self.actuator, actuator_wake = self._topic(namespace, "actuator", wire.ActuatorSample)
        # One plant per namespace: a second one would feed the loop a second drive.
        if self.sensor.dynamic_config.number_of_publishers > 0:
            raise Exit(1, f"plant.py: another plant already runs in namespace {namespace!r} (it publishes sensor); stop it first")
        self.publisher = self.sensor.publisher_builder().create()
        self.notifier = (
            self.sensor_wake.notifier_builder().default_event_id(iox2.EventId.new(DATA_READY)).create()
        )
        self.subscriber = self.actuator.subscriber_builder().buffer_size(16).create()
        self.listener = actuator_wake.listener_builder().create()
        self.waitset = iox2.WaitSetBuilder.new().create(iox2.ServiceType.Ipc)
        self.guard = self.waitset.attach_notification(self.listener)

    def _topic(self, namespace, topic, payload):
        iox2 = self.iox2
        name = iox2.ServiceName.new(wire.service_name(namespace, topic))
        q = QOS
        data = (
            self.node.service_builder(name)
            .publish_subscribe(payload)
            .max_publishers(q["max_publishers"])
            .max_subscribers(q["max_subscribers"])
            .max_nodes(q["max_nodes"])
            .subscriber_max_buffer_size(q["subscriber_max_buffer_size"])
            .subscriber_max_borrowed_samples(q["subscriber_max_borrowed_samples"])
            .history_size(0)
            .enable_safe_overflow(True)
            .open_or_create()
        )
        wake = (
            self.node.service_builder(name)
            .event()
            .max_notifiers(q["max_publishers"])
            .max_listeners(q["max_subscribers"])
            .max_nodes(q["max_nodes"])
            .open_or_create()
        )
        return data, wake

    def send(self, sample) -> None:
        self.publisher.send_copy(sample)
        self.notifier.notify()

    def commands(self):
        """Every actuator command queued, oldest first."""
        while (s := self.subscriber.receive()) is not None:
            a = wire.ActuatorSample.from_buffer_copy(s.payload().contents)
            s.delete()
            yield a

    def wait(self, timeout_s: float) -> None:
        """Sleeps until a command is announced or `timeout_s` passes."""
        if timeout_s > 0:
            self.waitset.wait_and_process_with_timeout(self.iox2.Duration.from_secs_f64(timeout_s))
        while self.listener.try_wait():
            pass

    def supervisor_present(self) -> bool:
        return self.actuator.dynamic_config.number_of_publishers > 0

    def close(self) -> None:
        for port in (self.guard, self.waitset, self.listener, self.subscriber, self.notifier, self.publisher):
            try:
                port.delete()
            except Exception:
                pass


def run(args, stop) -> int:
    cfg = load_config(args)
    try:
        import iceoryx2 as iox2
        import numpy  # noqa: F401
    except ImportError as e:
        raise Exit(1, f"plant.py: {e.name} is missing: python3 -m pip install -r drivers/python/requirements.txt")
    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    period = cfg["timing"]["period_s"]
    duration = cfg["timing"]["duration_s"]
    ticks = round(duration / period) if duration > 0 else None
    drive, watchdog = Drive(cfg), Watchdog(cfg)
    realtime = args.clock == "realtime"
    loop = Loop(iox2, args.namespace)
    misses = retransmissions = k = 0
    seen_supervisor = False
    t0 = time.monotonic()
    started = time.monotonic()
    try:
        while (ticks is None or k < ticks) and not stop:
            sample = drive.sense(k)
            sample.deadline_misses = misses
            if ticks is not None and k + 1 == ticks:
                sample.flags |= wire.FLAG_END_OF_RUN
            loop.send(sample)
            answer = None
            if realtime and k > 0:
                deadline = t0 + (k + 1) * period
                while answer is None and not stop:
                    answer = next((a for a in loop.commands() if a.tick == k), None)
                    left = deadline - time.monotonic()
                    if answer is not None or left <= 0:
                        break
                    loop.wait(left)
            else:
                sent = time.monotonic()
                checked = sent
                while answer is None and not stop:
                    answer = next((a for a in loop.commands() if a.tick == k), None)
                    if answer is not None:
                        break
                    loop.wait(RETRANSMIT_S)
                    now = time.monotonic()
                    if now - sent >= RETRANSMIT_S:
                        loop.send(sample)
                        retransmissions += 1
                        sent = now
                    if now - checked >= LIVENESS_S:
                        checked = now
                        present = loop.supervisor_present()
                        seen_supervisor |= present
                        if seen_supervisor and not present:
                            raise Exit(1, f"plant.py: the supervisor of namespace {args.namespace!r} is gone (waiting for tick {k})")
            if stop:
                break
            if answer is not None:
                seen_supervisor = True
                torque = watchdog.command(answer)
                if realtime and k == 0:
                    t0 = time.monotonic()  # the clock starts when the whole loop is there
            else:
                misses += 1
                torque = watchdog.miss()
            drive.actuate(torque)
            if realtime:
                wake = t0 + (k + 1) * period
                while (left := wake - time.monotonic()) > 0:
                    time.sleep(min(left, 0.0005) if left < 0.002 else left - 0.001)
            k += 1
    finally:
        loop.close()
    elapsed = time.monotonic() - started
    print(
        f"plant.py: {k} ticks in {elapsed:.3f} s ({k / max(elapsed, 1e-9):.0f} ticks/s), "
        f"{misses} deadline misses, {retransmissions} retransmissions",
        file=sys.stderr,
    )
    return 0


def main(argv) -> int:
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    try:
        return run(parse_args(argv), stop)
    except Exit as e:
        if e.message:
            print(e.message, file=sys.stderr)
        return e.code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
