//! The one place that touches iceoryx2: node creation with the project's isolation and
//! signal settings, the QoS of every loop topic, publish+notify and drain helpers,
//! and peer-liveness checks.
//!
//! Isolation: each namespace gets the iceoryx2 file prefix `lashless_<ns>_`, so loops
//! and parallel tests never see each other's files and a test can check that its own
//! namespace left nothing behind. Service names are `lashless/<ns>/<topic>`.

use std::time::Duration;

use iceoryx2::config::Config as IoxConfig;
use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::io::topics::{self, TopicId, Writers};
use crate::wire::{ControlSample, Slot};

/// The iceoryx2 service type of every loop port (inter-process, single-threaded ports).
pub type Svc = ipc::Service;

/// Samples a loop consumer may queue. Lockstep never has more than a couple in flight;
/// realtime consumers drain every wake-up.
pub const LOOP_BUFFER: usize = 16;
/// Samples a recorder may queue: 2 s of a 1 kHz loop, so a recorder that is descheduled
/// for a while still loses no tick.
pub const RECORDER_BUFFER: usize = 2048;
/// Subscribers per topic by default: the loop consumers plus room for monitors, the
/// recorder, `iox2` and Python probes.
pub const MAX_SUBSCRIBERS: usize = 16;
/// Environment variable that sets the subscribers per topic (4–256) of the services a
/// process creates; give every process of a loop the same value (launch.sh passes its
/// environment on). Monitors that open a service ask for no more than it has.
pub const MAX_SUBSCRIBERS_ENV: &str = "LASHLESS_MAX_SUBSCRIBERS";

/// The subscribers per topic: [`MAX_SUBSCRIBERS`] or [`MAX_SUBSCRIBERS_ENV`].
pub fn max_subscribers() -> Result<usize, IpcError> {
    match std::env::var(MAX_SUBSCRIBERS_ENV) {
        Err(_) => Ok(MAX_SUBSCRIBERS),
        Ok(v) => {
            v.trim().parse::<usize>().ok().filter(|n| (4..=256).contains(n)).ok_or_else(|| {
                IpcError::bad_input(
                    format!("{MAX_SUBSCRIBERS_ENV}={v:?}"),
                    "is invalid: use a whole number from 4 to 256",
                )
            })
        }
    }
}
/// Samples a subscriber may hold at once: every consumer copies a sample out and lets it
/// go, so two is room to spare.
pub const MAX_BORROWED_SAMPLES: usize = 2;
/// Publishers per topic: several controller instances share a `control/<slot>` topic.
pub const MAX_PUBLISHERS: usize = 8;

/// How often a waiting process re-checks that its peers are alive: often enough to
/// notice a crash within a fraction of a second, rarely enough to cost nothing.
pub const LIVENESS_PERIOD: Duration = Duration::from_millis(200);
/// Nodes per service.
pub const MAX_NODES: usize = 32;
/// Event id published after every sample.
pub const DATA_READY: EventId = EventId::new(1);

/// A transport failure, with what was being done when it happened.
#[derive(Debug, thiserror::Error)]
#[error("{context}: {cause}")]
pub struct IpcError {
    /// What was being done (names the topic, node or namespace).
    pub context: String,
    /// Why it failed.
    #[source]
    pub cause: IpcCause,
}

/// Why a transport operation failed.
#[derive(Debug, thiserror::Error)]
pub enum IpcCause {
    /// A value the user gave: a namespace, an environment variable (exit code 2).
    #[error("{0}")]
    BadInput(String),
    /// iceoryx2 refused; its own typed error (`PublisherCreateError`,
    /// `ListenerCreateError`, …), shown by its variant name.
    #[error("{0:?}")]
    Iceoryx(Box<dyn std::error::Error + Send + Sync>),
    /// The operating system refused (the deadline timer's `timerfd`).
    #[error(transparent)]
    Os(#[from] std::io::Error),
    /// No supervisor serves the command channel.
    #[error("no supervisor is running (nobody serves the command channel)")]
    NoServer,
    /// The supervisor did not answer a command in time.
    #[error("the supervisor did not answer within {0:?}")]
    NoReply(Duration),
    /// A single-writer topic already has its writer: another process of the same kind
    /// runs in the namespace.
    #[error("another {0} already runs in this namespace (it publishes this topic); stop it first")]
    Occupied(&'static str),
    /// A directory iceoryx2 keeps for every loop on the machine is not this user's to
    /// write (iceoryx2 makes it owner-only for whoever ran a loop first).
    #[error(
        "permission denied: {} (owner uid {owner}, mode {mode:o}) is where iceoryx2 keeps the loops of every user on this machine, and this user (uid {me}) cannot write it; run as uid {owner}, or remove it as that user when no loop runs",
        .path.display()
    )]
    NoAccess {
        /// The directory.
        path: std::path::PathBuf,
        /// Its owner.
        owner: u32,
        /// Its permission bits.
        mode: u32,
        /// This process's effective uid.
        me: u32,
    },
    /// The namespace's node counter belongs to another user, who could rewrite it under
    /// the loop (every node's id comes from it).
    #[error(
        "{} belongs to uid {owner}, not to this user (uid {me}): another user made the namespace's node counter and could rewrite it under the loop; `lashctl cleanup --namespace <NS>` as uid {owner} or root removes it",
        .path.display()
    )]
    ForeignCounter {
        /// The counter file.
        path: std::path::PathBuf,
        /// Its owner.
        owner: u32,
        /// This process's effective uid.
        me: u32,
    },
}

impl IpcError {
    /// Whether the user's input is at fault (exit code 2) rather than the run (1).
    pub fn is_bad_input(&self) -> bool {
        matches!(self.cause, IpcCause::BadInput(_))
    }

    fn bad_input(context: impl Into<String>, message: impl Into<String>) -> IpcError {
        IpcError { context: context.into(), cause: IpcCause::BadInput(message.into()) }
    }
}

fn err(context: impl Into<String>, e: impl std::error::Error + Send + Sync + 'static) -> IpcError {
    IpcError { context: context.into(), cause: IpcCause::Iceoryx(Box::new(e)) }
}

/// The iceoryx2 file prefix of a namespace.
pub fn prefix(namespace: &str) -> String {
    format!("lashless_{namespace}_")
}

/// iceoryx2 configuration for `namespace`: defaults (no config-file lookup, so no
/// "No config file" warning) with the namespace's file prefix.
pub fn iceoryx_config(namespace: &str) -> Result<IoxConfig, IpcError> {
    let mut cfg = IoxConfig::default();
    cfg.global.prefix = FileName::new(prefix(namespace).as_bytes())
        .map_err(|e| err(format!("namespace {namespace:?} as file prefix"), e))?;
    Ok(cfg)
}

/// Routes iceoryx2's own log through `tracing` at warnings and above.
pub fn init_iceoryx_logging() {
    set_log_level(LogLevel::Warn);
}

/// A process's connection to one loop: its node and namespace.
#[derive(Debug)]
pub struct Endpoint {
    node: Node<Svc>,
    namespace: String,
    max_subscribers: usize,
}

impl Endpoint {
    /// Creates the node `name` in `namespace` with iceoryx2's signal handling disabled
    /// (the process's one stop flag, set by `ctrlc`, decides). Creating a node also
    /// removes the resources of dead nodes a crashed process left behind.
    pub fn open(namespace: &str, name: &str) -> Result<Self, IpcError> {
        topics::validate_namespace(namespace).map_err(|m| IpcError::bad_input("namespace", m))?;
        let max_subscribers = max_subscribers()?;
        if let Some(cause) = no_access() {
            return Err(IpcError { context: format!("opening namespace {namespace:?}"), cause });
        }
        if let Some((path, owner, me)) = foreign_node_counter(namespace) {
            return Err(IpcError {
                context: format!("opening namespace {namespace:?}"),
                cause: IpcCause::ForeignCounter { path, owner, me },
            });
        }
        let cfg = iceoryx_config(namespace)?;
        let node_name: NodeName =
            name.try_into().map_err(|e| err(format!("node name {name:?}"), e))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&cfg)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| err(format!("creating node {name:?}"), e))?;
        let ep = Self { node, namespace: namespace.into(), max_subscribers };
        ep.cleanup_dead_peers();
        restrict_node_counter(namespace);
        Ok(ep)
    }

    /// The namespace.
    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    /// The iceoryx2 node.
    pub fn node(&self) -> &Node<Svc> {
        &self.node
    }

    /// Removes the resources of crashed processes of this namespace; returns how many
    /// dead nodes were cleaned up.
    pub fn cleanup_dead_peers(&self) -> u64 {
        let mut dead = 0;
        let _ = Node::<Svc>::list(self.node.config(), |state| {
            if let NodeState::Dead(view) = state {
                let name = view.details().as_ref().map(|d| d.name().to_string());
                tracing::info!(node = ?name, "removing resources of a dead process");
                if view.try_remove_stale_resources().is_ok() {
                    dead += 1;
                }
            }
            CallbackProgression::Continue
        });
        dead
    }

    fn service_name(&self, topic: &str) -> Result<ServiceName, IpcError> {
        let full = topics::service_name(&self.namespace, topic);
        full.as_str().try_into().map_err(|e| err(format!("service name {full:?}"), e))
    }

    /// Opens (or creates) topic `T` and its wake-up event service with the project's QoS.
    /// Every process calls this one function, so the QoS always agree.
    pub fn topic<T: topics::Topic>(&self) -> Result<TopicPorts<T::Sample>, IpcError> {
        self.topic_id(T::ID)
    }

    /// The `control/<slot>` topic of `slot` (a slot chosen at run time).
    pub fn control_topic(&self, slot: Slot) -> Result<TopicPorts<ControlSample>, IpcError> {
        // Both control topics carry `ControlSample`; the compiler checks it here.
        let _: fn() -> <topics::ControlContact as topics::Topic>::Sample = ControlSample::default;
        let _: fn() -> <topics::ControlBacklash as topics::Topic>::Sample = ControlSample::default;
        self.topic_id(TopicId::control(slot))
    }

    /// Publishers attached to topic `id` now (opening it if no process has yet).
    pub fn publishers(&self, id: TopicId) -> Result<usize, IpcError> {
        struct Count<'a>(&'a Endpoint);
        impl topics::Visitor for Count<'_> {
            type Output = Result<usize, IpcError>;
            fn visit<T: topics::Topic>(&mut self) -> Self::Output {
                Ok(self.0.topic::<T>()?.publishers())
            }
        }
        id.accept(&mut Count(self))
    }

    fn topic_id<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
        &self,
        id: TopicId,
    ) -> Result<TopicPorts<T>, IpcError> {
        let topic = id.name();
        let name = self.service_name(topic)?;
        // An existing service is taken with whatever room for subscribers it was created
        // with (a monitor must not fail on a loop started with another
        // LASHLESS_MAX_SUBSCRIBERS); a missing one is created with ours.
        let data = |subscribers: usize| {
            self.node
                .service_builder(&name)
                .publish_subscribe::<T>()
                .max_publishers(MAX_PUBLISHERS)
                .max_subscribers(subscribers)
                .max_nodes(MAX_NODES)
                .subscriber_max_buffer_size(RECORDER_BUFFER)
                .subscriber_max_borrowed_samples(MAX_BORROWED_SAMPLES)
                .history_size(0)
                .enable_safe_overflow(true)
        };
        let data = data(1)
            .open()
            .or_else(|_| data(self.max_subscribers).open_or_create())
            .map_err(|e| {
                err(format!("opening topic {topic:?} (is a peer of another version running?)"), e)
            })?;
        let wake = |listeners: usize| {
            self.node
                .service_builder(&name)
                .event()
                .max_notifiers(MAX_PUBLISHERS)
                .max_listeners(listeners)
                .max_nodes(MAX_NODES)
                // One event id is used (DATA_READY). A listener's every drain walks the
                // whole id range (iceoryx2's default is 256 counters): with 255 ids it was
                // a tenth of the supervisor's CPU time at 10 kHz.
                .event_id_max_value(DATA_READY.as_value())
        };
        let wake = wake(1)
            .open()
            .or_else(|_| wake(self.max_subscribers).open_or_create())
            .map_err(|e| err(format!("opening event service of {topic:?}"), e))?;
        Ok(TopicPorts { id, data, wake })
    }
}

/// A pub-sub topic with its wake-up event service.
#[derive(Debug)]
pub struct TopicPorts<T: ZeroCopySend + std::fmt::Debug + 'static> {
    id: TopicId,
    data: publish_subscribe::PortFactory<Svc, T, ()>,
    wake: event::PortFactory<Svc>,
}

impl<T: ZeroCopySend + std::fmt::Debug + Copy + 'static> TopicPorts<T> {
    /// The topic's short name.
    pub fn name(&self) -> &'static str {
        self.id.name()
    }

    /// Publishers currently attached (0 once the producer left or was cleaned up).
    pub fn publishers(&self) -> usize {
        self.data.dynamic_config().number_of_publishers()
    }

    /// Subscribers currently attached.
    pub fn subscribers(&self) -> usize {
        self.data.dynamic_config().number_of_subscribers()
    }

    /// A publisher that notifies listeners after every sample. On a single-writer topic
    /// (`sensor`, `reference`, `cycle`, `actuator`: [`Writers::Sole`]) it is refused when
    /// another process of that kind publishes it already. Dead peers were cleaned when the
    /// endpoint opened, so a crashed writer's restart is not refused; two started at the
    /// same instant may both be (both see two publishers).
    pub fn sender(&self) -> Result<Sender<T>, IpcError> {
        let Writers::Sole(writer) = self.id.writers() else {
            return self.any_sender();
        };
        let occupied = || IpcError {
            context: format!("publishing {:?}", self.name()),
            cause: IpcCause::Occupied(writer),
        };
        if self.publishers() > 0 {
            return Err(occupied());
        }
        let sender = self.any_sender()?;
        if self.publishers() > 1 {
            return Err(occupied());
        }
        Ok(sender)
    }

    fn any_sender(&self) -> Result<Sender<T>, IpcError> {
        let publisher = self
            .data
            .publisher_builder()
            .create()
            .map_err(|e| err(format!("publisher on {:?}", self.name()), e))?;
        let notifier = self
            .wake
            .notifier_builder()
            .default_event_id(DATA_READY)
            .create()
            .map_err(|e| err(format!("notifier on {:?}", self.name()), e))?;
        Ok(Sender { publisher, notifier, topic: self.name() })
    }

    /// A subscriber with its listener; `buffer` is the queue depth (≤ [`RECORDER_BUFFER`]).
    pub fn receiver(&self, buffer: usize) -> Result<Receiver<T>, IpcError> {
        let subscriber = self.subscriber(buffer)?;
        let listener = self
            .wake
            .listener_builder()
            .create()
            .map_err(|e| err(format!("listener on {:?}", self.name()), e))?;
        Ok(Receiver { subscriber, listener, topic: self.name() })
    }
}

impl<T: ZeroCopySend + std::fmt::Debug + Copy + 'static> TopicPorts<T> {
    /// A subscriber without a listener, for monitors that read at their own pace (a
    /// recorder, an echo, a dashboard): the loop's publishers notify listeners after every
    /// sample, one wake-up per listener on the loop's critical path, and a monitor that
    /// polls its queue has none. `buffer` as for [`TopicPorts::receiver`].
    pub fn poller(&self, buffer: usize) -> Result<Poller<T>, IpcError> {
        Ok(Poller { subscriber: self.subscriber(buffer)?, topic: self.name() })
    }

    fn subscriber(&self, buffer: usize) -> Result<Subscriber<Svc, T, ()>, IpcError> {
        self.data
            .subscriber_builder()
            .buffer_size(buffer.clamp(1, RECORDER_BUFFER))
            .create()
            .map_err(|e| err(format!("subscriber on {:?}", self.name()), e))
    }
}

/// Receives samples of one topic by polling: no listener, so no wake-up costs the
/// publisher anything.
#[derive(Debug)]
pub struct Poller<T: ZeroCopySend + std::fmt::Debug + 'static> {
    subscriber: Subscriber<Svc, T, ()>,
    topic: &'static str,
}

impl<T: ZeroCopySend + std::fmt::Debug + Copy + 'static> Poller<T> {
    /// Takes the next queued sample, if any.
    pub fn try_recv(&self) -> Result<Option<T>, IpcError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
            Ok(None) => Ok(None),
            Err(e) => Err(err(format!("receiving on {:?}", self.topic), e)),
        }
    }
}

/// Publishes samples of one topic and wakes its listeners.
#[derive(Debug)]
pub struct Sender<T: ZeroCopySend + std::fmt::Debug + 'static> {
    publisher: Publisher<Svc, T, ()>,
    notifier: Notifier<Svc>,
    topic: &'static str,
}

impl<T: ZeroCopySend + std::fmt::Debug + Copy + 'static> Sender<T> {
    /// Sends a copy of `value` and notifies. Real-time path: no allocation of ours
    /// (iceoryx2's loan makes one, counted in [`crate::io::heap`]).
    pub fn send(&self, value: T) -> Result<(), IpcError> {
        crate::io::heap::in_transport(|| self.publisher.send_copy(value))
            .map_err(|e| err(format!("sending on {:?}", self.topic), e))?;
        self.notifier.notify().map_err(|e| err(format!("notifying on {:?}", self.topic), e))?;
        Ok(())
    }

    /// Sends a copy of `value` without waking anyone: for a sample its consumers read
    /// when they wake for another (the reference one tick ahead of the sensor that will
    /// use it). Real-time path: no syscall, no allocation of ours.
    pub fn send_silent(&self, value: T) -> Result<(), IpcError> {
        crate::io::heap::in_transport(|| self.publisher.send_copy(value))
            .map_err(|e| err(format!("sending on {:?}", self.topic), e))?;
        Ok(())
    }

    /// Wakes the listeners for the samples sent silently before.
    pub fn notify(&self) -> Result<(), IpcError> {
        self.notifier.notify().map_err(|e| err(format!("notifying on {:?}", self.topic), e))?;
        Ok(())
    }
}

/// Receives samples of one topic; its listener can be attached to a [`WaitSet`].
#[derive(Debug)]
pub struct Receiver<T: ZeroCopySend + std::fmt::Debug + 'static> {
    subscriber: Subscriber<Svc, T, ()>,
    listener: Listener<Svc>,
    topic: &'static str,
}

impl<T: ZeroCopySend + std::fmt::Debug + Copy + 'static> Receiver<T> {
    /// The listener to attach to a WaitSet.
    pub fn listener(&self) -> &Listener<Svc> {
        &self.listener
    }

    /// Takes the next queued sample, if any. Also consumes pending wake-ups so a WaitSet
    /// does not fire again for data already read. Real-time path.
    pub fn try_recv(&self) -> Result<Option<T>, IpcError> {
        let _ = self.listener.try_wait(|_| {});
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
            Ok(None) => Ok(None),
            Err(e) => Err(err(format!("receiving on {:?}", self.topic), e)),
        }
    }
}

impl<T: ZeroCopySend + std::fmt::Debug + Copy + 'static> Receiver<T> {
    /// [`Receiver::try_recv`] with the publisher the sample came from.
    pub fn try_recv_from(&self) -> Result<Option<(T, Origin)>, IpcError> {
        let _ = self.listener.try_wait(|_| {});
        self.next_from()
    }

    /// The next queued sample, leaving the listener alone: for a receiver whose listener
    /// is attached to a [`Waiter`], which consumes the wake-ups of the listeners that
    /// fired, once per wake-up (`try_recv` drains the listener on every call: a syscall
    /// per call, most of them finding nothing). Real-time path.
    pub fn next(&self) -> Result<Option<T>, IpcError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
            Ok(None) => Ok(None),
            Err(e) => Err(err(format!("receiving on {:?}", self.topic), e)),
        }
    }

    /// [`Receiver::next`] with the publisher the sample came from.
    pub fn next_from(&self) -> Result<Option<(T, Origin)>, IpcError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some((*sample.payload(), Origin(sample.origin())))),
            Ok(None) => Ok(None),
            Err(e) => Err(err(format!("receiving on {:?}", self.topic), e)),
        }
    }

    /// Whether a sample is queued (cheap: no syscall; what a spinning wait polls).
    pub fn has_samples(&self) -> bool {
        // A broken connection reads as "ready", so the caller's `try_recv` reports it.
        self.subscriber.has_samples().unwrap_or(true)
    }
}

/// Which publisher a sample came from (iceoryx2's unique publisher id).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Origin(iceoryx2::identifiers::UniquePublisherId);

impl Origin {
    /// The publisher id's raw value, unique among the publishers that ever ran.
    pub fn key(&self) -> u128 {
        self.0.value()
    }
}

/// How a loop process waits for its next sample.
///
/// On the 2-core VM of docs/benchmarks.md an event wake-up costs ~4 µs when producer and consumer
/// share a core and ~35 µs across cores (an idle vCPU must be woken), while a spinning
/// consumer sees a sample within ~0.5 µs but burns its core — and two spinners on one
/// core cost a 4 ms time slice. `lashctl`'s latency benchmark measures all three.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitStrategy {
    /// Sleep in the WaitSet until a publisher's notification: the CPU idles between ticks.
    Event,
    /// Busy-poll the subscribers: lowest hand-over latency, one core per process.
    Spin,
    /// Busy-poll for up to the given time, then sleep like [`WaitStrategy::Event`]: fast
    /// hand-over for replies that come quickly (a controller's output, the actuator
    /// command), idle CPU between ticks.
    SpinThenBlock(Duration),
}

impl WaitStrategy {
    /// The default spin budget of `spin-then-block`.
    pub const DEFAULT_SPIN: Duration = Duration::from_micros(200);

    /// Parses a strategy name (`event`, `spin`, `spin-then-block`), with the spin budget
    /// for the last.
    pub fn parse(name: &str, spin: Duration) -> Option<Self> {
        match name {
            "event" => Some(Self::Event),
            "spin" => Some(Self::Spin),
            "spin-then-block" => Some(Self::SpinThenBlock(spin)),
            _ => None,
        }
    }

    /// The strategy's command-line name.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Event => "event",
            Self::Spin => "spin",
            Self::SpinThenBlock(_) => "spin-then-block",
        }
    }

    /// Names accepted by [`WaitStrategy::parse`].
    pub const NAMES: [&'static str; 3] = ["event", "spin", "spin-then-block"];
}

/// A one-shot CLOCK_MONOTONIC timer (Linux `timerfd`) that a [`WaitSet`] can wait on.
///
/// iceoryx2's WaitSet timeout is epoll's, which rounds up to whole milliseconds: a
/// 500 µs deadline becomes 1 ms, after the next tick of a 1 kHz loop has begun. Armed
/// with the exact remaining time, this timer wakes the WaitSet on the deadline itself
/// (hrtimer precision).
#[derive(Debug)]
pub struct DeadlineTimer {
    fd: FileDescriptor,
}

impl DeadlineTimer {
    /// A disarmed timer.
    pub fn new() -> Result<Self, IpcError> {
        // SAFETY: plain syscall; the returned descriptor is owned by `FileDescriptor`.
        let raw = unsafe {
            libc::timerfd_create(libc::CLOCK_MONOTONIC, libc::TFD_NONBLOCK | libc::TFD_CLOEXEC)
        };
        let fd = FileDescriptor::new(raw).ok_or_else(|| IpcError {
            context: "creating a deadline timer (timerfd_create)".into(),
            cause: std::io::Error::last_os_error().into(),
        })?;
        Ok(Self { fd })
    }

    /// Arms the timer to fire once after `after`; a zero duration fires at once (after
    /// 1 ns: timerfd would read zero as disarm). [`DeadlineTimer::disarm`] disarms.
    pub fn arm(&self, after: Duration) {
        let after = if after.is_zero() { Duration::from_nanos(1) } else { after };
        self.set(after);
    }

    /// Disarms the timer and consumes a pending expiry.
    pub fn disarm(&self) {
        self.set(Duration::ZERO);
        let mut expirations = 0u64;
        // SAFETY: reads 8 bytes into a u64 we own from our non-blocking timerfd.
        let _ = unsafe { libc::read(self.raw(), (&raw mut expirations).cast::<libc::c_void>(), 8) };
    }

    /// Consumes the expiry of a timer that fired (one-shot: it is disarmed already).
    pub fn consume(&self) {
        let mut expirations = 0u64;
        // SAFETY: reads 8 bytes into a u64 we own from our non-blocking timerfd.
        let _ = unsafe { libc::read(self.raw(), (&raw mut expirations).cast::<libc::c_void>(), 8) };
    }

    pub(crate) fn raw(&self) -> i32 {
        // SAFETY: the descriptor stays owned by `self.fd`; we only pass it to syscalls.
        unsafe { self.fd.native_handle() }
    }

    fn set(&self, after: Duration) {
        let spec = libc::itimerspec {
            it_interval: libc::timespec { tv_sec: 0, tv_nsec: 0 },
            it_value: libc::timespec {
                tv_sec: after.as_secs() as libc::time_t,
                tv_nsec: after.subsec_nanos() as libc::c_long,
            },
        };
        // SAFETY: valid timerfd and a fully initialised itimerspec; no old value wanted.
        let _ = unsafe { libc::timerfd_settime(self.raw(), 0, &spec, std::ptr::null_mut()) };
    }
}

impl FileDescriptorBased for DeadlineTimer {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.fd
    }
}

impl SynchronousMultiplexing for DeadlineTimer {}

/// How a loop process waits: an epoll instance over its listeners' descriptors, a
/// [`DeadlineTimer`] for exact deadlines, and the [`WaitStrategy`].
///
/// ```ignore
/// let waiter = Waiter::new(strategy)?;
/// let _guards = [waiter.attach(rx.listener())?, waiter.attach_timer()?];
/// waiter.wait(timeout, || rx.has_samples())?;
/// ```
///
/// A wake-up costs what it does in syscalls: the waiter consumes the notifications of the
/// listeners that fired, once each (not of every receiver, nor at every receive), and
/// keeps the timer armed across wake-ups that wait for the same deadline (a tick's
/// failover deadline is the same for its three wake-ups). It waits in `epoll_wait` itself
/// rather than in an iceoryx2 WaitSet, whose every wait allocates (three heap
/// allocations a call in 0.10: the loop processes allocate nothing per tick).
#[derive(Debug)]
pub struct Waiter<'a> {
    epoll: std::os::fd::OwnedFd,
    timer: DeadlineTimer,
    strategy: WaitStrategy,
    /// The attached listeners, by their file descriptor.
    listeners: std::cell::RefCell<Vec<(i32, &'a Listener<Svc>)>>,
    /// Whether the timer is attached.
    timer_attached: std::cell::Cell<bool>,
    /// Where the armed timer fires, if it is armed.
    armed: std::cell::Cell<Option<std::time::Instant>>,
}

/// How far a deadline may lie from the armed one for the timer to be kept as it is: the
/// wake-ups of one tick compute the same deadline from clocks read microseconds apart.
const REARM_TOLERANCE: Duration = Duration::from_micros(5);

/// The most descriptors one wake-up reports (a loop process has at most five).
const MAX_FIRED: usize = 16;

/// An attachment to a [`Waiter`]: it lasts as long as the guard.
#[derive(Debug)]
pub struct WaitGuard<'w, 'a> {
    waiter: &'w Waiter<'a>,
    fd: i32,
}

impl Drop for WaitGuard<'_, '_> {
    fn drop(&mut self) {
        self.waiter.detach(self.fd);
    }
}

impl<'a> Waiter<'a> {
    /// A waiter with nothing attached yet.
    pub fn new(strategy: WaitStrategy) -> Result<Self, IpcError> {
        use std::os::fd::FromRawFd as _;
        // SAFETY: plain syscall; the returned descriptor is owned by the `OwnedFd`.
        let raw = unsafe { libc::epoll_create1(libc::EPOLL_CLOEXEC) };
        if raw < 0 {
            return Err(IpcError {
                context: "creating the waiter (epoll_create1)".into(),
                cause: std::io::Error::last_os_error().into(),
            });
        }
        Ok(Self {
            // SAFETY: `raw` is a fresh descriptor nothing else owns.
            epoll: unsafe { std::os::fd::OwnedFd::from_raw_fd(raw) },
            timer: DeadlineTimer::new()?,
            strategy,
            listeners: std::cell::RefCell::new(Vec::new()),
            timer_attached: std::cell::Cell::new(false),
            armed: std::cell::Cell::new(None),
        })
    }

    /// The strategy.
    pub fn strategy(&self) -> WaitStrategy {
        self.strategy
    }

    fn epoll_fd(&self) -> i32 {
        use std::os::fd::AsRawFd as _;
        self.epoll.as_raw_fd()
    }

    /// Adds `fd` to the epoll set, readable, reported by its number.
    fn watch(&self, fd: i32, what: &str) -> Result<(), IpcError> {
        let mut ev = libc::epoll_event { events: libc::EPOLLIN as u32, u64: fd as u64 };
        // SAFETY: valid epoll and target descriptors, an initialised event we own.
        let rc = unsafe { libc::epoll_ctl(self.epoll_fd(), libc::EPOLL_CTL_ADD, fd, &mut ev) };
        if rc != 0 {
            let e = std::io::Error::last_os_error();
            // Attached again while attached: it already is.
            if e.raw_os_error() != Some(libc::EEXIST) {
                return Err(IpcError { context: format!("attaching {what}"), cause: e.into() });
            }
        }
        Ok(())
    }

    fn detach(&self, fd: i32) {
        // SAFETY: valid epoll descriptor; removing a descriptor has no memory effects.
        unsafe {
            libc::epoll_ctl(self.epoll_fd(), libc::EPOLL_CTL_DEL, fd, std::ptr::null_mut());
        }
        if fd == self.timer.raw() {
            self.timer_attached.set(false);
        } else {
            self.listeners.borrow_mut().retain(|(f, _)| *f != fd);
        }
    }

    /// Wakes the waiter when `listener` is notified; the waiter consumes its wake-ups
    /// (read its samples with [`Receiver::next`]).
    pub fn attach<'w>(
        &'w self,
        listener: &'a Listener<Svc>,
    ) -> Result<WaitGuard<'w, 'a>, IpcError> {
        // SAFETY: the descriptor stays owned by the listener, which outlives the guard
        // ('a); it is only passed to epoll_ctl.
        let fd = unsafe { listener.file_descriptor().native_handle() };
        self.watch(fd, "a listener")?;
        let mut listeners = self.listeners.borrow_mut();
        listeners.retain(|(f, _)| *f != fd);
        listeners.push((fd, listener));
        Ok(WaitGuard { waiter: self, fd })
    }

    /// Attaches the deadline timer (once, before the first [`Waiter::wait`]).
    pub fn attach_timer(&self) -> Result<WaitGuard<'_, 'a>, IpcError> {
        let fd = self.timer.raw();
        self.watch(fd, "the deadline timer")?;
        self.timer_attached.set(true);
        Ok(WaitGuard { waiter: self, fd })
    }

    /// Consumes the pending wake-ups of every attached listener (after a spin, which
    /// reads no notification).
    fn drain_all(&self) {
        for (_, l) in self.listeners.borrow().iter() {
            let _ = l.try_wait(|_| {});
        }
    }

    /// Waits with the strategy until `ready()` (spinning) or a listener fires (blocking),
    /// at most `timeout`, which is kept to the microsecond. Returns whether something may
    /// have arrived; the caller drains its receivers either way.
    pub fn wait(&self, timeout: Duration, ready: impl Fn() -> bool) -> Result<bool, IpcError> {
        let start = std::time::Instant::now();
        let spin = match self.strategy {
            WaitStrategy::Event => Duration::ZERO,
            WaitStrategy::Spin => timeout,
            WaitStrategy::SpinThenBlock(s) => s.min(timeout),
        };
        if !spin.is_zero() {
            loop {
                if ready() {
                    self.drain_all();
                    return Ok(true);
                }
                if start.elapsed() >= spin {
                    break;
                }
                std::hint::spin_loop();
            }
            if self.strategy == WaitStrategy::Spin {
                return Ok(false);
            }
        }
        let left = if spin.is_zero() { timeout } else { timeout.saturating_sub(start.elapsed()) };
        if left.is_zero() {
            let ready = ready();
            if ready {
                self.drain_all();
            }
            return Ok(ready);
        }
        let backstop = if left.subsec_nanos() % 1_000_000 == 0 || !self.timer_attached.get() {
            // Whole milliseconds (the retransmit and liveness waits): epoll's own timeout
            // is exact, and the timer is not needed; one armed for an earlier deadline
            // would only wake the process for nothing.
            if self.armed.take().is_some() {
                self.timer.disarm();
            }
            left
        } else {
            // The timer ends the wait on time; epoll's own (millisecond) timeout is only a
            // backstop. Armed already for this deadline, it is left as it is.
            let deadline = std::time::Instant::now() + left;
            let same = self.armed.get().is_some_and(|a| {
                a.max(deadline).duration_since(a.min(deadline)) <= REARM_TOLERANCE
            });
            if !same {
                self.timer.arm(left);
                self.armed.set(Some(deadline));
            }
            left + Duration::from_millis(2)
        };
        self.wait_once(backstop)
    }

    /// One `epoll_wait`: consumes the wake-ups of the descriptors that fired (a listener's
    /// notifications, the timer's expiry). Returns whether any fired; a signal ends the
    /// wait early with none (the caller looks at its stop flag).
    fn wait_once(&self, timeout: Duration) -> Result<bool, IpcError> {
        let mut events = [libc::epoll_event { events: 0, u64: 0 }; MAX_FIRED];
        // Rounded up to whole milliseconds, never 0 (which would not wait): the timer
        // keeps the exact deadline.
        let ms = timeout.as_nanos().div_ceil(1_000_000).clamp(1, i32::MAX as u128) as i32;
        // SAFETY: valid epoll descriptor and a buffer of MAX_FIRED events we own.
        let n =
            unsafe { libc::epoll_wait(self.epoll_fd(), events.as_mut_ptr(), MAX_FIRED as i32, ms) };
        if n < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() == std::io::ErrorKind::Interrupted {
                return Ok(false);
            }
            return Err(IpcError {
                context: "waiting for samples (epoll_wait)".into(),
                cause: e.into(),
            });
        }
        let n = n as usize;
        if n == MAX_FIRED {
            // More than one call reports (never in a loop process): drain them all.
            self.drain_all();
        }
        let listeners = self.listeners.borrow();
        let timer = self.timer.raw();
        for ev in &events[..n] {
            let fd = ev.u64 as i32;
            if fd == timer {
                self.timer.consume();
                self.armed.set(None);
            } else if let Some((_, l)) = listeners.iter().find(|(f, _)| *f == fd) {
                let _ = l.try_wait(|_| {});
            }
        }
        Ok(n > 0)
    }
}

/// Sleeps in `waitset` (listeners attached by the caller) until an attachment fires
/// or `timeout` passes. Returns `Ok(true)` if something fired.
pub fn wait(waitset: &WaitSet<Svc>, timeout: Duration) -> Result<bool, IpcError> {
    let mut fired = false;
    waitset
        .wait_and_process_once_with_timeout(
            |_| {
                fired = true;
                CallbackProgression::Continue
            },
            timeout,
        )
        .map_err(|e| err("waiting for samples", e))?;
    Ok(fired)
}

/// A WaitSet that leaves signals to the process's own stop flag.
pub fn waitset() -> Result<WaitSet<Svc>, IpcError> {
    WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(|e| err("creating a WaitSet", e))
}

/// iceoryx2 0.10 creates the per-prefix node counter (`…global_mgmt` in /dev/shm) with
/// read and write for everyone: `GlobalManagementSegment::open_or_create` asks for global
/// access unconditionally, and no configuration changes it. A namespace's counter is made
/// owner-only once it exists, so another user can neither read nor corrupt it (a file of
/// another owner is left as it is: chmod is refused anyway). The other files of a loop
/// are iceoryx2's own, created owner-only.
fn restrict_node_counter(namespace: &str) {
    use std::os::unix::fs::PermissionsExt as _;
    for f in leftover_files(namespace) {
        if f.to_string_lossy().ends_with("global_mgmt")
            && std::fs::metadata(&f).is_ok_and(|m| m.permissions().mode() & 0o077 != 0)
        {
            let _ = std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o600));
        }
    }
}

/// The first of iceoryx2's directories that exists and this user cannot write and
/// enter (iceoryx2 itself only says `InternalError`).
fn no_access() -> Option<IpcCause> {
    use std::os::unix::fs::MetadataExt as _;
    // SAFETY: geteuid has no preconditions and cannot fail.
    let me = unsafe { libc::geteuid() };
    ["/tmp/iceoryx2", "/tmp/iceoryx2/nodes", "/tmp/iceoryx2/services", "/dev/shm"]
        .into_iter()
        .find_map(|dir| {
            let meta = std::fs::metadata(dir).ok()?;
            let c = std::ffi::CString::new(dir).ok()?;
            // SAFETY: access(2) reads the NUL-terminated path and has no other effect.
            let denied = unsafe { libc::access(c.as_ptr(), libc::W_OK | libc::X_OK) } != 0;
            denied.then(|| IpcCause::NoAccess {
                path: dir.into(),
                owner: meta.uid(),
                mode: meta.mode() & 0o7777,
                me,
            })
        })
}

/// The namespace's node counter when it is not this user's own plain file: its path,
/// its owner and this process's uid. iceoryx2 opens whatever file has the counter's name
/// (the same in every namespace), so a file another user made first would hand out the
/// loop's node ids and could be rewritten under it.
fn foreign_node_counter(namespace: &str) -> Option<(std::path::PathBuf, u32, u32)> {
    use std::os::unix::fs::MetadataExt as _;
    // SAFETY: geteuid has no preconditions and cannot fail.
    let me = unsafe { libc::geteuid() };
    leftover_files(namespace).into_iter().find_map(|f| {
        if !f.to_string_lossy().ends_with("global_mgmt") {
            return None;
        }
        let meta = std::fs::symlink_metadata(&f).ok()?;
        (!meta.file_type().is_file() || meta.uid() != me).then(|| (f, meta.uid(), me))
    })
}

/// Removes the namespace's node counter if another user made it (`lashctl cleanup`
/// only: the tidying after other commands leaves it, and their refusal names it);
/// returns its owner. Where this user may not remove it, the error says who may.
pub fn remove_foreign_node_counter(namespace: &str) -> Result<Option<u32>, IpcError> {
    let Some((path, owner, me)) = foreign_node_counter(namespace) else { return Ok(None) };
    if std::fs::remove_file(&path).is_err() {
        return Err(IpcError {
            context: format!("cleaning up namespace {namespace:?}"),
            cause: IpcCause::ForeignCounter { path, owner, me },
        });
    }
    Ok(Some(owner))
}

/// Files iceoryx2 keeps for `namespace` in `/dev/shm` and under its root directory
/// (for leak checks in tests and launch.sh). The 16-byte `…global_mgmt` node counter
/// that iceoryx2 keeps on purpose is listed too.
pub fn leftover_files(namespace: &str) -> Vec<std::path::PathBuf> {
    let p = prefix(namespace);
    let mut out = Vec::new();
    let roots = ["/dev/shm", "/tmp/iceoryx2", "/tmp/iceoryx2/nodes", "/tmp/iceoryx2/services"];
    for dir in roots {
        if let Ok(entries) = std::fs::read_dir(dir) {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(&p) {
                    out.push(e.path());
                }
            }
        }
    }
    out
}

/// Watches one upstream topic for its producer going away.
///
/// Before the producer first appears we simply wait (start-up order is free); once it
/// has been seen, a publisher count of zero — after dead nodes were cleaned up, so a
/// `kill -9` counts too — means the peer is gone.
#[derive(Debug)]
pub struct PeerWatch {
    seen: bool,
    last_data: Option<std::time::Instant>,
    next_check: Duration,
    waiting: bool,
    /// The verdict of the last check, which stands until the next one.
    gone: bool,
}

/// What [`PeerWatch::follow`] found out about the producer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Upstream {
    /// There (or not seen yet).
    Alive,
    /// Back after it had left.
    Back,
    /// It just left; the consumer waits for a restarted one.
    Left,
    /// Still gone; still waiting.
    Waiting,
    /// Gone after it ended the run: the consumer's work is done.
    Ended,
    /// Gone without ending the run, and the consumer does not wait.
    Lost,
}

impl Default for PeerWatch {
    fn default() -> Self {
        Self::new()
    }
}

impl PeerWatch {
    /// A watch that has not seen its producer yet.
    pub fn new() -> Self {
        Self {
            seen: false,
            last_data: None,
            next_check: Duration::ZERO,
            waiting: false,
            gone: false,
        }
    }

    /// Notes that data arrived (the producer exists).
    pub fn saw_data(&mut self) {
        self.seen = true;
        self.last_data = Some(std::time::Instant::now());
    }

    /// How long since data last arrived (None before the first): the liveness of a
    /// producer known only by its data (over a bridge).
    pub fn silent_for(&self) -> Option<Duration> {
        self.last_data.map(|t| t.elapsed())
    }

    /// True when the producer is gone. Checks at most every [`LIVENESS_PERIOD`]; between
    /// checks the last verdict stands (a rate-limited check is not news that the producer
    /// is back, so a follower reports each transition once).
    pub fn gone<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
        &mut self,
        ep: &Endpoint,
        topic: &TopicPorts<T>,
        now: Duration,
    ) -> bool {
        // While data flows the producer is alive: skip the check, whose dead-node scan
        // (a directory walk) would otherwise cost every process milliseconds per second
        // and show up as deadline misses.
        if self.last_data.is_some_and(|t| t.elapsed() < LIVENESS_PERIOD) {
            self.gone = false;
            return false;
        }
        if now < self.next_check {
            return self.gone;
        }
        self.next_check = now + LIVENESS_PERIOD;
        ep.cleanup_dead_peers();
        let alive = topic.publishers() > 0;
        if alive {
            self.seen = true;
        }
        self.gone = self.seen && !alive;
        self.gone
    }
}

impl PeerWatch {
    /// [`PeerWatch::gone`] with a consumer's policy: after the run `ended` a gone producer
    /// is the end; otherwise, with `wait_for_peers` (realtime loops), the consumer waits
    /// for a restarted one — `Left` and `Back` come once each, for the caller to report.
    pub fn follow<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
        &mut self,
        ep: &Endpoint,
        topic: &TopicPorts<T>,
        now: Duration,
        ended: bool,
        wait_for_peers: bool,
    ) -> Upstream {
        if !self.gone(ep, topic, now) {
            return if std::mem::take(&mut self.waiting) {
                Upstream::Back
            } else {
                Upstream::Alive
            };
        }
        if ended {
            Upstream::Ended
        } else if !wait_for_peers {
            Upstream::Lost
        } else if std::mem::replace(&mut self.waiting, true) {
            Upstream::Waiting
        } else {
            Upstream::Left
        }
    }
}

/// What [`cleanup_namespace`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Dead nodes whose resources were removed.
    pub dead_removed: u64,
    /// Nodes still alive in the namespace (other loops' processes).
    pub alive: u64,
    /// Whether iceoryx2's per-prefix node counter was removed (only when nothing is alive).
    pub counter_removed: bool,
}

/// Removes everything crashed processes of `namespace` left, and — when no process of
/// the namespace is alive — the node counter iceoryx2 keeps per prefix, so that a
/// finished loop leaves no file at all.
pub fn cleanup_namespace(namespace: &str) -> Result<CleanupReport, IpcError> {
    let mut report = CleanupReport::default();
    {
        let ep = Endpoint::open(namespace, "cleanup")?;
        report.dead_removed = ep.cleanup_dead_peers();
        let own = *ep.node.id();
        let _ = Node::<Svc>::list(ep.node.config(), |state| {
            if let NodeState::Alive(view) = &state
                && *view.id() != own
            {
                report.alive += 1;
            }
            CallbackProgression::Continue
        });
    }
    if report.alive == 0 {
        for f in leftover_files(namespace) {
            if f.to_string_lossy().ends_with("global_mgmt") && std::fs::remove_file(&f).is_ok() {
                report.counter_removed = true;
            }
        }
    }
    Ok(report)
}

/// Name of the command channel (request-response; the supervisor serves it).
pub const COMMAND: &str = "command";

/// The command service type.
pub type CommandService = iceoryx2::service::port_factory::request_response::PortFactory<
    Svc,
    crate::wire::CommandRequest,
    (),
    crate::wire::CommandReply,
    (),
>;

impl Endpoint {
    /// Opens (or creates) the command channel with the project's QoS.
    pub fn command_service(&self) -> Result<CommandService, IpcError> {
        let name = self.service_name(COMMAND)?;
        self.node
            .service_builder(&name)
            .request_response::<crate::wire::CommandRequest, crate::wire::CommandReply>()
            .max_servers(2)
            .max_clients(8)
            .max_nodes(MAX_NODES)
            .max_active_requests_per_client(2)
            .max_response_buffer_size(2)
            .open_or_create()
            .map_err(|e| err("opening the command channel", e))
    }
}

/// Sends one command to the supervisor of `namespace` and waits up to `timeout` for the
/// reply. Errors when no supervisor serves the channel.
pub fn send_command(
    namespace: &str,
    request: crate::wire::CommandRequest,
    timeout: Duration,
) -> Result<crate::wire::CommandReply, IpcError> {
    let ep = Endpoint::open(namespace, "lashctl-command")?;
    let service = ep.command_service()?;
    if service.dynamic_config().number_of_servers() == 0 {
        return Err(IpcError {
            context: format!("namespace {namespace:?}"),
            cause: IpcCause::NoServer,
        });
    }
    let client =
        service.client_builder().create().map_err(|e| err("creating a command client", e))?;
    let pending = client.send_copy(request).map_err(|e| err("sending the command", e))?;
    let start = std::time::Instant::now();
    loop {
        if let Some(reply) = pending.receive().map_err(|e| err("receiving the reply", e))? {
            return Ok(*reply.payload());
        }
        if start.elapsed() > timeout {
            return Err(IpcError {
                context: format!("namespace {namespace:?}"),
                cause: IpcCause::NoReply(timeout),
            });
        }
        std::thread::sleep(Duration::from_micros(200));
    }
}
