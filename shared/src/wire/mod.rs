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

pub mod fields;

pub use fields::Fields;
use fields::WireCode;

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
/// Cycle: the drive reports late, and the angles and speeds of this cycle are the
/// supervisor's prediction to the sampling instant of this tick (`control::observe`):
/// the speeds are instantaneous, with no half-period lag to correct.
pub const FLAG_PREDICTED: u32 = 1 << 7;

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

/// [`encode_name`] of formatted text, without allocating (what the real-time path's
/// events use): truncated at a character boundary the same way.
pub fn format_name<const N: usize>(args: std::fmt::Arguments<'_>) -> [u8; N] {
    struct Field<'b> {
        buf: &'b mut [u8],
        len: usize,
    }
    impl std::fmt::Write for Field<'_> {
        fn write_str(&mut self, s: &str) -> std::fmt::Result {
            let mut end = s.len().min(self.buf.len() - self.len);
            while !s.is_char_boundary(end) {
                end -= 1;
            }
            self.buf[self.len..self.len + end].copy_from_slice(&s.as_bytes()[..end]);
            self.len += end;
            Ok(())
        }
    }
    let mut out = [0u8; N];
    let _ = std::fmt::write(&mut Field { buf: &mut out, len: 0 }, args);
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
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable, Fields)]
#[repr(C)]
#[type_name("lashless.SensorSample.v2")]
pub struct SensorSample {
    /// Control tick k.
    pub tick: u64,
    /// Time t_k = k·Ts, s.
    #[field(unit = "s")]
    pub t: f64,
    /// Motor-side encoder angle θm, rad.
    #[field(unit = "rad")]
    pub theta_m: f64,
    /// Load-side encoder angle θl, rad.
    #[field(unit = "rad")]
    pub theta_l: f64,
    /// Truth: motor angle θm at t_k, before the encoder's delay, resolution and noise, rad.
    #[field(unit = "rad")]
    pub truth_theta_m: f64,
    /// Truth: load angle θl at t_k, rad.
    #[field(unit = "rad")]
    pub truth_theta_l: f64,
    /// Truth: motor speed ωm, rad/s.
    #[field(unit = "rad/s")]
    pub truth_omega_m: f64,
    /// Truth: load speed ωl, rad/s.
    #[field(unit = "rad/s")]
    pub truth_omega_l: f64,
    /// Truth: transmitted shaft torque Ts of eq. (2), N·m.
    #[field(unit = "N·m")]
    pub truth_shaft_torque: f64,
    /// Torque the plant applied over [t_{k−1}, t_k), N·m (what actually reached it).
    #[field(unit = "N·m")]
    pub applied_torque: f64,
    /// Deadline misses counted by the plant so far (realtime clock).
    pub deadline_misses: u64,
    /// Truth: contact side, −1 negative contact, 0 in the gap, +1 positive contact.
    pub truth_contact: i32,
    /// `FLAG_*` bits.
    #[field(flags)]
    pub flags: u32,
}

/// `reference`: the reference signal θr at tick k, with its derivatives.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable, Fields)]
#[repr(C)]
#[type_name("lashless.ReferenceSample.v1")]
pub struct ReferenceSample {
    /// Control tick k.
    pub tick: u64,
    /// Time t_k, s.
    #[field(unit = "s")]
    pub t: f64,
    /// θr, rad.
    #[field(unit = "rad")]
    pub theta: f64,
    /// θ̇r, rad/s (0 where the signal has no derivative).
    #[field(unit = "rad/s")]
    pub d_theta: f64,
    /// θ̈r, rad/s².
    #[field(unit = "rad/s²")]
    pub dd_theta: f64,
    /// `FLAG_*` bits.
    #[field(flags)]
    pub flags: u32,
    /// Padding, always zero.
    #[field(skip)]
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
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable, Fields)]
#[repr(C)]
#[type_name("lashless.CycleSample.v3")]
pub struct CycleSample {
    /// Control tick k.
    pub tick: u64,
    /// Time t_k, s.
    #[field(unit = "s")]
    pub t: f64,
    /// θr(k), rad.
    #[field(unit = "rad")]
    pub theta_r: f64,
    /// Δθr = θr(k) − θr(k−1), rad (eq. 15).
    #[field(unit = "rad")]
    pub delta_theta_r: f64,
    /// θ̇r(k), rad/s (0 where the signal has no derivative).
    #[field(unit = "rad/s")]
    pub d_theta_r: f64,
    /// θ̈r(k), rad/s².
    #[field(unit = "rad/s²")]
    pub dd_theta_r: f64,
    /// Encoder θm(k), rad.
    #[field(unit = "rad")]
    pub theta_m: f64,
    /// Encoder θl(k), rad.
    #[field(unit = "rad")]
    pub theta_l: f64,
    /// Estimated motor speed ω̂m, rad/s.
    #[field(unit = "rad/s")]
    pub omega_m_hat: f64,
    /// Estimated load speed ω̂l, rad/s.
    #[field(unit = "rad/s")]
    pub omega_l_hat: f64,
    /// Tracking error e = θr − θl, rad.
    #[field(unit = "rad")]
    pub error: f64,
    /// θd = θm − θl, rad.
    #[field(unit = "rad")]
    pub theta_d: f64,
    /// Nominal half gap a the controllers assume, rad.
    #[field(unit = "rad")]
    pub a_nominal: f64,
    /// â: the online estimate of the half gap, rad (module `gap`).
    #[field(unit = "rad")]
    pub a_estimate: f64,
    /// σ of â, rad.
    #[field(unit = "rad")]
    pub a_sigma: f64,
    /// θd at the (negative, positive) flank as estimated, rad; their mean is the
    /// encoder offset δ̂0.
    #[field(unit = "rad", each("negative", "positive"))]
    pub flank: [f64; 2],
    /// σ of each flank position, rad (negative, positive).
    #[field(unit = "rad", each("negative", "positive"))]
    pub flank_sigma: [f64; 2],
    /// θm at the tick the current backlash episode began, rad (eq. 10).
    #[field(unit = "rad")]
    pub entry_theta_m: f64,
    /// θ′m, θm one sample before that tick, rad (eq. 10).
    #[field(unit = "rad")]
    pub entry_theta_m_prev: f64,
    /// s, the gap to cross measured at entry, rad (eq. 24).
    #[field(unit = "rad")]
    pub entry_gap: f64,
    /// Torque applied at tick k−1, N·m (for anti-windup and bumpless handover).
    #[field(unit = "N·m")]
    pub applied_prev: f64,
    /// Per slot (contact, backlash): the active instance's output u at tick k−1.
    #[field(unit = "N·m", each("contact", "backlash"))]
    pub handover_u: [f64; 2],
    /// Per slot: the active instance's state snapshot after tick k−1. A hot standby of
    /// the same law loads it before computing tick k, so it produces exactly what the
    /// active produces and a swap is bumpless.
    #[field(each("contact", "backlash"))]
    pub handover_state: [[f64; STATE_LEN]; 2],
    /// Per slot: the name of the instance whose output was applied at tick k−1 (empty
    /// before the first output; `fallback` while the supervisor's built-in law is in
    /// charge, so standbys of its law follow it too).
    #[field(text, each("contact", "backlash"))]
    pub active: [[u8; NAME_LEN]; 2],
    /// [`ModeCode`] as `u8`.
    #[field(code = ModeCode)]
    pub mode: u8,
    /// Direction of the movement through the gap: +1 positive, −1 negative, 0 in contact.
    pub direction: i8,
    /// Per slot: the active instance's law code (0 = none yet).
    #[field(code = LawCode, each("contact", "backlash"))]
    pub active_law: [u8; 2],
    /// `FLAG_*` bits.
    #[field(flags)]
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
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable, Fields)]
#[repr(C)]
#[type_name("lashless.ControlSample.v1")]
pub struct ControlSample {
    /// Control tick k this output answers.
    pub tick: u64,
    /// Torque contribution u, N·m.
    #[field(unit = "N·m")]
    pub u: f64,
    /// Factor on the contact slot's output added by the supervisor (k2 of eq. 11).
    pub contact_gain: f64,
    /// Internal state snapshot for bumpless handover (law-specific).
    pub state: [f64; STATE_LEN],
    /// Instance name, zero padded.
    #[field(text)]
    pub instance: [u8; NAME_LEN],
    /// [`Slot`] as `u8`.
    #[field(code = Slot)]
    pub slot: u8,
    /// Law code (see `control::LawKind`).
    #[field(code = LawCode)]
    pub law: u8,
    /// Padding, always zero.
    #[field(skip)]
    pub reserved: [u8; 2],
    /// `FLAG_*` bits.
    #[field(flags)]
    pub flags: u32,
}

/// `actuator`: the torque the supervisor commands for [t_k, t_{k+1}).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable, Fields)]
#[repr(C)]
#[type_name("lashless.ActuatorSample.v2")]
pub struct ActuatorSample {
    /// Control tick k.
    pub tick: u64,
    /// Motor torque Tm, N·m, finite and within the limit.
    #[field(unit = "N·m")]
    pub torque: f64,
    /// Active contact instance name.
    #[field(text)]
    pub contact_instance: [u8; NAME_LEN],
    /// Active backlash instance name.
    #[field(text)]
    pub backlash_instance: [u8; NAME_LEN],
    /// [`ModeCode`] in force for this tick (after eq. 25).
    #[field(code = ModeCode)]
    pub mode: u8,
    /// Direction through the gap, as in [`CycleSample::direction`].
    pub direction: i8,
    /// Padding, always zero.
    #[field(skip)]
    pub reserved: [u8; 2],
    /// `FLAG_*` bits (fallback, saturated, end of run).
    #[field(flags)]
    pub flags: u32,
    /// How many entries of `horizon` are planned (0: none; the plant's watchdog rules).
    #[field(skip)]
    pub horizon_len: u32,
    /// Padding, always zero.
    #[field(skip)]
    pub reserved2: u32,
    /// The torques planned for ticks k+1, k+2, … should their commands miss the deadline,
    /// N·m: a traversal continued open loop through a stall (module `watchdog`).
    #[field(unit = "N·m", with = ActuatorSample::plan)]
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
    /// The drive's delay measured from the data differs from the model's (value: the
    /// measured delay, ticks); the supervisor predicts across the measured one.
    SensorDelay = 12,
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
            EventKind::SensorDelay => "sensor_delay",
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
            12 => EventKind::SensorDelay,
            _ => return None,
        })
    }
}

/// `events`: something noteworthy happened at a tick.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable, Fields)]
#[repr(C)]
#[type_name("lashless.EventSample.v1")]
pub struct EventSample {
    /// Tick at which it happened.
    pub tick: u64,
    /// A number that goes with the event (e.g. the rejected value), or NaN.
    pub value: f64,
    /// [`EventKind`] as `u32`.
    #[field(code = EventKind)]
    pub kind: u32,
    /// Padding, always zero.
    #[field(skip)]
    pub reserved: u32,
    /// Human-readable detail, UTF-8, zero padded.
    #[field(text)]
    pub detail: [u8; DETAIL_LEN],
}

impl EventSample {
    /// Builds an event; `detail` is truncated to [`DETAIL_LEN`] bytes.
    pub fn new(tick: u64, kind: EventKind, value: f64, detail: &str) -> Self {
        Self { tick, value, kind: kind as u32, reserved: 0, detail: encode_name(detail) }
    }

    /// [`EventSample::new`] with the detail formatted in place: no allocation.
    pub fn formatted(
        tick: u64,
        kind: EventKind,
        value: f64,
        detail: std::fmt::Arguments<'_>,
    ) -> Self {
        Self { tick, value, kind: kind as u32, reserved: 0, detail: format_name(detail) }
    }

    /// The detail text.
    pub fn detail(&self) -> &str {
        decode_name(&self.detail)
    }
}

impl WireCode for ModeCode {
    fn code_name(raw: u64) -> Option<&'static str> {
        u8::try_from(raw).ok().and_then(ModeCode::from_u8).map(ModeCode::name)
    }
}

impl WireCode for Slot {
    fn code_name(raw: u64) -> Option<&'static str> {
        Slot::ALL.into_iter().find(|s| *s as u64 == raw).map(Slot::name)
    }
}

impl WireCode for EventKind {
    fn code_name(raw: u64) -> Option<&'static str> {
        u32::try_from(raw).ok().and_then(EventKind::from_u32).map(EventKind::name)
    }
}

/// The law code of a controller output or an active slot (`ControlSample::law`,
/// `CycleSample::active_law`): 0 before any law answered, else `config::LawKind`'s code.
/// Its names are the laws' (the `WireCode` impl is beside `LawKind`).
#[derive(Debug, Clone, Copy)]
pub struct LawCode;

/// A wire type as bytes: what crosses a transport other than shared memory.
pub trait Wire: ZeroCopySend + Pod + std::fmt::Debug {
    /// The versioned type name, the same as iceoryx2's (`lashless.SensorSample.v2`).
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

/// A sample of a loop topic: wire bytes, a field table and the tick it belongs to.
pub trait Sample: Wire + Fields + Copy + 'static {
    /// The control tick k the sample belongs to.
    fn tick(&self) -> u64;
}

macro_rules! sample {
    ($($t:ty),*) => {$(
        impl Sample for $t {
            fn tick(&self) -> u64 {
                self.tick
            }
        }
    )*};
}
sample!(SensorSample, ReferenceSample, CycleSample, ControlSample, ActuatorSample, EventSample);
impl Wire for CommandRequest {}
impl Wire for CommandReply {}

const _: () = assert!(std::mem::size_of::<SensorSample>() == 96);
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
        assert_eq!(b.len(), 96);
        assert_eq!(b[..8], 7u64.to_ne_bytes(), "tick first, in declaration order");
        assert_eq!(b[24..32], (-1.5f64).to_ne_bytes(), "theta_l at offset 24");
        assert_eq!(SensorSample::from_bytes(b), Some(s));
        assert_eq!(SensorSample::from_bytes(&b[..95]), None);
        assert_eq!(SensorSample::from_bytes(&[b, &[0]].concat()), None);
        assert_eq!(SensorSample::wire_name(), "lashless.SensorSample.v2");
        assert_eq!(CommandReply::wire_name(), "lashless.CommandReply.v2");
    }

    #[test]
    fn the_published_wire_layout_is_the_field_tables() {
        let page = include_str!("../../../docs/wire-layout.md");
        assert!(
            page == crate::io::topics::layout_markdown(),
            "docs/wire-layout.md is stale: lashctl wire-layout > docs/wire-layout.md"
        );
    }

    /// The layout is the compiler's: fields in declaration order, back to back, every
    /// byte some field's (no implicit padding; `Pod` says so too).
    fn tiles<T: Fields>() {
        let layout = T::layout();
        let mut end = 0;
        for f in &layout {
            assert_eq!(
                f.offset,
                end,
                "{}: {} starts where the last ended",
                std::any::type_name::<T>(),
                f.name
            );
            end += f.size;
        }
        assert_eq!(end, std::mem::size_of::<T>(), "{}", std::any::type_name::<T>());
    }

    #[test]
    fn every_layout_covers_its_type_field_after_field() {
        tiles::<SensorSample>();
        tiles::<ReferenceSample>();
        tiles::<CycleSample>();
        tiles::<ControlSample>();
        tiles::<ActuatorSample>();
        tiles::<EventSample>();
        tiles::<CommandRequest>();
        tiles::<CommandReply>();
        let theta_l = SensorSample::layout().into_iter().find(|f| f.name == "theta_l").unwrap();
        assert_eq!((theta_l.offset, theta_l.size, theta_l.ty.as_str()), (24, 8, "f64"));
        let state = CycleSample::layout().into_iter().find(|f| f.name == "handover_state").unwrap();
        assert_eq!(state.ty, "f64[2][8]");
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
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable, Fields)]
#[repr(C)]
#[field(layout_only)]
#[type_name("lashless.CommandRequest.v1")]
pub struct CommandRequest {
    /// `COMMAND_SWAP` or `COMMAND_STATUS`.
    pub kind: u32,
    /// [`Slot`] as `u32` (swap).
    pub slot: u32,
    /// Target instance name (swap).
    #[field(text)]
    pub target: [u8; NAME_LEN],
}

/// `command` (response): the supervisor's answer.
///
/// v2 added the gap estimate (`a_estimate`, `a_sigma`, `a_nominal`) after `swaps`, with
/// the other 8-byte fields, so the layout has no implicit padding.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable, Fields)]
#[repr(C)]
#[field(layout_only)]
#[type_name("lashless.CommandReply.v2")]
pub struct CommandReply {
    /// Swap: the first tick under the new instance; status: the last completed tick.
    pub tick: u64,
    /// Swap: the torque step between the two outputs, N·m.
    #[field(unit = "N·m")]
    pub du: f64,
    /// Seconds since the supervisor started.
    #[field(unit = "s")]
    pub uptime_s: f64,
    /// Measured tick rate over the last second, Hz.
    #[field(unit = "Hz")]
    pub rate_hz: f64,
    /// Deadline misses the plant reported.
    pub deadline_misses: u64,
    /// Failovers so far.
    pub failovers: u64,
    /// Swaps so far.
    pub swaps: u64,
    /// â: the supervisor's online estimate of the half gap at `tick`, rad (module `gap`).
    #[field(unit = "rad")]
    pub a_estimate: f64,
    /// σ of â, rad.
    #[field(unit = "rad")]
    pub a_sigma: f64,
    /// The nominal half gap a the controllers assume (`model.backlash_rad`), rad.
    #[field(unit = "rad")]
    pub a_nominal: f64,
    /// 1 if the swap was done (or the status is valid), 0 if refused.
    pub accepted: u32,
    /// The slot (swap).
    pub slot: u32,
    /// Swap: from.
    #[field(text)]
    pub from: [u8; NAME_LEN],
    /// Swap: to.
    #[field(text)]
    pub to: [u8; NAME_LEN],
    /// Refusal reason, or empty.
    #[field(text)]
    pub reason: [u8; DETAIL_LEN],
    /// Active instance per slot.
    #[field(text, each("contact", "backlash"))]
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
