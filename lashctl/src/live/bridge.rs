//! `lashctl bridge`: forwards every topic of a namespace to zenoh, for monitors on other
//! machines (they read it back through [`super::source::Source`] with `--zenoh`).
//!
//! The bridge is a monitor: it polls the loop's queues (safe overflow) and puts with
//! congestion control `Drop`, so neither a slow network nor a slow subscriber ever
//! holds the loop or the bridge. It also publishes the supervisor's status reply once a
//! second on `lashless/<namespace>/status`; commands (swap) never cross zenoh.

use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use lashless::io::ipc::{self, Endpoint, Poller, RECORDER_BUFFER};
use lashless::io::topics::{self, Topic, TopicId, Visitor};
use lashless::wire::{COMMAND_STATUS, CommandReply, CommandRequest, Wire};
use lashless_process::runtime::{RunError, stopped};
use zenoh::Wait as _;
use zenoh::pubsub::Publisher;
use zenoh::qos::{CongestionControl, Priority};

use super::source::{DEFAULT_LISTEN, STATUS, encoding, key, open, zenoh_err};

/// How often the bridge reads the loop's queues.
const POLL: Duration = Duration::from_millis(5);
/// How often the bridge asks the supervisor for its status, and how long one request may take.
const STATUS_PERIOD: Duration = Duration::from_secs(1);
const STATUS_TIMEOUT: Duration = Duration::from_millis(500);

/// What `lashctl bridge` forwards, and where.
#[derive(Debug, Clone)]
pub struct BridgeOptions {
    /// Loop namespace.
    pub namespace: String,
    /// Endpoints to listen on (none with no `connect` either: [`DEFAULT_LISTEN`]).
    pub listen: Vec<String>,
    /// Endpoints (a router, the operator's peer) to connect to.
    pub connect: Vec<String>,
    /// Plain listening endpoints beyond loopback are allowed ([`in_clear_beyond_loopback`]).
    pub insecure: bool,
}

/// Whether a zenoh endpoint (`PROTO/ADDRESS[?metadata][#config]`) carries the loop in
/// clear to other machines: plain TCP, UDP or WebSocket on an address that is not
/// loopback (`0.0.0.0` included). TLS, QUIC and Unix sockets do not.
pub fn in_clear_beyond_loopback(endpoint: &str) -> bool {
    let plain = endpoint.split(['?', '#']).next().unwrap_or("");
    let Some((proto, address)) = plain.split_once('/') else { return false };
    if !matches!(proto, "tcp" | "udp" | "ws") {
        return false;
    }
    let host = match address.rsplit_once(':') {
        Some((host, _port)) => host.trim_start_matches('[').trim_end_matches(']'),
        None => address,
    };
    !(host.eq_ignore_ascii_case("localhost")
        || host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback()))
}

/// One topic's forwarding: its shared-memory queue and its zenoh publisher.
struct Forward<T: Wire + Copy + 'static> {
    rx: Poller<T>,
    tx: Publisher<'static>,
    sent: u64,
}

impl<T: Wire + Copy + 'static> Forward<T> {
    fn new<P: Topic<Sample = T>>(
        ep: &Endpoint,
        session: &zenoh::Session,
        namespace: &str,
    ) -> Result<Self, RunError> {
        let rx = ep.topic::<P>()?.poller(RECORDER_BUFFER)?;
        let key = key(namespace, P::ID.name());
        // Events are rare and each one matters: sent ahead of the stream.
        let priority = if P::ID == TopicId::Events { Priority::DataHigh } else { Priority::Data };
        let tx = session
            .declare_publisher(key.clone())
            .encoding(encoding::<T>())
            .congestion_control(CongestionControl::Drop)
            .priority(priority)
            .wait()
            .map_err(zenoh_err(format!("cannot publish {key}")))?;
        Ok(Forward { rx, tx, sent: 0 })
    }

    /// Forwards what is queued; true when there was something.
    fn pump(&mut self) -> Result<bool, RunError> {
        let mut any = false;
        while let Some(s) = self.rx.try_recv()? {
            self.tx
                .put(s.as_bytes().to_vec())
                .wait()
                .map_err(zenoh_err(format!("put on {}", self.tx.key_expr())))?;
            self.sent += 1;
            any = true;
        }
        Ok(any)
    }
}

/// One topic's forwarding, whatever its sample type.
trait Pump {
    /// Forwards what is queued; true when there was something.
    fn pump(&mut self) -> Result<bool, RunError>;
    /// Samples forwarded so far.
    fn sent(&self) -> u64;
}

impl<T: Wire + Copy + 'static> Pump for Forward<T> {
    fn pump(&mut self) -> Result<bool, RunError> {
        Forward::pump(self)
    }

    fn sent(&self) -> u64 {
        self.sent
    }
}

/// Every topic of the loop, forwarded, in data-flow order.
struct Forwards(Vec<(TopicId, Box<dyn Pump>)>);

impl Forwards {
    fn open(ep: &Endpoint, session: &zenoh::Session, namespace: &str) -> Result<Self, RunError> {
        struct Open<'a>(&'a Endpoint, &'a zenoh::Session, &'a str);
        impl Visitor for Open<'_> {
            type Output = Result<(TopicId, Box<dyn Pump>), RunError>;
            fn visit<T: Topic>(&mut self) -> Self::Output {
                let fw = Forward::<T::Sample>::new::<T>(self.0, self.1, self.2)?;
                Ok((T::ID, Box::new(fw)))
            }
        }
        let all = topics::visit_all(&mut Open(ep, session, namespace));
        Ok(Forwards(all.into_iter().collect::<Result<_, _>>()?))
    }

    fn pump(&mut self) -> Result<bool, RunError> {
        let mut any = false;
        for (_, fw) in &mut self.0 {
            any |= fw.pump()?;
        }
        Ok(any)
    }

    fn counts(&self) -> String {
        let counts: Vec<String> =
            self.0.iter().map(|(id, fw)| format!("{} {}", id.name(), fw.sent())).collect();
        counts.join(", ")
    }
}

/// `lashctl bridge`: forwards every topic of the namespace to zenoh until `stop`.
pub fn bridge(opts: &BridgeOptions, stop: &AtomicBool) -> Result<(), RunError> {
    topics::validate_namespace(&opts.namespace).map_err(RunError::BadInput)?;
    if let Some(open) = opts.listen.iter().find(|l| in_clear_beyond_loopback(l))
        && !opts.insecure
    {
        return Err(RunError::BadInput(format!(
            "--listen {open}: plain zenoh on an address beyond loopback lets anyone who can \
             reach the port read the loop in clear; listen on loopback (tcp/127.0.0.1:7447) \
             and reach it through an SSH tunnel or a zenoh router with TLS, or say --insecure"
        )));
    }
    let listen = if opts.listen.is_empty() && opts.connect.is_empty() {
        vec![DEFAULT_LISTEN.to_string()]
    } else {
        opts.listen.clone()
    };
    let session = open(&listen, &opts.connect)?;
    let ns = opts.namespace.as_str();
    let result = {
        let ep = Endpoint::open(ns, "bridge")?;
        let mut fw = Forwards::open(&ep, &session, ns)?;
        let status = session
            .declare_publisher(key(ns, STATUS))
            .encoding(encoding::<CommandReply>())
            .congestion_control(CongestionControl::Drop)
            .wait()
            .map_err(zenoh_err(format!("cannot publish {}", key(ns, STATUS))))?;
        let mut where_ = listen.iter().map(|l| format!("listening on {l}")).collect::<Vec<_>>();
        where_.extend(opts.connect.iter().map(|c| format!("connected to {c}")));
        eprintln!(
            "lashctl bridge: forwarding namespace {ns} to zenoh keys lashless/{ns}/** ({}); Ctrl-C stops",
            where_.join(", ")
        );
        let quit = AtomicBool::new(false);
        let last_data = std::sync::Mutex::new(None::<Instant>);
        let r = std::thread::scope(|s| {
            s.spawn(|| publish_status(ns, &status, &last_data, &quit, stop));
            let r = forward(&mut fw, &last_data, stop);
            quit.store(true, std::sync::atomic::Ordering::Relaxed);
            r
        });
        eprintln!("lashctl bridge: forwarded {}", fw.counts());
        r
    };
    let _ = session.close().wait();
    ipc::cleanup_namespace(ns)?;
    result
}

fn forward(
    fw: &mut Forwards,
    last_data: &std::sync::Mutex<Option<Instant>>,
    stop: &AtomicBool,
) -> Result<(), RunError> {
    while !stopped(stop) {
        if fw.pump()?
            && let Ok(mut t) = last_data.lock()
        {
            *t = Some(Instant::now());
        }
        std::thread::sleep(POLL);
    }
    Ok(())
}

/// Asks the supervisor for its status every second while the loop is running (samples
/// came within the last two periods) and publishes the reply.
fn publish_status(
    namespace: &str,
    status: &Publisher<'static>,
    last_data: &std::sync::Mutex<Option<Instant>>,
    quit: &AtomicBool,
    stop: &AtomicBool,
) {
    let done = || quit.load(std::sync::atomic::Ordering::Relaxed) || stopped(stop);
    let request = CommandRequest { kind: COMMAND_STATUS, ..CommandRequest::default() };
    while !done() {
        let running =
            last_data.lock().ok().and_then(|t| *t).is_some_and(|t| t.elapsed() < 2 * STATUS_PERIOD);
        if running {
            match ipc::send_command(namespace, request, STATUS_TIMEOUT) {
                Ok(reply) => {
                    if let Err(e) = status.put(reply.as_bytes().to_vec()).wait() {
                        tracing::warn!("zenoh: put on {}: {e}", status.key_expr());
                    }
                }
                Err(e) => tracing::debug!("status request: {e}"),
            }
        }
        let next = Instant::now() + STATUS_PERIOD;
        while Instant::now() < next && !done() {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::in_clear_beyond_loopback;

    #[test]
    fn plain_endpoints_beyond_loopback_are_told_from_the_others() {
        for clear in ["tcp/0.0.0.0:7447", "tcp/192.168.1.5:7447", "udp/[::]:7447", "ws/host.lan:80"]
        {
            assert!(in_clear_beyond_loopback(clear), "{clear}");
        }
        for safe in [
            "tcp/127.0.0.1:7447",
            "tcp/localhost:7447",
            "tcp/[::1]:7447#iface=lo",
            "tls/0.0.0.0:7447",
            "quic/0.0.0.0:7447",
            "unixsock-stream//tmp/z.sock",
        ] {
            assert!(!in_clear_beyond_loopback(safe), "{safe}");
        }
    }
}
