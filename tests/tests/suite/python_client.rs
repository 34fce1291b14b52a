//! The Python client (`monitors/python/echo.py`, on the official `iceoryx2` package from
//! PyPI) reads a live loop through its ctypes mirrors of the wire types.
//!
//! Needs `python3` with pip. The pinned `iceoryx2==0.10.0` of
//! `monitors/python/requirements.txt` is used from the interpreter when it has it, else
//! the harness installs it once into `target/py-iceoryx2` (`pip install --target`, which
//! a distribution's "externally managed" Python allows) and puts that on `PYTHONPATH`.
//! What cannot be provisioned fails the test saying what is missing; nothing is skipped:
//! a skipped client test would let the mirrors drift from `shared/src/wire/mod.rs`.

#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::{Command, Output};
use std::time::Duration;

use lashless_tests::live_loop::Loop;
use lashless_tests::python::{python, python_path, require_python_client};
use lashless_tests::{
    Proc, code, eventually, iceoryx_files, namespace, nodes, remove_iceoryx_files, root, run,
};
use serde_json::Value;

const LONG: Duration = Duration::from_secs(120);
/// `FLAG_TRUTH` of `shared/src/wire/mod.rs`: the simulated plant fills the truth fields.
const FLAG_TRUTH: u64 = 1 << 3;

fn echo(args: &[&str]) -> Command {
    let mut cmd = Command::new(python());
    cmd.arg(root().join("monitors/python/echo.py")).args(args).env("PYTHONPATH", python_path(&[]));
    cmd
}

/// A Python status client on the mirrors: sends `COMMAND_STATUS` over the `command`
/// request-response channel of namespace `argv[1]` and prints the `CommandReply` as one
/// JSON object. iceoryx2 checks the mirror's type name and size against the
/// supervisor's, so a stale `CommandReply` mirror fails here with `IncompatibleTypes`.
const STATUS_PY: &str = r#"
import gc, json, sys, time
import iceoryx2 as iox2
import lashless_wire as wire

def main(ns):
    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    cfg = iox2.config.default()
    cfg.global_cfg.prefix = iox2.FileName.new(wire.prefix(ns))
    node = (iox2.NodeBuilder.new().name(iox2.NodeName.new("status-py")).config(cfg)
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled).create(iox2.ServiceType.Ipc))
    name = iox2.ServiceName.new(wire.service_name(ns, wire.COMMAND))
    service = node.service_builder(name).request_response(
        wire.CommandRequest, wire.CommandReply).open()
    client = service.client_builder().create()
    pending = client.send_copy(wire.CommandRequest(kind=wire.COMMAND_STATUS))
    deadline = time.monotonic() + 10
    try:
        while time.monotonic() < deadline:
            reply = pending.receive()
            if reply is not None:
                fields = reply.payload().contents.to_dict()
                reply.delete()
                print(json.dumps({k: wire.json_safe(v) for k, v in fields.items()}))
                return 0
            time.sleep(0.002)
        print("no reply within 10 s", file=sys.stderr)
        return 1
    finally:
        for port in (pending, client):
            port.delete()

code = main(sys.argv[1])
gc.collect()
sys.exit(code)
"#;

/// Runs echo.py to completion.
fn run_echo(args: &[&str]) -> (i32, String, String) {
    let out: Output = run("echo.py", &mut echo(args), LONG);
    (
        code(&out.status),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

/// `echo.py --json --count N` on a topic of a running loop: the parsed samples.
fn echo_json(ns: &str, topic: &str, count: usize) -> Vec<Value> {
    let n = count.to_string();
    let args = ["--namespace", ns, "--topic", topic, "--count", &n, "--json", "--timeout", "30"];
    let (rc, out, err) = run_echo(&args);
    assert_eq!(rc, 0, "echo.py --topic {topic}: {err}");
    objects(&out)
}

/// Parses `--json` output: one object per line.
fn objects(stdout: &str) -> Vec<Value> {
    stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect()
}

/// Every number in `v` is finite (echo.py writes a non-finite float as `null`).
fn assert_finite(v: &Value, path: &str) {
    match v {
        Value::Null => panic!("{path} is not finite (null)"),
        Value::Number(n) => assert!(n.as_f64().is_some_and(f64::is_finite), "{path} = {n}"),
        Value::Array(a) => {
            a.iter().enumerate().for_each(|(i, x)| assert_finite(x, &format!("{path}[{i}]")))
        }
        Value::Object(o) => o.iter().for_each(|(k, x)| assert_finite(x, &format!("{path}.{k}"))),
        Value::Bool(_) | Value::String(_) => {}
    }
}

/// Checks the samples of one topic: `count` lines, all fields present and finite, ticks
/// strictly increasing. Returns the ticks.
fn check_samples(topic: &str, samples: &[Value], count: usize, fields: &[&str]) -> Vec<u64> {
    assert_eq!(samples.len(), count, "{topic}: {count} lines expected");
    for (i, s) in samples.iter().enumerate() {
        assert_finite(s, &format!("{topic}[{i}]"));
        for f in fields {
            assert!(s.get(*f).is_some(), "{topic}[{i}] lacks {f}: {s}");
        }
    }
    let ticks: Vec<u64> = samples.iter().map(|s| s["tick"].as_u64().unwrap()).collect();
    assert!(ticks.windows(2).all(|w| w[0] < w[1]), "{topic}: ticks not increasing: {ticks:?}");
    ticks
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
}

/// A number from the resolved configuration every process of the run used.
fn run_setting(run_toml: &Path, section: &str, key: &str) -> f64 {
    let cfg: toml::Table = std::fs::read_to_string(run_toml).unwrap().parse().unwrap();
    cfg[section][key].as_float().unwrap()
}

#[test]
fn echo_reads_live_samples_that_match_the_recorded_trace_and_stops_cleanly_on_ctrl_c() {
    require_python_client();
    let lp = Loop::start_beside("pyecho", "0", &[]);
    let trace = lp.dir.join("trace.csv");
    let up =
        eventually(LONG, || std::fs::read_to_string(&trace).is_ok_and(|t| t.lines().count() > 200));
    assert!(up, "the loop did not start; see {}", lp.dir.join("logs").display());
    let ns = lp.ns.clone();
    let nodes_of_the_loop = nodes(&ns);
    assert_eq!(
        nodes_of_the_loop.len(),
        6,
        "recorder and five loop processes: {nodes_of_the_loop:?}"
    );

    let run_toml = lp.dir.join("run.toml");
    let period = run_setting(&run_toml, "timing", "period_s");
    let limit = run_setting(&run_toml, "supervisor", "torque_limit_nm");

    let sensor = echo_json(&ns, "sensor", 20);
    let sensor_ticks = check_samples(
        "sensor",
        &sensor,
        20,
        &[
            "t",
            "theta_m",
            "theta_l",
            "truth_omega_m",
            "truth_shaft_torque",
            "applied_torque",
            "deadline_misses",
            "truth_contact",
            "flags",
        ],
    );
    for s in &sensor {
        let tick = s["tick"].as_u64().unwrap() as f64;
        assert!(close(s["t"].as_f64().unwrap(), tick * period), "t_k = k·Ts: {s}");
        assert!(
            s["flags"].as_u64().unwrap() & FLAG_TRUTH != 0,
            "the simulated plant fills the truth: {s}"
        );
        assert!((-1..=1).contains(&s["truth_contact"].as_i64().unwrap()), "{s}");
    }

    let actuator = echo_json(&ns, "actuator", 20);
    let actuator_ticks =
        check_samples("actuator", &actuator, 20, &["torque", "mode", "direction", "flags"]);
    assert!(actuator_ticks[0] > sensor_ticks[19], "the second echo starts later in the same run");
    for a in &actuator {
        assert!(a["torque"].as_f64().unwrap().abs() <= limit, "|Tm| ≤ {limit} N·m: {a}");
        // A tick the VM stole from a controller is bridged by the fallback (FLAG_FALLBACK
        // = 2, a one-tick failover); every other names the instances launch.sh started.
        if a["flags"].as_u64().unwrap() & 2 == 0 {
            assert_eq!(a["contact_instance"], "contact-a", "{a}");
            assert_eq!(a["backlash_instance"], "backlash-a", "{a}");
        }
        assert!(a["mode"].as_u64().unwrap() <= 2, "a ModeCode: {a}");
    }

    let cycle = echo_json(&ns, "cycle", 5);
    check_samples(
        "cycle",
        &cycle,
        5,
        &["theta_r", "theta_d", "handover_state", "active", "active_law"],
    );
    for c in &cycle {
        assert!(
            close(
                c["theta_d"].as_f64().unwrap(),
                c["theta_m"].as_f64().unwrap() - c["theta_l"].as_f64().unwrap()
            ),
            "θd = θm − θl: {c}"
        );
        assert_eq!(c["handover_state"].as_array().map(Vec::len), Some(2));
    }

    // The text form names every field too.
    let (rc, out, err) = run_echo(&[
        "--namespace",
        &ns,
        "--topic",
        "control/contact",
        "--count",
        "1",
        "--timeout",
        "30",
    ]);
    assert_eq!(rc, 0, "{err}");
    let line = out.lines().next().unwrap_or_default();
    for key in [
        "tick=",
        " u=",
        " contact_gain=",
        " state=[",
        " instance=contact-a",
        " slot=0",
        " law=",
        " flags=",
    ] {
        assert!(line.contains(key), "{key:?} missing in {line:?}");
    }

    // The CommandReply mirror: a Python status request gets the supervisor's answer,
    // gap estimate included.
    let mut cmd = Command::new(python());
    cmd.args(["-c", STATUS_PY, &ns])
        .env("PYTHONPATH", python_path(&[root().join("monitors/python")]));
    let out = run("status.py", &mut cmd, LONG);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(code(&out.status), 0, "{err}");
    let reply: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(reply["accepted"], 1, "{reply}");
    assert!(reply["tick"].as_u64().is_some_and(|t| t > 200), "{reply}");
    assert_eq!(reply["active"], serde_json::json!(["contact-a", "backlash-a"]), "{reply}");
    assert_eq!(reply["a_nominal"], 0.1, "{reply}");
    let a = reply["a_estimate"].as_f64();
    assert!(a.is_some_and(|a| (a - 0.1).abs() <= 0.01), "â within 10 % of 0.1: {reply}");
    assert!(reply["a_sigma"].as_f64().is_some_and(|s| (0.0..0.01).contains(&s)), "{reply}");
    assert_eq!(nodes(&ns), nodes_of_the_loop, "the status client dropped its iceoryx2 node");

    // Ctrl-C (SIGINT) ends an endless echo with success and without a traceback. The
    // events topic is quiet, so its output cannot fill the pipe while we wait.
    let mut p = Proc::spawn("echo.py", &mut echo(&["--namespace", &ns, "--topic", "events"]));
    let opened = eventually(Duration::from_secs(20), || nodes(&ns).len() == 7);
    // Its handler was installed before its node: from here Ctrl-C is a request to stop.
    assert!(opened && p.running(), "echo.py did not attach to the loop");
    p.signal(libc::SIGINT);
    let out = p.wait(Duration::from_secs(10));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(code(&out.status), 0, "{err}");
    assert!(!err.contains("Traceback"), "{err}");
    assert_eq!(nodes(&ns), nodes_of_the_loop, "every echo.py dropped its iceoryx2 node");

    let (trace, _) = lp.stop_and_read();
    // The recorder saw the same samples: the trace row of a tick holds that tick's
    // sensor angles and, when it made its deadline, the actuator torque.
    let row = |tick: u64| trace.iter().find(|r| r[0] == tick.to_string());
    let col = |r: &[String], i: usize| r[i].parse::<f64>().unwrap();
    let mut matched = 0;
    for s in &sensor {
        if let Some(r) = row(s["tick"].as_u64().unwrap()) {
            assert!(
                close(col(r, 3), s["theta_m"].as_f64().unwrap()),
                "θm: trace {r:?} vs echo {s}"
            );
            assert!(
                close(col(r, 4), s["theta_l"].as_f64().unwrap()),
                "θl: trace {r:?} vs echo {s}"
            );
            matched += 1;
        }
    }
    for a in &actuator {
        // The trace holds the torque that reached the motor: the command unless the tick
        // missed its deadline (flags bit 5), when it is the plant watchdog's.
        let missed = |r: &[String]| r[15].parse::<u32>().unwrap() & 32 != 0;
        if let Some(r) = row(a["tick"].as_u64().unwrap()).filter(|r| !missed(r)) {
            assert!(close(col(r, 8), a["torque"].as_f64().unwrap()), "Tm: trace {r:?} vs echo {a}");
            assert_eq!(r[16], a["contact_instance"].as_str().unwrap());
            matched += 1;
        }
    }
    assert!(matched >= 20, "only {matched} of the 40 echoed ticks are in the trace");
}

#[test]
fn echo_exits_2_naming_a_bad_topic_or_namespace_and_1_when_no_loop_runs() {
    require_python_client();
    let ns = namespace("pyecho-none");
    remove_iceoryx_files(&ns);

    let (rc, _, err) = run_echo(&["--namespace", &ns, "--topic", "gears"]);
    assert_eq!(rc, 2, "{err}");
    assert!(err.contains("'gears'") && err.contains("control/backlash"), "{err}");

    let (rc, _, err) = run_echo(&["--namespace", "no/slash", "--topic", "sensor"]);
    assert_eq!(rc, 2, "{err}");
    assert!(err.contains("'no/slash'"), "{err}");

    let (rc, _, err) = run_echo(&["--namespace", &ns, "--topic", "sensor", "--count", "-3"]);
    assert_eq!(rc, 2, "{err}");
    assert!(err.contains("-3"), "{err}");

    // No loop in the namespace: the service is opened, never created.
    let (rc, out, err) = run_echo(&["--namespace", &ns, "--topic", "sensor", "--count", "1"]);
    assert_eq!(rc, 1, "{err}");
    assert!(out.is_empty(), "{out}");
    assert!(
        err.contains("no loop is running") && err.contains(&format!("lashless/{ns}/sensor")),
        "{err}"
    );
    assert!(!err.contains("Traceback"), "{err}");
    assert!(iceoryx_files(&ns).is_empty(), "iceoryx2 files left: {:?}", iceoryx_files(&ns));
}

/// Prints the Python mirrors' constants and struct sizes as one JSON object.
const MIRROR_PY: &str = r#"
import ctypes, json, lashless_wire as w
consts = ["NAME_LEN", "STATE_LEN", "HORIZON", "DETAIL_LEN", "REPLY_INSTANCES",
          "COMMAND_SWAP", "COMMAND_STATUS", "INSTANCE_BACKLASH", "INSTANCE_WARM",
          "INSTANCE_ACTIVE", "MAX_NAMESPACE_LEN", "LOOP_BUFFER", "DATA_READY"] + sorted(n for n in dir(w) if n.startswith("FLAG_"))
print(json.dumps({
    "consts": {n: getattr(w, n) for n in consts},
    "modes": w.MODES, "slots": w.SLOTS, "laws": w.LAWS, "event_kinds": w.EVENT_KINDS,
    "qos": w.QOS,
    "topics": {t: c.type_name() for t, c in w.TOPICS.items()},
    "layout": w.layout(),
}))
"#;

#[test]
fn the_python_mirrors_spell_every_code_flag_name_and_size_as_the_rust_wire_types_do() {
    use lashless::config::LawKind;
    use lashless::io::ipc;
    use lashless::io::topics::TopicId;
    use lashless::wire::{self, EventKind, ModeCode, Slot};
    use serde_json::json;
    // The Rust field tables, in the mirrors' shape: size and [name, offset, type].
    let layout = || -> serde_json::Map<String, Value> {
        lashless::io::topics::wire_tables()
            .into_iter()
            .map(|t| {
                let fields: Vec<Value> =
                    t.fields.iter().map(|f| json!([f.name, f.offset, f.ty])).collect();
                (t.name.to_string(), json!({"size": t.size, "fields": fields}))
            })
            .collect()
    };
    require_python_client();
    let out = Command::new(python())
        .args(["-c", MIRROR_PY])
        .env("PYTHONPATH", python_path(&[root().join("monitors/python")]))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let got: Value = serde_json::from_slice(&out.stdout).unwrap();
    let names = |pairs: Vec<(u64, &str)>| -> Value {
        pairs.into_iter().map(|(k, v)| (k.to_string(), json!(v))).collect()
    };
    let modes = (0..=u8::MAX).filter_map(ModeCode::from_u8).map(|m| (m as u64, m.name()));
    let kinds = (0..=u32::from(u8::MAX)).filter_map(EventKind::from_u32);
    let expected = json!({
        "consts": {
            "LOOP_BUFFER": ipc::LOOP_BUFFER, "DATA_READY": ipc::DATA_READY.as_value(),
            "NAME_LEN": wire::NAME_LEN, "STATE_LEN": wire::STATE_LEN, "HORIZON": wire::HORIZON,
            "DETAIL_LEN": wire::DETAIL_LEN, "REPLY_INSTANCES": wire::REPLY_INSTANCES,
            "COMMAND_SWAP": wire::COMMAND_SWAP, "COMMAND_STATUS": wire::COMMAND_STATUS,
            "INSTANCE_BACKLASH": wire::INSTANCE_BACKLASH, "INSTANCE_WARM": wire::INSTANCE_WARM,
            "INSTANCE_ACTIVE": wire::INSTANCE_ACTIVE,
            "MAX_NAMESPACE_LEN": lashless::io::topics::MAX_NAMESPACE_LEN,
            "FLAG_END_OF_RUN": wire::FLAG_END_OF_RUN, "FLAG_FALLBACK": wire::FLAG_FALLBACK,
            "FLAG_SATURATED": wire::FLAG_SATURATED, "FLAG_TRUTH": wire::FLAG_TRUTH,
            "FLAG_CREEP": wire::FLAG_CREEP, "FLAG_MISSED": wire::FLAG_MISSED,
            "FLAG_STALLED": wire::FLAG_STALLED, "FLAG_PREDICTED": wire::FLAG_PREDICTED,
        },
        "modes": names(modes.collect()),
        "slots": names(Slot::ALL.iter().map(|s| (*s as u64, s.name())).collect()),
        "laws": names(LawKind::ALL.iter().map(|l| (u64::from(l.code()), l.name())).collect()),
        "event_kinds": names(kinds.map(|k| (k as u64, k.name())).collect()),
        "qos": {
            "max_publishers": ipc::MAX_PUBLISHERS, "max_subscribers": ipc::MAX_SUBSCRIBERS,
            "max_nodes": ipc::MAX_NODES, "subscriber_max_buffer_size": ipc::RECORDER_BUFFER,
            "subscriber_max_borrowed_samples": ipc::MAX_BORROWED_SAMPLES,
        },
        "topics": TopicId::ALL.iter().map(|t| (t.name().to_string(), json!(t.sample_name())))
            .collect::<serde_json::Map<_, _>>(),
        "layout": layout(),
    });
    assert_eq!(got, expected, "the mirrors in monitors/python/lashless_wire.py have drifted");
}
