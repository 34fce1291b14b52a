//! Wire types: the fixed-size samples that travel over iceoryx2 shared memory.
//!
//! These structs are protocol. Field order and sizes are part of the contract (a Python
//! or C peer mirrors them field by field), so every type is `#[repr(C)]`, holds only
//! `u64`/`f64`/`u32`/`u8`/fixed arrays with explicit padding, carries the `tick` it
//! belongs to, and has a versioned `#[type_name]`. Bump the version on every layout
//! change: a stale peer then fails with `IncompatibleTypes` instead of reading garbage.
//! The size asserts at the bottom guard against accidental changes.
//!
//! Every type is also [`Pod`] (checked at compile time: no implicit padding, every bit
//! pattern valid), so [`Wire`] can hand its bytes to another transport (the zenoh bridge)
//! and read them back from an untrusted peer without `unsafe`: little-endian, the layout
//! as declared, `size_of` bytes.

use bytemuck::{Pod, Zeroable};
use iceoryx2::prelude::ZeroCopySend;

/// Length of the fixed instance-name field in bytes (UTF-8, zero padded).
pub const NAME_LEN: usize = 32;
/// Floats a controller may publish as its internal state, for bumpless handover.
pub const STATE_LEN: usize = 8;
/// Length of the free-text field of an event, bytes.
pub const DETAIL_LEN: usize = 96;

/// Set on the last sample of a run: the producer finished cleanly and stops publishing.
/// Consumers that see it drain their inputs and exit with success.
pub const FLAG_END_OF_RUN: u32 = 1 << 0;
/// Actuator: the torque came from the built-in safe fallback, not from a controller.
pub const FLAG_FALLBACK: u32 = 1 << 1;
/// Actuator: the requested torque exceeded the limit and was clipped.
pub const FLAG_SATURATED: u32 = 1 << 2;
/// Sensor: the truth fields are filled (simulation). A hardware driver leaves it clear.
pub const FLAG_TRUTH: u32 = 1 << 3;
/// Cycle: the adaptive landing is creeping onto the flank (its last, low-torque part),
/// the stretch in which the contact controller follows the applied torque so that it
/// takes over without a step.
pub const FLAG_CREEP: u32 = 1 << 4;
/// Trace: the command of this tick missed its deadline and the plant applied its
/// watchdog's torque instead (module `watchdog`).
pub const FLAG_MISSED: u32 = 1 << 5;
/// Sensor: an injected deadline-miss burst (`plant-proc --misses`) deems the loop stalled
/// at this tick; the plant does not wait for its command and the supervisor does not read
/// it, as a stalled supervisor never does (monitors and recorders do).
pub const FLAG_STALLED: u32 = 1 << 6;

/// Encodes `name` into a fixed, zero-padded byte field, truncated at [`NAME_LEN`] bytes
/// on a character boundary.
pub fn encode_name<const N: usize>(name: &str) -> [u8; N] {
    let mut out = [0u8; N];
    let mut end = name.len().min(N);
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    out[..end].copy_from_slice(&name.as_bytes()[..end]);
    out
}

/// Decodes a zero-padded name field; invalid UTF-8 from a peer becomes `"?"`.
pub fn decode_name(field: &[u8]) -> &str {
    let end = field.iter().position(|&b| b == 0).unwrap_or(field.len());
    std::str::from_utf8(&field[..end]).unwrap_or("?")
}

/// `sensor`: what the plant (or a hardware driver) measured at t_k = k·Ts.
///
/// Controllers may read only `tick`, `t`, `theta_m`, `theta_l` (what an encoder pair
/// gives). The `truth_*` fields are simulation truth for monitors and metrics; they are
/// valid only when [`FLAG_TRUTH`] is set and no control law reads them.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
#[type_name("lashless.SensorSample.v1")]
pub struct SensorSample {
    /// Control tick k.
    pub tick: u64,
    /// Time t_k = k·Ts, s.
    pub t: f64,
    /// Motor-side encoder angle θm, rad.
    pub theta_m: f64,
    /// Load-side encoder angle θl, rad.
    pub theta_l: f64,
    /// Truth: motor speed ωm, rad/s.
    pub truth_omega_m: f64,
    /// Truth: load speed ωl, rad/s.
    pub truth_omega_l: f64,
    /// Truth: transmitted shaft torque Ts of eq. (2), N·m.
    pub truth_shaft_torque: f64,
    /// Torque the plant applied over [t_{k−1}, t_k), N·m (what actually reached it).
    pub applied_torque: f64,
    /// Deadline misses counted by the plant so far (realtime clock).
    pub deadline_misses: u64,
    /// Truth: contact side, −1 negative contact, 0 in the gap, +1 positive contact.
    pub truth_contact: i32,
    /// `FLAG_*` bits.
    pub flags: u32,
}

/// `reference`: the reference signal θr at tick k, with its derivatives.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
#[type_name("lashless.ReferenceSample.v1")]
pub struct ReferenceSample {
    /// Control tick k.
    pub tick: u64,
    /// Time t_k, s.
    pub t: f64,
    /// θr, rad.
    pub theta: f64,
    /// θ̇r, rad/s (0 where the signal has no derivative).
    pub d_theta: f64,
    /// θ̈r, rad/s².
    pub dd_theta: f64,
    /// `FLAG_*` bits.
    pub flags: u32,
    /// Padding, always zero.
    pub reserved: u32,
}

/// Operating mode as the supervisor estimates it (§3.4). Codes are wire values.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ModeCode {
    /// Teeth in contact: the contact controller drives the motor (§3.2).
    #[default]
    Contact = 0,
    /// Backlash mode, acceleration period, eq. (9).
    Accelerate = 1,
    /// Backlash mode, deceleration period, eq. (13).
    Decelerate = 2,
}

impl ModeCode {
    /// Decodes a wire value; unknown values from a peer map to `None`.
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            0 => Some(Self::Contact),
            1 => Some(Self::Accelerate),
            2 => Some(Self::Decelerate),
            _ => None,
        }
    }

    /// The mode's name, as events, echo, plots and the dashboard spell it.
    pub fn name(self) -> &'static str {
        match self {
            ModeCode::Contact => "contact",
            ModeCode::Accelerate => "accelerate",
            ModeCode::Decelerate => "decelerate",
        }
    }
}

/// `cycle`: everything a controller needs for tick k, from the supervisor.
///
/// Built from encoder angles and the reference only (no simulation truth).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
#[type_name("lashless.CycleSample.v3")]
pub struct CycleSample {
    /// Control tick k.
    pub tick: u64,
    /// Time t_k, s.
    pub t: f64,
    /// θr(k), rad.
    pub theta_r: f64,
    /// Δθr = θr(k) − θr(k−1), rad (eq. 15).
    pub delta_theta_r: f64,
    /// θ̇r(k), rad/s (0 where the signal has no derivative).
    pub d_theta_r: f64,
    /// θ̈r(k), rad/s².
    pub dd_theta_r: f64,
    /// Encoder θm(k), rad.
    pub theta_m: f64,
    /// Encoder θl(k), rad.
    pub theta_l: f64,
    /// Estimated motor speed ω̂m, rad/s.
    pub omega_m_hat: f64,
    /// Estimated load speed ω̂l, rad/s.
    pub omega_l_hat: f64,
    /// Tracking error e = θr − θl, rad.
    pub error: f64,
    /// θd = θm − θl, rad.
    pub theta_d: f64,
    /// Nominal half gap a the controllers assume, rad.
    pub a_nominal: f64,
    /// â: the online estimate of the half gap, rad (module `gap`).
    pub a_estimate: f64,
    /// σ of â, rad.
    pub a_sigma: f64,
    /// θd at the (negative, positive) flank as estimated, rad; their mean is the
    /// encoder offset δ̂0.
    pub flank: [f64; 2],
    /// σ of each flank position, rad (negative, positive).
    pub flank_sigma: [f64; 2],
    /// θm at the tick the current backlash episode began, rad (eq. 10).
    pub entry_theta_m: f64,
    /// θ′m, θm one sample before that tick, rad (eq. 10).
    pub entry_theta_m_prev: f64,
    /// s, the gap to cross measured at entry, rad (eq. 24).
    pub entry_gap: f64,
    /// Torque applied at tick k−1, N·m (for anti-windup and bumpless handover).
    pub applied_prev: f64,
    /// Per slot (contact, backlash): the active instance's output u at tick k−1.
    pub handover_u: [f64; 2],
    /// Per slot: the active instance's state snapshot after tick k−1. A hot standby of
    /// the same law loads it before computing tick k, so it produces exactly what the
    /// active produces and a swap is bumpless.
    pub handover_state: [[f64; STATE_LEN]; 2],
    /// Per slot: the name of the instance whose output was applied at tick k−1 (empty
    /// before the first output; `fallback` while the supervisor's built-in law is in
    /// charge, so standbys of its law follow it too).
    pub active: [[u8; NAME_LEN]; 2],
    /// [`ModeCode`] as `u8`.
    pub mode: u8,
    /// Direction of the movement through the gap: +1 positive, −1 negative, 0 in contact.
    pub direction: i8,
    /// Per slot: the active instance's law code (0 = none yet).
    pub active_law: [u8; 2],
    /// `FLAG_*` bits.
    pub flags: u32,
}

/// Which controller slot a sample belongs to.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slot {
    /// The contact-mode controller (§3.2).
    Contact = 0,
    /// The backlash-mode compensator (§3.3).
    Backlash = 1,
}

impl Slot {
    /// Both slots, in wire order.
    pub const ALL: [Slot; 2] = [Slot::Contact, Slot::Backlash];

    /// The name used on the command line and in topic names.
    pub fn name(self) -> &'static str {
        match self {
            Slot::Contact => "contact",
            Slot::Backlash => "backlash",
        }
    }

    /// Parses a command-line slot name.
    pub fn parse(s: &str) -> Option<Slot> {
        match s {
            "contact" => Some(Slot::Contact),
            "backlash" => Some(Slot::Backlash),
            _ => None,
        }
    }
}

/// `control/<slot>`: one controller instance's output for tick k.
///
/// The supervisor composes the motor torque as `u + contact_gain · u_contact`, where
/// `u_contact` is the active contact instance's `u` of the same tick. That is how the
/// backlash compensator's eq. (11) term U2 = k2·Ul uses the contact controller's real
/// output without a serial hop between the two controller processes.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
#[type_name("lashless.ControlSample.v1")]
pub struct ControlSample {
    /// Control tick k this output answers.
    pub tick: u64,
    /// Torque contribution u, N·m.
    pub u: f64,
    /// Factor on the contact slot's output added by the supervisor (k2 of eq. 11).
    pub contact_gain: f64,
    /// Internal state snapshot for bumpless handover (law-specific).
    pub state: [f64; STATE_LEN],
    /// Instance name, zero padded.
    pub instance: [u8; NAME_LEN],
    /// [`Slot`] as `u8`.
    pub slot: u8,
    /// Law code (see `control::LawKind`).
    pub law: u8,
    /// Padding, always zero.
    pub reserved: [u8; 2],
    /// `FLAG_*` bits.
    pub flags: u32,
}

/// `actuator`: the torque the supervisor commands for [t_k, t_{k+1}).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
#[type_name("lashless.ActuatorSample.v2")]
pub struct ActuatorSample {
    /// Control tick k.
    pub tick: u64,
    /// Motor torque Tm, N·m, finite and within the limit.
    pub torque: f64,
    /// Active contact instance name.
    pub contact_instance: [u8; NAME_LEN],
    /// Active backlash instance name.
    pub backlash_instance: [u8; NAME_LEN],
    /// [`ModeCode`] in force for this tick (after eq. 25).
    pub mode: u8,
    /// Direction through the gap, as in [`CycleSample::direction`].
    pub direction: i8,
    /// Padding, always zero.
    pub reserved: [u8; 2],
    /// `FLAG_*` bits (fallback, saturated, end of run).
    pub flags: u32,
    /// How many entries of `horizon` are planned (0: none; the plant's watchdog rules).
    pub horizon_len: u32,
    /// Padding, always zero.
    pub reserved2: u32,
    /// The torques planned for ticks k+1, k+2, … should their commands miss the deadline,
    /// N·m: a traversal continued open loop through a stall (module `watchdog`).
    pub horizon: [f64; HORIZON],
}

impl Default for ActuatorSample {
    fn default() -> Self {
        Self {
            tick: 0,
            torque: 0.0,
            contact_instance: [0; NAME_LEN],
            backlash_instance: [0; NAME_LEN],
            mode: 0,
            direction: 0,
            reserved: [0; 2],
            flags: 0,
            horizon_len: 0,
            reserved2: 0,
            horizon: [0.0; HORIZON],
        }
    }
}

impl ActuatorSample {
    /// The planned torques, `horizon[..horizon_len]` (a bad length reads as none).
    pub fn plan(&self) -> &[f64] {
        self.horizon.get(..self.horizon_len as usize).unwrap_or(&[])
    }
}

/// Ticks of torque an [`ActuatorSample`] can plan ahead: 64 ms at 1 kHz, a whole
/// traversal of the nominal gap.
pub const HORIZON: usize = 64;

/// Kinds of [`EventSample`].
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    /// The supervisor changed mode (detail: from → to).
    ModeChange = 1,
    /// A controller output was non-finite or missing; the fallback was used.
    RejectedValue = 2,
    /// A command missed its tick (realtime clock).
    DeadlineMiss = 3,
    /// Torque was clipped at the limit.
    Saturated = 4,
    /// A peer process left (detail names it).
    PeerLost = 5,
    /// The controller in a slot was swapped.
    Swap = 6,
    /// The supervisor failed over to a standby or the fallback.
    Failover = 7,
    /// The plant's watchdog zeroed the torque, or commands resumed.
    Watchdog = 8,
    /// A restarted peer was taken into the running loop (detail names it).
    Rejoined = 9,
    /// The gap estimate settled, moved by more than 1 %, or fell back to the nominal
    /// (value: â, rad).
    GapEstimate = 10,
    /// A traversal of the gap ended with a landing (value: its duration, s; detail: the
    /// direction and the relative speed at the landing).
    Traversal = 11,
}

impl EventKind {
    /// Short lowercase name used in `events.csv` and logs.
    pub fn name(self) -> &'static str {
        match self {
            EventKind::ModeChange => "mode",
            EventKind::RejectedValue => "rejected",
            EventKind::DeadlineMiss => "deadline_miss",
            EventKind::Saturated => "saturated",
            EventKind::PeerLost => "peer_lost",
            EventKind::Swap => "swap",
            EventKind::Failover => "failover",
            EventKind::Watchdog => "watchdog",
            EventKind::Rejoined => "rejoined",
            EventKind::GapEstimate => "gap_estimate",
            EventKind::Traversal => "traversal",
        }
    }

    /// Decodes a wire value.
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            1 => EventKind::ModeChange,
            2 => EventKind::RejectedValue,
            3 => EventKind::DeadlineMiss,
            4 => EventKind::Saturated,
            5 => EventKind::PeerLost,
            6 => EventKind::Swap,
            7 => EventKind::Failover,
            8 => EventKind::Watchdog,
            9 => EventKind::Rejoined,
            10 => EventKind::GapEstimate,
            11 => EventKind::Traversal,
            _ => return None,
        })
    }
}

/// `events`: something noteworthy happened at a tick.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
#[type_name("lashless.EventSample.v1")]
pub struct EventSample {
    /// Tick at which it happened.
    pub tick: u64,
    /// A number that goes with the event (e.g. the rejected value), or NaN.
    pub value: f64,
    /// [`EventKind`] as `u32`.
    pub kind: u32,
    /// Padding, always zero.
    pub reserved: u32,
    /// Human-readable detail, UTF-8, zero padded.
    pub detail: [u8; DETAIL_LEN],
}

impl EventSample {
    /// Builds an event; `detail` is truncated to [`DETAIL_LEN`] bytes.
    pub fn new(tick: u64, kind: EventKind, value: f64, detail: &str) -> Self {
        Self { tick, value, kind: kind as u32, reserved: 0, detail: encode_name(detail) }
    }
}

/// A wire type as bytes: what crosses a transport other than shared memory.
pub trait Wire: ZeroCopySend + Pod + std::fmt::Debug {
    /// The versioned type name, the same as iceoryx2's (`lashless.SensorSample.v1`).
    fn wire_name() -> &'static str {
        // SAFETY: reading the name has no precondition; the trait's unsafety is the
        // implementor's promise about the layout, which the derive and `Pod` keep.
        unsafe { <Self as ZeroCopySend>::type_name() }
    }

    /// The sample's bytes, `size_of::<Self>()` of them, in declaration order.
    fn as_bytes(&self) -> &[u8] {
        bytemuck::bytes_of(self)
    }

    /// A sample from a peer's bytes; `None` when their length is not the type's.
    fn from_bytes(bytes: &[u8]) -> Option<Self> {
        bytemuck::try_pod_read_unaligned(bytes).ok()
    }
}

impl Wire for SensorSample {}
impl Wire for ReferenceSample {}
impl Wire for CycleSample {}
impl Wire for ControlSample {}
impl Wire for ActuatorSample {}
impl Wire for EventSample {}
impl Wire for CommandRequest {}
impl Wire for CommandReply {}

const _: () = assert!(std::mem::size_of::<SensorSample>() == 80);
const _: () = assert!(std::mem::size_of::<ReferenceSample>() == 48);
const _: () = assert!(std::mem::size_of::<CycleSample>() == 400);
const _: () = assert!(std::mem::size_of::<ControlSample>() == 128);
const _: () = assert!(std::mem::size_of::<ActuatorSample>() == 96 + 8 * HORIZON);
const _: () = assert!(std::mem::size_of::<EventSample>() == 120);
const _: () = assert!(std::mem::align_of::<CycleSample>() == 8);

/// On the command line under the name it has everywhere else (`--slot`, `--law`).
#[cfg(feature = "clap")]
impl clap::ValueEnum for Slot {
    fn value_variants<'a>() -> &'a [Self] {
        &Slot::ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.name()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_truncate_on_a_char_boundary() {
        let f: [u8; NAME_LEN] = encode_name("contact-a");
        assert_eq!(decode_name(&f), "contact-a");
        let long = "é".repeat(40);
        let f: [u8; NAME_LEN] = encode_name(&long);
        assert_eq!(decode_name(&f).chars().count(), 16);
    }

    #[test]
    fn a_sample_is_its_declared_bytes_and_a_wrong_length_is_refused() {
        let s = SensorSample {
            tick: 7,
            t: 0.007,
            theta_l: -1.5,
            flags: FLAG_TRUTH,
            ..SensorSample::default()
        };
        let b = s.as_bytes();
        assert_eq!(b.len(), 80);
        assert_eq!(b[..8], 7u64.to_ne_bytes(), "tick first, in declaration order");
        assert_eq!(b[24..32], (-1.5f64).to_ne_bytes(), "theta_l at offset 24");
        assert_eq!(SensorSample::from_bytes(b), Some(s));
        assert_eq!(SensorSample::from_bytes(&b[..79]), None);
        assert_eq!(SensorSample::from_bytes(&[b, &[0]].concat()), None);
        assert_eq!(SensorSample::wire_name(), "lashless.SensorSample.v1");
        assert_eq!(CommandReply::wire_name(), "lashless.CommandReply.v2");
    }

    /// The offset and size of each named field of a wire type, from the compiler.
    macro_rules! layout {
        ($t:ty; $($f:ident),+ $(,)?) => {{
            fn size<T, F>(_: fn(&T) -> &F) -> usize {
                std::mem::size_of::<F>()
            }
            (
                <$t as Wire>::wire_name(),
                std::mem::size_of::<$t>(),
                vec![$((stringify!($f), std::mem::offset_of!($t, $f), size(|s: &$t| &s.$f))),+],
            )
        }};
    }

    /// The size of a `docs/wire-layout.md` type: `f64`, `u8[32]`, `f64[2][8]`.
    fn doc_size(ty: &str) -> usize {
        let (scalar, dims) = ty.split_once('[').map_or((ty, ""), |(s, d)| (s, d));
        let base = match scalar {
            "u8" | "i8" => 1,
            "u32" | "i32" => 4,
            "u64" | "f64" => 8,
            other => panic!("unknown type {other}"),
        };
        dims.split(['[', ']'])
            .filter(|d| !d.is_empty())
            .map(|d| d.parse::<usize>().unwrap())
            .product::<usize>()
            * base
    }

    #[test]
    fn the_published_wire_layout_is_the_compilers() {
        // docs/wire-layout.md is generated from the Python mirrors; this holds it (and so
        // them) to the Rust types, field by field: name, offset, size.
        let doc = include_str!("../../docs/wire-layout.md");
        // (type name, bytes, [(field, offset, size)]) per section.
        type Section = (String, usize, Vec<(String, usize, usize)>);
        let mut documented: Vec<Section> = Vec::new();
        for line in doc.lines() {
            if let Some(head) = line.strip_prefix("## ") {
                let (name, rest) = head.split_once(" (").unwrap();
                let bytes = rest.trim_end_matches(" bytes)").parse().unwrap();
                documented.push((name.to_string(), bytes, Vec::new()));
            } else if let Some(row) = line.strip_prefix("| ").filter(|r| r.contains('`')) {
                let cells: Vec<&str> = row.split(" | ").map(str::trim).collect();
                let field = cells[1].trim_matches('`').to_string();
                let ty = cells[2].trim_end_matches(" |");
                documented.last_mut().unwrap().2.push((
                    field,
                    cells[0].parse().unwrap(),
                    doc_size(ty),
                ));
            }
        }
        let actual = [
            layout!(SensorSample; tick, t, theta_m, theta_l, truth_omega_m, truth_omega_l,
                truth_shaft_torque, applied_torque, deadline_misses, truth_contact, flags),
            layout!(ReferenceSample; tick, t, theta, d_theta, dd_theta, flags, reserved),
            layout!(CycleSample; tick, t, theta_r, delta_theta_r, d_theta_r, dd_theta_r, theta_m,
                theta_l, omega_m_hat, omega_l_hat, error, theta_d, a_nominal, a_estimate, a_sigma,
                flank, flank_sigma, entry_theta_m, entry_theta_m_prev, entry_gap, applied_prev,
                handover_u, handover_state, active, mode, direction, active_law, flags),
            layout!(ControlSample; tick, u, contact_gain, state, instance, slot, law, reserved,
                flags),
            layout!(ActuatorSample; tick, torque, contact_instance, backlash_instance, mode,
                direction, reserved, flags, horizon_len, reserved2, horizon),
            layout!(EventSample; tick, value, kind, reserved, detail),
            layout!(CommandRequest; kind, slot, target),
            layout!(CommandReply; tick, du, uptime_s, rate_hz, deadline_misses, failovers, swaps,
                a_estimate, a_sigma, a_nominal, accepted, slot, from, to, reason, active,
                instances, instance_flags, instance_law),
        ];
        assert_eq!(documented.len(), actual.len(), "one section per wire type");
        for ((doc_name, doc_bytes, doc_fields), (name, bytes, fields)) in
            documented.iter().zip(&actual)
        {
            assert_eq!((doc_name.as_str(), *doc_bytes), (*name, *bytes));
            let fields: Vec<(String, usize, usize)> =
                fields.iter().map(|(f, o, s)| ((*f).to_string(), *o, *s)).collect();
            assert_eq!(doc_fields, &fields, "{name}: (field, offset, size)");
            // Every byte is some field's: no implicit padding (Pod says so too).
            assert_eq!(fields.iter().map(|f| f.2).sum::<usize>(), *bytes, "{name}");
        }
    }

    #[test]
    fn unknown_wire_codes_decode_to_none() {
        assert_eq!(ModeCode::from_u8(7), None);
        assert_eq!(EventKind::from_u32(0), None);
        assert_eq!(Slot::parse("gap"), None);
    }
}

/// Command kinds of [`CommandRequest`].
pub const COMMAND_SWAP: u32 = 1;
/// Ask for the loop's status.
pub const COMMAND_STATUS: u32 = 2;
/// Instances listed in a [`CommandReply`].
pub const REPLY_INSTANCES: usize = 16;
/// [`CommandReply::instance_flags`]: the instance serves the backlash slot (else contact).
pub const INSTANCE_BACKLASH: u8 = 1 << 0;
/// The instance is warm.
pub const INSTANCE_WARM: u8 = 1 << 1;
/// The instance is active.
pub const INSTANCE_ACTIVE: u8 = 1 << 2;

/// `command` (request): an operator request to the supervisor.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
#[type_name("lashless.CommandRequest.v1")]
pub struct CommandRequest {
    /// `COMMAND_SWAP` or `COMMAND_STATUS`.
    pub kind: u32,
    /// [`Slot`] as `u32` (swap).
    pub slot: u32,
    /// Target instance name (swap).
    pub target: [u8; NAME_LEN],
}

/// `command` (response): the supervisor's answer.
///
/// v2 added the gap estimate (`a_estimate`, `a_sigma`, `a_nominal`) after `swaps`, with
/// the other 8-byte fields, so the layout has no implicit padding.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
#[type_name("lashless.CommandReply.v2")]
pub struct CommandReply {
    /// Swap: the first tick under the new instance; status: the last completed tick.
    pub tick: u64,
    /// Swap: the torque step between the two outputs, N·m.
    pub du: f64,
    /// Seconds since the supervisor started.
    pub uptime_s: f64,
    /// Measured tick rate over the last second, Hz.
    pub rate_hz: f64,
    /// Deadline misses the plant reported.
    pub deadline_misses: u64,
    /// Failovers so far.
    pub failovers: u64,
    /// Swaps so far.
    pub swaps: u64,
    /// â: the supervisor's online estimate of the half gap at `tick`, rad (module `gap`).
    pub a_estimate: f64,
    /// σ of â, rad.
    pub a_sigma: f64,
    /// The nominal half gap a the controllers assume (`model.backlash_rad`), rad.
    pub a_nominal: f64,
    /// 1 if the swap was done (or the status is valid), 0 if refused.
    pub accepted: u32,
    /// The slot (swap).
    pub slot: u32,
    /// Swap: from.
    pub from: [u8; NAME_LEN],
    /// Swap: to.
    pub to: [u8; NAME_LEN],
    /// Refusal reason, or empty.
    pub reason: [u8; DETAIL_LEN],
    /// Active instance per slot.
    pub active: [[u8; NAME_LEN]; 2],
    /// Known instances.
    pub instances: [[u8; NAME_LEN]; REPLY_INSTANCES],
    /// `INSTANCE_*` bits per listed instance.
    pub instance_flags: [u8; REPLY_INSTANCES],
    /// Law code per listed instance.
    pub instance_law: [u8; REPLY_INSTANCES],
}

impl Default for CommandReply {
    fn default() -> Self {
        Self {
            tick: 0,
            du: 0.0,
            uptime_s: 0.0,
            rate_hz: 0.0,
            deadline_misses: 0,
            failovers: 0,
            swaps: 0,
            a_estimate: f64::NAN,
            a_sigma: f64::NAN,
            a_nominal: f64::NAN,
            accepted: 0,
            slot: 0,
            from: [0; NAME_LEN],
            to: [0; NAME_LEN],
            reason: [0; DETAIL_LEN],
            active: [[0; NAME_LEN]; 2],
            instances: [[0; NAME_LEN]; REPLY_INSTANCES],
            instance_flags: [0; REPLY_INSTANCES],
            instance_law: [0; REPLY_INSTANCES],
        }
    }
}

const _: () = assert!(std::mem::size_of::<CommandRequest>() == 40);
const _: () = assert!(std::mem::size_of::<CommandReply>() == 856);
const _: () = assert!(std::mem::align_of::<CommandReply>() == 8);
