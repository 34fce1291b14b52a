//! The loop's topics, declared once ([`topics!`]): name, sample type, writers. Every
//! loop lives under `lashless/<namespace>/`.
//!
//! | topic | publisher | subscribers |
//! |---|---|---|
//! | `sensor` | plant-proc or a hardware driver | supervisor, reference-proc, monitors |
//! | `reference` | reference-proc | supervisor, monitors |
//! | `cycle` | supervisor-proc | every controller-proc, monitors |
//! | `control/contact`, `control/backlash` | every controller instance of the slot | supervisor, monitors |
//! | `actuator` | supervisor-proc | plant-proc or the driver, monitors |
//! | `events` | supervisor-proc, plant-proc | monitors, launch.sh's recorder |
//!
//! Each pub-sub topic has an event service of the same name that the publisher
//! notifies after every send, so consumers sleep in a WaitSet instead of polling.

use crate::wire::fields::Fields;
use crate::wire::{
    ActuatorSample, ControlSample, CycleSample, EventSample, ReferenceSample, Sample, SensorSample,
    Slot,
};

/// One loop topic: its sample type, tied to its [`TopicId`] (name, writers). Code that
/// handles every topic (echo, record, the MCAP writer, Foxglove, the bridge) is a
/// [`Visitor`], so a new topic is one line of [`topics!`] and the compiler finds every
/// consumer.
pub trait Topic: 'static {
    /// The sample on the wire.
    type Sample: Sample;
    /// Which topic this is.
    const ID: TopicId;
}

/// Who may publish a topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Writers {
    /// Exactly one process of this kind (`plant`, `supervisor`, `reference`); a second
    /// one is refused.
    Sole(&'static str),
    /// Any number (every controller instance of a slot; the plant and the supervisor
    /// both report events).
    Many,
}

/// Does something for one topic, knowing its sample type.
pub trait Visitor {
    /// What a visit gives.
    type Output;
    /// Visits topic `T`.
    fn visit<T: Topic>(&mut self) -> Self::Output;
}

/// Declares the loop's topics: one zero-sized type per topic, implementing [`Topic`],
/// and the variant of [`TopicId`] that names it at run time.
macro_rules! topics {
    ($($(#[$doc:meta])* $ty:ident = $name:literal, $sample:ty, $writers:expr;)*) => {
        $(
            $(#[$doc])*
            #[derive(Debug, Clone, Copy, Default)]
            pub struct $ty;

            impl Topic for $ty {
                type Sample = $sample;
                const ID: TopicId = TopicId::$ty;
            }
        )*

        /// A loop topic named at run time (a command-line argument, a loop over all).
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum TopicId {
            $($(#[$doc])* $ty,)*
        }

        impl TopicId {
            /// Every loop topic, in data-flow order.
            pub const ALL: &'static [TopicId] = &[$(TopicId::$ty),*];

            /// The topic's name below `lashless/<namespace>/`.
            pub fn name(self) -> &'static str {
                match self {
                    $(TopicId::$ty => $name,)*
                }
            }

            /// Who may publish it.
            pub fn writers(self) -> Writers {
                match self {
                    $(TopicId::$ty => $writers,)*
                }
            }

            /// Runs `visitor` for this topic with its sample type.
            pub fn accept<V: Visitor>(self, visitor: &mut V) -> V::Output {
                match self {
                    $(TopicId::$ty => visitor.visit::<$ty>(),)*
                }
            }
        }
    };
}

topics! {
    /// Plant or driver → supervisor, reference-proc, monitors: encoder angles (and
    /// truth) at tick k.
    Sensor = "sensor", SensorSample, Writers::Sole("plant");
    /// Reference-proc → supervisor, monitors: θr at tick k.
    Reference = "reference", ReferenceSample, Writers::Sole("reference");
    /// Supervisor → every controller instance, monitors: the per-tick controller input.
    Cycle = "cycle", CycleSample, Writers::Sole("supervisor");
    /// Every contact-slot controller instance → supervisor, monitors.
    ControlContact = "control/contact", ControlSample, Writers::Many;
    /// Every backlash-slot controller instance → supervisor, monitors.
    ControlBacklash = "control/backlash", ControlSample, Writers::Many;
    /// Supervisor → plant or driver, monitors: the motor torque for tick k.
    Actuator = "actuator", ActuatorSample, Writers::Sole("supervisor");
    /// Supervisor and plant → monitors, the recorder: noteworthy happenings.
    Events = "events", EventSample, Writers::Many;
}

impl TopicId {
    /// The controller outputs of `slot`.
    pub fn control(slot: Slot) -> TopicId {
        match slot {
            Slot::Contact => TopicId::ControlContact,
            Slot::Backlash => TopicId::ControlBacklash,
        }
    }

    /// A topic by its name (`sensor`, `control/contact`).
    pub fn parse(name: &str) -> Option<TopicId> {
        TopicId::ALL.iter().copied().find(|t| t.name() == name)
    }

    /// The names of every topic, for messages: `sensor, reference, …`.
    pub fn names() -> String {
        TopicId::ALL.iter().map(|t| t.name()).collect::<Vec<_>>().join(", ")
    }
}

#[cfg(feature = "clap")]
impl clap::ValueEnum for TopicId {
    fn value_variants<'a>() -> &'a [Self] {
        TopicId::ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.name()))
    }
}

/// Runs `visitor` for every topic, in data-flow order.
pub fn visit_all<V: Visitor>(visitor: &mut V) -> Vec<V::Output> {
    TopicId::ALL.iter().map(|t| t.accept(visitor)).collect()
}

/// One wire type's layout and where it travels.
#[derive(Debug, Clone)]
pub struct WireTable {
    /// The versioned type name.
    pub name: &'static str,
    /// Size in bytes.
    pub size: usize,
    /// The topics (or the command channel) that carry it.
    pub on: Vec<&'static str>,
    /// Its fields, padding included.
    pub fields: Vec<crate::wire::fields::FieldLayout>,
}

/// Every wire type: the samples of the topics (each once, with every topic that carries
/// it), then the command channel's request and reply.
pub fn wire_tables() -> Vec<WireTable> {
    use crate::wire::{CommandReply, CommandRequest, Wire};

    fn table<T: Wire + Fields>(on: Vec<&'static str>) -> WireTable {
        WireTable { name: T::wire_name(), size: std::mem::size_of::<T>(), on, fields: T::layout() }
    }
    struct Tables(Vec<WireTable>);
    impl Visitor for Tables {
        type Output = ();
        fn visit<T: Topic>(&mut self) {
            match self.0.iter_mut().find(|t| t.name == T::Sample::wire_name()) {
                Some(t) => t.on.push(T::ID.name()),
                None => self.0.push(table::<T::Sample>(vec![T::ID.name()])),
            }
        }
    }
    let mut tables = Tables(Vec::new());
    visit_all(&mut tables);
    tables.0.push(table::<CommandRequest>(vec!["command (request)"]));
    tables.0.push(table::<CommandReply>(vec!["command (response)"]));
    tables.0
}

/// Every wire type's byte layout as Markdown (offset, field, type, unit, meaning): the
/// page `docs/wire-layout.md`, which `lashctl wire-layout` prints and a test holds to
/// this output.
pub fn layout_markdown() -> String {
    let mut out: Vec<String> = [
        "# Wire layout",
        "",
        "Generated by `lashctl wire-layout` from the wire types' field tables",
        "(`shared/src/wire/mod.rs`, `#[derive(Fields)]`); a test holds this page to that",
        "output and the Python mirrors (`monitors/python/lashless_wire.py`) to the same",
        "tables, field by field. Every sample is `#[repr(C)]`, native byte order",
        "(little-endian on x86-64 and ARM64), no implicit padding. `u8[N]` text fields are",
        "UTF-8, zero padded; `reserved` fields are padding. The same bytes travel over",
        "iceoryx2 shared memory and over zenoh (`lashctl bridge`: encoding",
        "`application/octet-stream;<type name>`).",
    ]
    .map(String::from)
    .to_vec();
    for t in wire_tables() {
        let on: Vec<String> = t.on.iter().map(|n| format!("`{n}`")).collect();
        out.extend([
            String::new(),
            format!("## {} ({} bytes)", t.name, t.size),
            String::new(),
            format!("On {}.", on.join(", ")),
            String::new(),
            "| offset | field | type | unit | meaning |".into(),
            "|---:|---|---|---|---|".into(),
        ]);
        for f in t.fields {
            let doc = f.doc.replace('|', "\\|");
            out.push(format!("| {} | `{}` | {} | {} | {doc} |", f.offset, f.name, f.ty, f.unit));
        }
    }
    out.join("\n") + "\n"
}

impl TopicId {
    /// The versioned type name of the topic's sample.
    pub fn sample_name(self) -> &'static str {
        struct Name;
        impl Visitor for Name {
            type Output = &'static str;
            fn visit<T: Topic>(&mut self) -> &'static str {
                <T::Sample as crate::wire::Wire>::wire_name()
            }
        }
        self.accept(&mut Name)
    }
}

/// The full service name of `topic` in `namespace`: `lashless/<namespace>/<topic>`.
pub fn service_name(namespace: &str, topic: &str) -> String {
    format!("lashless/{namespace}/{topic}")
}

/// The longest namespace, bytes. iceoryx2 0.10 wakes listeners through Unix datagram
/// sockets named `<root>/<prefix><listener id>.event`: root `/tmp/iceoryx2/` (14 bytes),
/// prefix `lashless_<ns>_` (10 + ns), a listener id printed in decimal (a u128: up to 39
/// digits) and `.event` (6), and a socket path must fit `sun_path`, 108 bytes with its
/// NUL: 14 + 10 + ns + 39 + 6 ≤ 107 leaves 38. (Longer ones worked or failed by the luck
/// of the id's digits: 48 bytes failed on `control/backlash` with ResourceCreationFailed.)
pub const MAX_NAMESPACE_LEN: usize = 38;

/// Checks a namespace: 1–[`MAX_NAMESPACE_LEN`] characters of `[A-Za-z0-9_-]`, so it is
/// safe in service names, in file-name prefixes and in iceoryx2's socket paths.
pub fn validate_namespace(ns: &str) -> Result<(), String> {
    let ok = !ns.is_empty()
        && ns.len() <= MAX_NAMESPACE_LEN
        && ns.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if ok {
        Ok(())
    } else {
        Err(format!(
            "namespace {:?} is invalid: use 1-{MAX_NAMESPACE_LEN} characters from A-Z, a-z, 0-9, '-' and '_'",
            crate::files::clipped(ns)
        ))
    }
}
