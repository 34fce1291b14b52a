//! The loop beyond one machine: `lashctl bridge` forwards a live realtime loop to zenoh,
//! and a zenoh subscriber of the test's own, `lashctl echo`, `record` and `monitor
//! --zenoh`, and the Python client `monitors/python/zenoh_echo.py` read it back. Loopback
//! only (tcp/127.0.0.1, multicast scouting off), each test on its own port.

#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::process::Command;
use std::time::{Duration, Instant};

use lashless::wire::{
    ActuatorSample, CommandReply, ControlSample, CycleSample, EventSample, ReferenceSample,
    SensorSample, Wire, decode_name,
};
use lashless_tests::live_loop::{LONG, Loop};
use lashless_tests::pty::{Terminal, header_tick, sensor_rate};
use lashless_tests::{Proc, bin, code, eventually, iceoryx_files, namespace, root, run};
use serde_json::Value;
use zenoh::Wait as _;

/// A free port on loopback (bound and released: nothing else of the test takes it).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// The bridge of the loop, listening on 127.0.0.1:`port`, up once the port accepts.
fn spawn_bridge(lp: &Loop, port: u16) -> Proc {
    let p = Proc::spawn(
        "lashctl bridge",
        &mut lp.lashctl(&["bridge", "--listen", &format!("tcp/127.0.0.1:{port}")]),
    );
    let up = eventually(Duration::from_secs(20), || {
        std::net::TcpStream::connect(("127.0.0.1", port)).is_ok()
    });
    assert!(up, "the bridge does not listen on port {port}");
    p
}

/// Samples of a topic as a zenoh subscriber gets them: the encoding string and bytes.
type Got = BTreeMap<String, Vec<(String, Vec<u8>)>>;

/// Subscribes to `lashless/<ns>/**` through `endpoint` (a peer of the test's own, with
/// zenoh's defaults but for the ones a loopback test needs) until `enough` or 20 s.
fn zenoh_samples(endpoint: &str, ns: &str, enough: impl Fn(&Got) -> bool) -> Got {
    let mut cfg = zenoh::Config::default();
    cfg.insert_json5("mode", "\"peer\"").unwrap();
    cfg.insert_json5("scouting/multicast/enabled", "false").unwrap();
    cfg.insert_json5("listen/endpoints", "[]").unwrap();
    cfg.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]")).unwrap();
    let session = zenoh::open(cfg).wait().unwrap();
    let sub = session
        .declare_subscriber(format!("lashless/{ns}/**"))
        .with(zenoh::handlers::FifoChannel::new(100_000))
        .wait()
        .unwrap();
    let prefix = format!("lashless/{ns}/");
    let mut got = Got::new();
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(20) && !enough(&got) {
        match sub.recv_timeout(Duration::from_millis(100)) {
            Ok(Some(s)) => {
                let topic = s.key_expr().as_str().trim_start_matches(&prefix).to_string();
                got.entry(topic)
                    .or_default()
                    .push((s.encoding().to_string(), s.payload().to_bytes().to_vec()));
            }
            Ok(None) => {}
            Err(e) => panic!("zenoh subscriber: {e}"),
        }
    }
    session.close().wait().unwrap();
    got
}

/// Decodes every sample of `topic` as `T`, checking the declared encoding and length.
fn decoded<T: Wire + Copy>(got: &Got, topic: &str) -> Vec<T> {
    let samples = got.get(topic).unwrap_or_else(|| panic!("nothing on {topic}: {:?}", got.keys()));
    let want = format!("application/octet-stream;{}", T::wire_name());
    samples
        .iter()
        .map(|(enc, bytes)| {
            assert_eq!(enc, &want, "{topic}");
            assert_eq!(bytes.len(), std::mem::size_of::<T>(), "{topic}");
            T::from_bytes(bytes).unwrap()
        })
        .collect()
}

/// The share of the ticks from the first to the last seen that were seen at all.
fn coverage(ticks: &[u64]) -> f64 {
    let (lo, hi) = (ticks.iter().min().unwrap(), ticks.iter().max().unwrap());
    let distinct: std::collections::BTreeSet<u64> = ticks.iter().copied().collect();
    distinct.len() as f64 / (hi - lo + 1) as f64
}

#[test]
fn a_bridge_forwards_every_topic_and_echo_record_monitor_and_python_read_it_over_zenoh() {
    lashless_tests::python::require_python_client();
    let lp = Loop::start("zenoh", "0", &["--standbys"]);
    lp.wait_up(4);
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let bridge = spawn_bridge(&lp, port);

    // A zenoh subscriber of the test's own: every topic under the namespace, each sample
    // the wire type's bytes with the type in the encoding, and the status reply.
    let topics = ["sensor", "reference", "cycle", "control/contact", "control/backlash"];
    let got = zenoh_samples(&endpoint, &lp.ns, |g| {
        topics.iter().chain(&["actuator"]).all(|t| g.get(*t).is_some_and(|v| v.len() >= 1000))
            && g.contains_key("status")
            && g.contains_key("events")
    });
    let sensor: Vec<SensorSample> = decoded(&got, "sensor");
    let ticks: Vec<u64> = sensor.iter().map(|s| s.tick).collect();
    assert!(coverage(&ticks) >= 0.95, "sensor: {} of the ticks", coverage(&ticks));
    assert!(
        sensor.iter().all(|s| (s.t - s.tick as f64 * 1e-3).abs() < 1e-9 && s.theta_l.is_finite())
    );
    for (topic, ticks) in [
        (
            "reference",
            decoded::<ReferenceSample>(&got, "reference").iter().map(|s| s.tick).collect(),
        ),
        ("cycle", decoded::<CycleSample>(&got, "cycle").iter().map(|s| s.tick).collect()),
        (
            "control/contact",
            decoded::<ControlSample>(&got, "control/contact").iter().map(|s| s.tick).collect(),
        ),
        (
            "control/backlash",
            decoded::<ControlSample>(&got, "control/backlash").iter().map(|s| s.tick).collect(),
        ),
        (
            "actuator",
            decoded::<ActuatorSample>(&got, "actuator")
                .iter()
                .map(|s| s.tick)
                .collect::<Vec<u64>>(),
        ),
    ] {
        assert!(coverage(&ticks) >= 0.95, "{topic}: {} of the ticks", coverage(&ticks));
    }
    let events: Vec<EventSample> = decoded(&got, "events");
    assert!(!events.is_empty());
    let status: Vec<CommandReply> = decoded(&got, "status");
    let names: Vec<&str> = status[0].instances.iter().map(|n| decode_name(n)).collect();
    for want in ["contact-a", "contact-b", "backlash-a", "backlash-b"] {
        assert!(names.contains(&want), "status lists {names:?}");
    }

    // lashctl echo --zenoh: consecutive samples, every field named.
    let out = run(
        "lashctl echo --zenoh",
        &mut lp.lashctl(&["echo", "sensor", "--zenoh", &endpoint, "--count", "200", "--json"]),
        LONG,
    );
    assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 200);
    let echoed: Vec<u64> = lines.iter().map(|v| v["tick"].as_u64().unwrap()).collect();
    assert!(coverage(&echoed) >= 0.95, "{echoed:?}");
    assert!(lines[0]["theta_m"].is_number() && lines[0]["flags"].is_number(), "{}", lines[0]);

    // lashctl record --zenoh: two seconds of loop time, every tick joined (a lost tick
    // fails the recording), an MCAP recording of every topic beside it.
    let trace = lp.dir.join("remote.csv");
    let metrics = lp.dir.join("remote.json");
    let mcap = lp.dir.join("remote.mcap");
    let mut rec = lp.lashctl(&["record", "--zenoh", &endpoint, "--duration", "2", "--out"]);
    rec.arg(&trace).arg("--metrics").arg(&metrics).arg("--mcap").arg(&mcap);
    let out = run("lashctl record --zenoh", &mut rec, LONG);
    assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stderr));
    let csv = std::fs::read_to_string(&trace).unwrap();
    let rows: Vec<u64> =
        csv.lines().skip(1).map(|l| l.split(',').next().unwrap().parse().unwrap()).collect();
    assert_eq!(rows.len(), 2000);
    assert!(rows.windows(2).all(|w| w[1] == w[0] + 1), "rows are consecutive ticks");
    let m: Value = serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
    assert_eq!(m["lost_ticks"], 0, "{m}");
    assert_eq!(m["ticks_in_window"], 2000, "{m}");

    // The Python client, on the official zenoh package and the ctypes mirrors.
    let out = Command::new(lashless_tests::python::python())
        .arg(root().join("monitors/python/zenoh_echo.py"))
        .args(["--connect", &endpoint, "--namespace", &lp.ns, "--count", "400", "--timeout", "10"])
        .env("PYTHONPATH", lashless_tests::python::python_path(&[root().join("monitors/python")]))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 400);
    // Every topic arrives and decodes. How the 400 share out among them is the
    // scheduler's: a client that wakes late drains its queues one topic after another (a
    // CPU hog beside the test left 10 of sensor).
    let by_topic = |t: &str| lines.iter().filter(|v| v["topic"] == t).count();
    for t in topics.iter().chain(&["actuator"]) {
        assert!(by_topic(t) >= 1, "python: no sample of {t}");
    }
    let s = lines.iter().find(|v| v["topic"] == "sensor").unwrap();
    assert!(s["theta_l"].is_number() && s["tick"].is_u64(), "{s}");

    // lashctl monitor --zenoh, in a pseudo-terminal: the live loop and the instance list
    // from the status the bridge forwards.
    let err = lp.dir.join("monitor.err");
    let mut term = Terminal::spawn(
        Command::new(bin("lashctl"))
            .args(["monitor", "--namespace", &lp.ns, "--zenoh", &endpoint])
            .stderr(std::fs::File::create(&err).unwrap()),
        24,
        80,
    );
    let s = term.wait_screen("instances and the loop's rate", Duration::from_secs(20), |s| {
        ["▶ contact-a", "contact-b", "▶ backlash-a", "backlash-b", "warm"]
            .iter()
            .all(|n| s.contains(n))
            && header_tick(s).is_some()
            && sensor_rate(s).is_some_and(|hz| hz > 500.0)
    });
    let t1 = header_tick(&s).unwrap();
    term.wait_screen("the tick growing", Duration::from_secs(10), |s| {
        header_tick(s).is_some_and(|t2| t2 > t1 + 100)
    });
    term.send("q");
    let status = term.wait(Duration::from_secs(10)).expect("the monitor quits on q");
    assert!(status.success(), "{status}: {}", std::fs::read_to_string(&err).unwrap_or_default());
    drop(term);

    // The bridge stops on Ctrl-C, saying what it forwarded.
    bridge.signal(libc::SIGINT);
    let out = bridge.wait(Duration::from_secs(10));
    assert_eq!(code(&out.status), 0);
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(said.contains("forwarding namespace") && said.contains("forwarded sensor "), "{said}");
    let dir = lp.dir.clone();
    lp.stop();
    // The rows recorded over zenoh are launch.sh's own recorder's (shared memory), byte
    // for byte: the bridge forwards the samples unchanged.
    let local = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    let local: BTreeMap<&str, &str> =
        local.lines().skip(1).map(|l| (l.split(',').next().unwrap(), l)).collect();
    for line in csv.lines().skip(1) {
        let tick = line.split(',').next().unwrap();
        assert_eq!(Some(&line), local.get(tick), "tick {tick}");
    }
}

#[test]
fn bad_endpoints_and_a_port_in_use_exit_2_and_an_unreachable_bridge_exits_1_naming_them() {
    let ns = namespace("zenoh-bad");
    let lashctl = |args: &[&str]| {
        let mut c = Command::new(bin("lashctl"));
        c.args(args).args(["--namespace", &ns]);
        run("lashctl", &mut c, LONG)
    };
    let said = |out: &std::process::Output| String::from_utf8_lossy(&out.stderr).to_string();
    for (args, value) in [
        (vec!["bridge", "--listen", "udp/127.0.0.1:7447"], "udp/127.0.0.1:7447"),
        (vec!["bridge", "--connect", "127.0.0.1:7447"], "127.0.0.1:7447"),
        (vec!["echo", "sensor", "--zenoh", "quic/127.0.0.1:7447"], "quic/127.0.0.1:7447"),
        (vec!["record", "--out", "/tmp/never.csv", "--zenoh", "nonsense"], "nonsense"),
    ] {
        let out = lashctl(&args);
        assert_eq!(code(&out.status), 2, "{args:?}: {}", said(&out));
        assert!(said(&out).contains(value), "{args:?}: {}", said(&out));
    }
    // A listen port in use: exit 2 naming it.
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let busy = format!("tcp/127.0.0.1:{}", busy.local_addr().unwrap().port());
    let out = lashctl(&["bridge", "--listen", &busy]);
    assert_eq!(code(&out.status), 2, "{}", said(&out));
    assert!(said(&out).contains(&busy) && said(&out).contains("cannot listen"), "{}", said(&out));
    // Nothing listens there: exit 1 within the connect timeout, naming the endpoint.
    let nobody = format!("tcp/127.0.0.1:{}", free_port());
    let start = Instant::now();
    let out = lashctl(&["echo", "sensor", "--zenoh", &nobody]);
    assert_eq!(code(&out.status), 1, "{}", said(&out));
    assert!(said(&out).contains(&nobody), "{}", said(&out));
    assert!(start.elapsed() < Duration::from_secs(15), "{:?}", start.elapsed());
    // A bridge with no loop behind it waits, and Ctrl-C leaves nothing of the namespace.
    let mut cmd = Command::new(bin("lashctl"));
    cmd.args(["bridge", "--namespace", &ns, "--listen", &format!("tcp/127.0.0.1:{}", free_port())]);
    let bridge = Proc::spawn("lashctl bridge (no loop)", &mut cmd);
    let forwarding = eventually(LONG, || bridge.stderr_now().contains("Ctrl-C stops"));
    assert!(forwarding, "the bridge did not start: {}", bridge.stderr_now());
    // While it runs, iceoryx2's node counter (created world-writable) is owner-only.
    let counter = iceoryx_files(&ns)
        .into_iter()
        .find(|f| f.to_string_lossy().ends_with("global_mgmt"))
        .expect("the bridge's node counter");
    use std::os::unix::fs::PermissionsExt as _;
    let mode = std::fs::metadata(&counter).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600, "{} is {mode:o}", counter.display());
    bridge.signal(libc::SIGINT);
    let out = bridge.wait(Duration::from_secs(10));
    assert_eq!(code(&out.status), 0, "{}", said(&out));
    assert!(iceoryx_files(&ns).is_empty(), "left: {:?}", iceoryx_files(&ns));
}

/// Plain zenoh beyond loopback carries the loop in clear to anyone who can reach the
/// port: the bridge refuses it (exit 2 naming the endpoint and `--insecure`) before it
/// opens anything, and starts with `--insecure`. Before, `--listen tcp/0.0.0.0:…` was
/// accepted silently.
#[test]
fn a_bridge_listening_in_clear_beyond_loopback_needs_insecure() {
    let ns = namespace("zenoh-clear");
    let endpoint = format!("tcp/0.0.0.0:{}", free_port());
    let out = run(
        "lashctl bridge",
        Command::new(bin("lashctl")).args(["bridge", "--namespace", &ns, "--listen", &endpoint]),
        LONG,
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(code(&out.status), 2, "{err}");
    assert!(err.contains(&endpoint) && err.contains("--insecure"), "{err}");
    assert!(iceoryx_files(&ns).is_empty(), "{:?}", iceoryx_files(&ns));
    let bridge = Proc::spawn(
        "lashctl bridge --insecure",
        Command::new(bin("lashctl")).args([
            "bridge",
            "--namespace",
            &ns,
            "--listen",
            &endpoint,
            "--insecure",
        ]),
    );
    let forwarding = eventually(LONG, || bridge.stderr_now().contains("Ctrl-C stops"));
    assert!(forwarding, "the bridge did not start: {}", bridge.stderr_now());
    bridge.signal(libc::SIGINT);
    let out = bridge.wait(LONG);
    assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        eventually(Duration::from_secs(5), || iceoryx_files(&ns).is_empty()),
        "{:?}",
        iceoryx_files(&ns)
    );
}

/// A zenoh peer that puts bytes on the loop's keys (here a sensor sample with the tick
/// random bytes give, 1.8·10^19, between real ones) reaches no remote reader as a sample
/// of the loop: `echo --zenoh` shows the real ticks only and says once that it ignores
/// the others. Before, the forged tick was echoed and recorded (a record reported
/// 1.8·10^19 lost ticks).
#[test]
fn remote_readers_ignore_samples_with_ticks_no_loop_can_reach() {
    use lashless::wire::{SensorSample, Wire as _};
    let ns = namespace("zenoh-forged");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let mut cfg = zenoh::Config::default();
    cfg.insert_json5("mode", "\"peer\"").unwrap();
    cfg.insert_json5("scouting/multicast/enabled", "false").unwrap();
    cfg.insert_json5("listen/endpoints", &format!("[\"{endpoint}\"]")).unwrap();
    let session = zenoh::open(cfg).wait().unwrap();
    let key = format!("lashless/{ns}/sensor");
    let encoding =
        zenoh::bytes::Encoding::APPLICATION_OCTET_STREAM.with_schema(SensorSample::wire_name());
    let echo = Proc::spawn(
        "lashctl echo --zenoh",
        Command::new(bin("lashctl")).args([
            "echo",
            "sensor",
            "--namespace",
            &ns,
            "--zenoh",
            &endpoint,
            "--count",
            "3",
            "--json",
        ]),
    );
    // Until the echo has its three: forged and real samples in turn.
    let mut k = 0u64;
    let start = Instant::now();
    let mut echo = echo;
    while echo.running() && start.elapsed() < Duration::from_secs(30) {
        for tick in [0xF0F0_F0F0_F0F0_F0F0, k] {
            let s = SensorSample { tick, ..SensorSample::default() };
            session.put(&key, s.as_bytes().to_vec()).encoding(encoding.clone()).wait().unwrap();
        }
        k += 1;
        // Paced as a 50 Hz publisher would send, not to wait for anything.
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = echo.wait(Duration::from_secs(10));
    let (said, err) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert_eq!(code(&out.status), 0, "{err}");
    let ticks: Vec<u64> = said
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap()["tick"].as_u64().unwrap())
        .collect();
    assert_eq!(ticks.len(), 3, "{said}");
    assert!(ticks.iter().all(|&t| t < k), "a forged tick was echoed: {ticks:?}");
    assert!(err.contains("no loop can send"), "{err}");
    drop(session);
}
