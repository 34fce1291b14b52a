//! `lashctl foxglove`: the live topics of a loop over the Foxglove WebSocket protocol
//! (the `foxglove` crate's server), for the Foxglove app's live view.
//!
//! A monitor like `echo` and `record`: it polls the loop's topics (safe overflow, no
//! listener the loop's publishers would wake), so a slow or absent viewer never holds
//! the loop; the server drops what a slow client cannot take (its per-client backlog).
//! Each topic is a channel with the MCAP recording's JSON schema and JSON messages
//! (`crate::mcap`), logged at the tick's time k·Ts; `--max-rate` decimates per channel
//! in loop time.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use lashless::io::ipc::RECORDER_BUFFER;
use lashless::io::topics::{self, TopicId};
use lashless::wire::fields::{Value, to_json};
use lashless_process::runtime::{RunError, stopped};

use crate::common::mcap::Channel;
use crate::live::source::Source;

/// How often the server reads the loop's queues.
const POLL: Duration = Duration::from_millis(5);

/// Where to serve and how fast.
#[derive(Debug, Clone)]
pub struct FoxgloveOptions {
    /// Loop namespace.
    pub namespace: String,
    /// Address to bind.
    pub host: String,
    /// Port (0: any free one; the one taken is printed).
    pub port: u16,
    /// Largest message rate per channel, Hz, in loop time (None: every sample).
    pub max_rate_hz: Option<f64>,
    /// Web page origins let in beyond Foxglove's app and this machine's pages
    /// ([`super::origin::allowed`]).
    pub allow_origins: Vec<String>,
    /// Ts, s: a sample's time is its tick's.
    pub period_s: f64,
}

/// One served topic: its channel and the loop time of the last message sent.
struct Served {
    channel: Arc<RawChannel>,
    last_ns: Option<u64>,
}

struct Server {
    served: Vec<(TopicId, Served)>,
    min_interval_ns: u64,
    period_s: f64,
}

impl Server {
    fn send(&mut self, topic: TopicId, tick: u64, fields: &[(&'static str, Value)]) {
        let ns = (tick as f64 * self.period_s * 1e9).round() as u64;
        let Some((_, s)) = self.served.iter_mut().find(|(c, _)| *c == topic) else { return };
        // Events are rare and each one matters: never decimated.
        if topic != TopicId::Events
            && s.last_ns.is_some_and(|last| ns < last.saturating_add(self.min_interval_ns))
        {
            return;
        }
        s.last_ns = Some(ns);
        let json = to_json(fields);
        s.channel.log_with_meta(json.as_bytes(), PartialMetadata { log_time: Some(ns) });
    }
}

/// Serves until `stop`.
pub fn run(opts: &FoxgloveOptions, stop: &AtomicBool) -> Result<(), RunError> {
    topics::validate_namespace(&opts.namespace).map_err(RunError::BadInput)?;
    let min_interval_ns = match opts.max_rate_hz {
        None => 0,
        Some(hz) if hz.is_finite() && hz > 0.0 && hz <= 1e6 => (1e9 / hz) as u64,
        Some(hz) => {
            return Err(RunError::BadInput(format!(
                "--max-rate {hz} is invalid: use a rate in Hz from 0 (exclusive) to 1000000"
            )));
        }
    };
    let ctx = Context::new();
    let mut served = Vec::new();
    for id in TopicId::ALL.iter().copied() {
        let ch = Channel::Topic(id);
        let schema = Schema::new(ch.schema_name(), "jsonschema", ch.schema().into_bytes());
        let channel = ChannelBuilder::new(ch.topic())
            .message_encoding("json")
            .schema(schema)
            .context(&ctx)
            .build_raw()
            .map_err(RunError::runtime)?;
        served.push((id, Served { channel, last_ns: None }));
    }
    // The user's address is the origin check's (`live::origin`); the SDK's server listens
    // behind it on a loopback port of its own.
    let door = std::net::TcpListener::bind((opts.host.as_str(), opts.port)).map_err(|io| {
        RunError::BadInput(format!(
            "--host {} --port {}: cannot listen there: {io}",
            opts.host, opts.port
        ))
    })?;
    let port = door.local_addr().map_err(RunError::runtime)?.port();
    let handle = WebSocketServer::new()
        .name(format!("lashless {}", opts.namespace))
        .bind("127.0.0.1", 0)
        .context(&ctx)
        .start_blocking()
        .map_err(RunError::runtime)?;
    let inner = std::net::SocketAddr::from(([127, 0, 0, 1], handle.port()));
    super::origin::serve(door, inner, opts.allow_origins.clone());
    eprintln!(
        "lashctl foxglove: serving namespace {} on ws://{}:{port} (open it in Foxglove: Open connection → Foxglove WebSocket)",
        opts.namespace, opts.host
    );
    let mut server = Server { served, min_interval_ns, period_s: opts.period_s };
    let result = serve(opts, &mut server, stop);
    let _ = handle.stop();
    result
}

fn serve(opts: &FoxgloveOptions, server: &mut Server, stop: &AtomicBool) -> Result<(), RunError> {
    let source = Source::open(&opts.namespace, "foxglove", None)?;
    let feeds = TopicId::ALL
        .iter()
        .map(|id| source.feed_fields(*id, RECORDER_BUFFER))
        .collect::<Result<Vec<_>, _>>()?;
    while !stopped(stop) {
        for feed in &feeds {
            while let Some((tick, fields)) = feed.try_recv()? {
                server.send(feed.id(), tick, &fields);
            }
        }
        std::thread::sleep(POLL);
    }
    drop(feeds);
    source.close()
}
