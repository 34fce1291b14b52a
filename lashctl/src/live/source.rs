//! Where the monitors (`echo`, `record`, `monitor`, `foxglove`) read the loop's topics:
//! the namespace's shared memory, or a bridge's zenoh keys with `--zenoh ENDPOINT`
//! (`lashctl bridge`, module [`super::bridge`], forwards them; docs/architecture.md §6).
//!
//! On zenoh every topic is the key `lashless/<namespace>/<topic>` (the iceoryx2 service
//! name), and every sample is the wire type's bytes as they are in shared memory:
//! `size_of` bytes, `#[repr(C)]` layout, little-endian, with the encoding
//! `application/octet-stream;<type name>` (`lashless.SensorSample.v2`), so a client in
//! any language decodes it with the layout of docs/architecture.md §2 (Python:
//! `SensorSample.from_buffer_copy(bytes(sample.payload))` with the ctypes mirrors). The
//! bridge also publishes the supervisor's status reply once a second on
//! `lashless/<namespace>/status`; commands (swap) never cross zenoh.
//!
//! The bridge is a monitor: it polls the loop's queues (safe overflow) and puts with
//! congestion control `Drop`, so neither a slow network nor a slow subscriber ever
//! holds the loop or the bridge. A reader's queues are rings that drop their oldest
//! sample when full, as the shared-memory ones do. Sessions are zenoh peers with
//! multicast scouting off: they connect only where they are told to.

use std::cell::Cell;
use std::marker::PhantomData;
use std::net::{TcpListener, ToSocketAddrs};
use std::str::FromStr;

use lashless::io::ipc::{self, Endpoint, Poller};
use lashless::io::topics::{self, Topic, TopicId, Visitor};
use lashless::wire::fields::FieldValues;
use lashless::wire::{CommandReply, Sample as LoopSample, Wire};
use lashless_process::runtime::RunError;
use zenoh::Wait as _;
use zenoh::bytes::Encoding;
use zenoh::config::{Config, EndPoint};
use zenoh::handlers::{RingChannel, RingChannelHandler};
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;

/// The key the bridge publishes the supervisor's status reply on, under the namespace.
pub const STATUS: &str = "status";
/// Where the bridge listens when given neither `--listen` nor `--connect`: loopback only
/// (exposing the loop on a network is the operator's explicit choice).
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";
/// How long a connect may take before the command gives up.
const CONNECT_TIMEOUT_MS: u64 = 3000;
/// How long a congested put waits for the network before it drops the sample, µs.
const DROP_WAIT_US: u64 = 100_000;

/// The zenoh key of `topic` in `namespace`: `lashless/<namespace>/<topic>`.
pub fn key(namespace: &str, topic: &str) -> String {
    topics::service_name(namespace, topic)
}

/// The encoding every sample of `T` carries: `application/octet-stream;<type name>`.
pub fn encoding<T: Wire>() -> Encoding {
    Encoding::APPLICATION_OCTET_STREAM.with_schema(T::wire_name())
}

/// A value as a message quotes it: at most 200 bytes of it.
pub(super) fn quoted(s: &str) -> String {
    let mut end = s.len().min(200);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    if end < s.len() { format!("{:?}…", &s[..end]) } else { format!("{s:?}") }
}

/// Checks endpoints: zenoh's `proto/address` syntax, and TCP (the one transport built in).
pub(super) fn endpoints(flag: &str, eps: &[String]) -> Result<Vec<EndPoint>, RunError> {
    eps.iter()
        .map(|s| {
            let ep = EndPoint::from_str(s).map_err(|e| {
                RunError::BadInput(format!(
                    "{flag} {} is not a zenoh endpoint ({e}): use tcp/HOST:PORT, e.g. tcp/192.168.1.10:7447",
                    quoted(s)
                ))
            })?;
            if ep.protocol().as_str() != "tcp" {
                return Err(RunError::BadInput(format!(
                    "{flag} {}: lashctl speaks zenoh over TCP only (tcp/HOST:PORT); put a zenoh router in front for other transports",
                    quoted(s)
                )));
            }
            Ok(ep)
        })
        .collect()
}

/// Which listen endpoint cannot be bound here, and why (to name it in the message).
fn unbindable(listen: &[EndPoint]) -> Option<(String, std::io::Error)> {
    listen.iter().find_map(|ep| {
        let addr = ep.address().as_str().to_string();
        let addrs = match addr.to_socket_addrs() {
            Ok(a) => a.collect::<Vec<_>>(),
            Err(e) => return Some((ep.to_string(), e)),
        };
        addrs.iter().find_map(|a| TcpListener::bind(a).err()).map(|e| (ep.to_string(), e))
    })
}

/// Opens a zenoh peer session that listens on `listen` and connects to `connect`, with
/// multicast scouting off. A bad endpoint or a listen address in use is bad input (exit
/// 2); a connect endpoint that cannot be reached within 3 s is a runtime failure.
pub fn open(listen: &[String], connect: &[String]) -> Result<zenoh::Session, RunError> {
    let listen_eps = endpoints("--listen", listen)?;
    let connect_eps = endpoints(if listen.is_empty() { "--zenoh" } else { "--connect" }, connect)?;
    let list = |eps: &[EndPoint]| {
        serde_json::to_string(&eps.iter().map(ToString::to_string).collect::<Vec<_>>())
            .unwrap_or_else(|_| "[]".into())
    };
    let mut cfg = Config::default();
    let settings = [
        ("mode", "\"peer\"".to_string()),
        ("scouting/multicast/enabled", "false".into()),
        ("listen/endpoints", list(&listen_eps)),
        ("listen/exit_on_failure", "true".into()),
        ("connect/endpoints", list(&connect_eps)),
        ("connect/exit_on_failure", "true".into()),
        ("connect/timeout_ms", CONNECT_TIMEOUT_MS.to_string()),
        // A put with congestion control `Drop` waits this long for a free batch before it
        // drops: zenoh's 1 ms lets a transmit task that lost the CPU for a moment (a busy
        // 2-core machine) drop the loop's samples, and `record --zenoh` then fails on the
        // lost ticks. The wait holds the bridge's own thread only, never the loop; its
        // queues are RECORDER_BUFFER (2 s) deep.
        (
            "transport/link/tx/queue/congestion_control/drop/wait_before_drop",
            DROP_WAIT_US.to_string(),
        ),
    ];
    for (k, v) in &settings {
        cfg.insert_json5(k, v)
            .map_err(|e| RunError::Runtime(format!("zenoh configuration {k} = {v}: {e}")))?;
    }
    zenoh::open(cfg).wait().map_err(|e| {
        if let Some((ep, io)) = unbindable(&listen_eps) {
            return RunError::BadInput(format!("--listen {ep}: cannot listen there: {io}"));
        }
        let to: Vec<String> = connect_eps.iter().map(ToString::to_string).collect();
        RunError::Runtime(format!(
            "zenoh: cannot open a session{}: {e}",
            if to.is_empty() { String::new() } else { format!(" connected to {}", to.join(", ")) }
        ))
    })
}

pub(super) fn zenoh_err(what: String) -> impl FnOnce(zenoh::Error) -> RunError {
    move |e| RunError::Runtime(format!("zenoh: {what}: {e}"))
}

/// Where a reader takes the loop's topics from: this machine's shared memory, or a
/// bridge over zenoh.
#[derive(Debug)]
pub enum Source {
    /// The namespace's iceoryx2 services.
    Shm(Endpoint),
    /// A bridge's keys.
    Zenoh {
        /// The session connected to the bridge.
        session: zenoh::Session,
        /// Loop namespace.
        namespace: String,
    },
}

impl Source {
    /// Shared memory as iceoryx2 node `node`, or a zenoh session connected to `zenoh`.
    pub fn open(namespace: &str, node: &str, zenoh: Option<&str>) -> Result<Source, RunError> {
        topics::validate_namespace(namespace).map_err(RunError::BadInput)?;
        match zenoh {
            None => Ok(Source::Shm(Endpoint::open(namespace, node)?)),
            Some(ep) => Ok(Source::Zenoh {
                session: open(&[], &[ep.to_string()])?,
                namespace: namespace.into(),
            }),
        }
    }

    /// True for a zenoh source.
    pub fn is_remote(&self) -> bool {
        matches!(self, Source::Zenoh { .. })
    }

    /// A reader of topic `T` with a queue `depth` deep (oldest dropped when full).
    pub fn feed<T: Topic>(&self, depth: usize) -> Result<Feed<T::Sample>, RunError> {
        match self {
            Source::Shm(ep) => Ok(Feed::Shm(ep.topic::<T>()?.poller(depth)?)),
            Source::Zenoh { .. } => {
                self.remote_feed(T::ID.name(), depth, |s: &T::Sample| s.tick() <= MAX_TICK)
            }
        }
    }

    /// The supervisor's status replies the bridge publishes (zenoh only: locally the
    /// command channel answers).
    pub fn bridge_status(&self, depth: usize) -> Result<Feed<CommandReply>, RunError> {
        self.remote_feed(STATUS, depth, |_| true)
    }

    /// A zenoh subscription of `name` that passes on only the samples `plausible` takes.
    fn remote_feed<S: Wire + Copy + 'static>(
        &self,
        name: &str,
        depth: usize,
        plausible: fn(&S) -> bool,
    ) -> Result<Feed<S>, RunError> {
        let Source::Zenoh { session, namespace } = self else {
            return Err(RunError::Runtime(format!("{name} is read over zenoh only")));
        };
        let key = key(namespace, name);
        let subscriber = session
            .declare_subscriber(key.clone())
            .with(RingChannel::new(depth))
            .wait()
            .map_err(zenoh_err(format!("cannot subscribe to {key}")))?;
        Ok(Feed::Zenoh(Remote {
            subscriber,
            expected: encoding::<S>(),
            key,
            foreign: Cell::new(0),
            plausible,
            impossible: Cell::new(0),
            _type: PhantomData,
        }))
    }

    /// A reader of topic `id` that gives each sample as its tick and named fields, for
    /// consumers that treat every topic alike (echo, Foxglove).
    pub fn feed_fields(&self, id: TopicId, depth: usize) -> Result<FieldFeed, RunError> {
        struct Open<'a>(&'a Source, usize);
        impl Visitor for Open<'_> {
            type Output = Result<FieldFeed, RunError>;
            fn visit<T: Topic>(&mut self) -> Self::Output {
                Ok(FieldFeed { id: T::ID, feed: Box::new(self.0.feed::<T>(self.1)?) })
            }
        }
        id.accept(&mut Open(self, depth))
    }

    /// Ends the source: removes the namespace's node counter when nothing else of it runs
    /// (shared memory; a zenoh session only closes).
    pub fn close(self) -> Result<(), RunError> {
        match self {
            Source::Shm(ep) => {
                let ns = ep.namespace().to_string();
                drop(ep);
                ipc::cleanup_namespace(&ns)?;
                Ok(())
            }
            Source::Zenoh { session, .. } => {
                let _ = session.close().wait();
                Ok(())
            }
        }
    }
}

/// One topic's samples, from shared memory or zenoh.
#[derive(Debug)]
pub enum Feed<T: Wire + Copy + 'static> {
    /// An iceoryx2 subscriber, polled.
    Shm(Poller<T>),
    /// A zenoh subscriber's ring.
    Zenoh(Remote<T>),
}

impl<T: Wire + Copy + 'static> Feed<T> {
    /// The oldest sample queued, if any.
    pub fn try_recv(&self) -> Result<Option<T>, RunError> {
        match self {
            Feed::Shm(p) => Ok(p.try_recv()?),
            Feed::Zenoh(r) => r.try_recv(),
        }
    }
}

/// One topic's samples as named fields, whatever the topic ([`Source::feed_fields`]).
pub struct FieldFeed {
    id: TopicId,
    feed: Box<dyn ErasedFeed>,
}

impl std::fmt::Debug for FieldFeed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FieldFeed").field("id", &self.id).finish_non_exhaustive()
    }
}

impl FieldFeed {
    /// The topic.
    pub fn id(&self) -> TopicId {
        self.id
    }

    /// The oldest sample queued, as its tick and fields, if any.
    pub fn try_recv(&self) -> Result<Option<(u64, FieldValues)>, RunError> {
        self.feed.next()
    }
}

/// A [`Feed`] with its sample type erased.
trait ErasedFeed {
    fn next(&self) -> Result<Option<(u64, FieldValues)>, RunError>;
}

impl<T: LoopSample> ErasedFeed for Feed<T> {
    fn next(&self) -> Result<Option<(u64, FieldValues)>, RunError> {
        Ok(self.try_recv()?.map(|s| (s.tick(), s.fields())))
    }
}

/// A zenoh subscription to one topic, decoding each sample's bytes into `T`.
#[derive(Debug)]
pub struct Remote<T> {
    subscriber: Subscriber<RingChannelHandler<Sample>>,
    expected: Encoding,
    key: String,
    /// Samples on the key that were not a `T` (another encoding or length), skipped.
    foreign: Cell<u64>,
    /// What a sample must be to be passed on (a tick a loop can reach).
    plausible: fn(&T) -> bool,
    /// Samples of the type that it was not, skipped.
    impossible: Cell<u64>,
    _type: PhantomData<T>,
}

/// The highest tick a loop can reach: 2^53 ticks take 285 000 years at 1 kHz. Anyone who
/// can reach a zenoh router can put bytes on the loop's keys; a sample beyond this (the
/// 1.8·10^19 of random bytes) is not the loop's, and taken as one it made a recording
/// report 1.8·10^19 lost ticks.
pub const MAX_TICK: u64 = 1 << 53;

impl<T: Wire + Copy + 'static> Remote<T> {
    fn try_recv(&self) -> Result<Option<T>, RunError> {
        loop {
            let sample = match self.subscriber.try_recv() {
                Ok(Some(s)) => s,
                Ok(None) => return Ok(None),
                Err(e) => return Err(zenoh_err(format!("subscriber on {}", self.key))(e)),
            };
            let bytes = sample.payload().to_bytes();
            if sample.encoding() == &self.expected
                && let Some(v) = T::from_bytes(&bytes)
            {
                if (self.plausible)(&v) {
                    return Ok(Some(v));
                }
                let n = self.impossible.get() + 1;
                self.impossible.set(n);
                if n == 1 {
                    tracing::warn!(
                        "ignoring {} samples on {} that no loop can send (a tick beyond 2^53): \
                         another zenoh peer puts on the loop's keys",
                        T::wire_name(),
                        self.key
                    );
                }
                continue;
            }
            // A peer's mistake is skipped and reported once, never a crash.
            let n = self.foreign.get() + 1;
            self.foreign.set(n);
            if n == 1 {
                tracing::warn!(
                    "ignoring samples on {} that are not {} ({} bytes, encoding {}); expected {} bytes, encoding {}",
                    self.key,
                    T::wire_name(),
                    bytes.len(),
                    sample.encoding(),
                    std::mem::size_of::<T>(),
                    self.expected
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use lashless::wire::{ReferenceSample, SensorSample};

    #[test]
    fn a_sample_crosses_zenoh_as_its_wire_bytes_with_its_type_in_the_encoding() {
        assert_eq!(key("bench", "control/contact"), "lashless/bench/control/contact");
        assert_eq!(
            encoding::<SensorSample>().to_string(),
            "application/octet-stream;lashless.SensorSample.v2"
        );
        assert_ne!(encoding::<SensorSample>(), encoding::<ReferenceSample>());
    }

    #[test]
    fn endpoints_must_parse_and_be_tcp_and_the_message_names_them() {
        assert!(endpoints("--zenoh", &["tcp/127.0.0.1:7447".into()]).is_ok());
        for (bad, says) in [
            ("127.0.0.1:7447", "is not a zenoh endpoint"),
            ("udp/127.0.0.1:7447", "over TCP only"),
            ("quic/example.org:7447", "over TCP only"),
        ] {
            let e = endpoints("--zenoh", &[bad.into()]).unwrap_err();
            assert!(e.is_bad_input());
            let msg = e.to_string();
            assert!(msg.contains(bad) && msg.contains(says), "{msg}");
        }
    }

    #[test]
    fn a_long_value_is_quoted_to_200_bytes_on_a_char_boundary() {
        assert_eq!(quoted("tcp/a:1"), "\"tcp/a:1\"");
        let q = quoted(&"é".repeat(300));
        assert!(q.len() <= 205 && q.ends_with('…'), "{}", q.len());
    }
}
