//! Simulation of the two-mass drive with dead-zone backlash, eqs. (1)–(5).
//!
//! Within one mode the drive is linear time-invariant, and the motor torque is held over a
//! control period (zero-order hold), so each mode is integrated exactly with a matrix
//! exponential: with z = [x; Tm; 1] and M = [[A, B, e], [0, 0, 0]], z(τ) = exp(M τ) z(0).
//! The only approximation left is where the mode changes; those instants are located by
//! root-finding on θd along the exact flow, so accuracy does not depend on the substep.
//!
//! Coulomb (dry) friction, which eq. (1) leaves out and every gearbox has, is a hybrid
//! state of each body in the same way: sliding, it is a constant torque against the
//! motion, part of the held input; stuck, the body's speed row is held at zero. The
//! instants a sliding body stops and a stuck one breaks away (the torque on it exceeds
//! the friction) are located like the edges, so a body at rest stays exactly at rest and
//! nothing chatters. A plant without dry friction takes the frictionless path unchanged.
//!
//! Everything here is pure: no I/O, no clock, no logging, and `step` does not allocate.

use crate::model::params::{ParamError, PlantParams};
use nalgebra::{Matrix4, Matrix6, SMatrix, Vector4};

/// Longest control period accepted, s. The plant's contact resonance is ≈ 41 Hz for eq. (28),
/// so a period above a second is a unit mistake (ms passed as s), not a control design.
const MAX_PERIOD_S: f64 = 1.0;

/// Bound on root-finder iterations; Illinois typically needs under ten, the bound only stops
/// a pathological (e.g. non-finite) state from spinning.
const MAX_LOCATE_ITERATIONS: u32 = 100;

/// Bound on mode changes inside one substep. A real substep sees at most two (Positive → Gap
/// → Negative); the bound keeps `step` finite even if rounding made the edge chatter.
const MAX_CROSSINGS_PER_SUBSTEP: u32 = 16;

/// How finely `Plant::step` looks for mode changes.
///
/// Each mode's flow is exact, so the substep does not set the accuracy of the trajectory; it
/// sets how often θd is compared with ±a. A visit to another mode that starts and ends inside
/// one substep (a grazing touch) goes unseen, so the substep bounds the shortest contact or
/// separation that is resolved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntegratorSettings {
    /// Number of substeps per control period (≥ 1); the edge test runs after each.
    pub substeps: u32,
    /// Width in time, s, to which a mode change is located inside a substep (> 0).
    pub edge_tolerance_s: f64,
}

impl Default for IntegratorSettings {
    /// 8 substeps and 1e-12 s.
    ///
    /// At a 1 ms period, 8 substeps give 125 µs, about 1/200 of the ≈ 24 ms contact
    /// oscillation of eq. (28), so only grazing touches are missed, for the cost of eight 4×4
    /// matrix-vector products per step. 1e-12 s is 1e-8 of that substep: the location error
    /// it leaves, |θ̇d|·1e-12 ≈ 1e-11 rad at 10 rad/s, is the size of the rounding a 2 s run
    /// accumulates anyway (1e-15 s gives the same trajectory to 1e-11 rad), while the
    /// Illinois iteration gets there in about six matrix exponentials per crossing.
    fn default() -> Self {
        Self { substeps: 8, edge_tolerance_s: 1e-12 }
    }
}

/// Which branch of eq. (2) is active.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContactMode {
    /// |θd| ≤ a: the teeth are apart, Ts = 0 (backlash mode, eq. 3).
    Gap,
    /// θd > a: the motor pushes the load forward (positive contact mode, eq. 4).
    Positive,
    /// θd < −a: the motor pushes the load backward (negative contact mode, eq. 5).
    Negative,
}

/// State of the drive, x = [θm, θl, ωm, ωl] of eqs. (3)–(5).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlantState {
    /// Motor-side (driving gear) angle θm, rad.
    pub theta_m: f64,
    /// Load-side (driven gear) angle θl, rad.
    pub theta_l: f64,
    /// Motor-side angular velocity ωm, rad/s.
    pub omega_m: f64,
    /// Load-side angular velocity ωl, rad/s.
    pub omega_l: f64,
}

/// Why a plant could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    /// A physical parameter is invalid (see `PlantParams::validate`).
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The control period, s, is not finite or not in (0, 1].
    #[error("control period {0} s is invalid: must be a finite number in (0, 1] s")]
    Period(f64),
    /// The number of substeps per period is zero.
    #[error("substeps {0} is invalid: must be at least 1")]
    Substeps(u32),
    /// The edge tolerance, s, is not finite or not positive.
    #[error("edge tolerance {0} s is invalid: must be a finite number > 0")]
    Tolerance(f64),
}

/// Transmitted shaft torque Ts, N·m, of eq. (2) at `state`.
///
/// In contact the damping term may make Ts oppose the spring; eq. (2) is followed as written,
/// without clamping, because the mode equations (4)–(5) integrate exactly this torque.
pub fn shaft_torque(params: &PlantParams, state: &PlantState) -> f64 {
    let theta_d = state.theta_m - state.theta_l;
    let omega_d = state.omega_m - state.omega_l;
    if theta_d > params.a {
        params.k * (theta_d - params.a) + params.c * omega_d
    } else if theta_d < -params.a {
        params.k * (theta_d + params.a) + params.c * omega_d
    } else {
        0.0
    }
}

/// The two-mass drive of eq. (1) with dead-zone backlash (2), stepped one control period at a
/// time with the motor torque held.
#[derive(Debug, Clone)]
pub struct Plant {
    params: PlantParams,
    settings: IntegratorSettings,
    period_s: f64,
    substep_s: f64,
    gap: Dynamics,
    contact: Dynamics,
    gap_substep: Flow,
    contact_substep: Flow,
    x: Vector4<f64>,
    mode: ContactMode,
    crossings: u64,
    /// Coulomb friction, when the plant has any.
    dry: Option<Box<DryFriction>>,
}

impl Plant {
    /// Builds a plant at rest with θm = θl = 0 (mode Gap), stepping every `period_s` seconds.
    ///
    /// Validates `params`, requires `period_s` finite in (0, 1] s, `substeps` ≥ 1 and a finite
    /// positive tolerance, then precomputes each mode's exact flow over one substep.
    pub fn new(
        params: PlantParams,
        settings: IntegratorSettings,
        period_s: f64,
    ) -> Result<Plant, PlantError> {
        params.validate()?;
        if !(period_s.is_finite() && period_s > 0.0 && period_s <= MAX_PERIOD_S) {
            return Err(PlantError::Period(period_s));
        }
        if settings.substeps == 0 {
            return Err(PlantError::Substeps(settings.substeps));
        }
        let tol = settings.edge_tolerance_s;
        if !(tol.is_finite() && tol > 0.0) {
            return Err(PlantError::Tolerance(tol));
        }
        let substep_s = period_s / f64::from(settings.substeps);
        let (gap, contact) = Dynamics::of(&params);
        Ok(Plant {
            params,
            settings,
            period_s,
            substep_s,
            gap,
            contact,
            gap_substep: gap.flow(substep_s),
            contact_substep: contact.flow(substep_s),
            x: Vector4::zeros(),
            mode: ContactMode::Gap,
            crossings: 0,
            dry: (params.fcm > 0.0 || params.fcl > 0.0)
                .then(|| Box::new(DryFriction::new(&params, &gap, &contact, substep_s))),
        })
    }

    /// Replaces the state and takes the mode from θd by eq. (2) (|θd| ≤ a is Gap). The count
    /// of edge crossings is kept.
    pub fn with_state(mut self, state: PlantState) -> Plant {
        self.x = Vector4::new(state.theta_m, state.theta_l, state.omega_m, state.omega_l);
        self.mode = ContactMode::of(state.theta_m - state.theta_l, self.params.a);
        if let Some(dry) = &mut self.dry {
            for body in 0..2 {
                dry.state[body] = Dry::at_speed(self.x[2 + body]);
            }
        }
        self
    }

    /// The current state (angles in rad, velocities in rad/s).
    pub fn state(&self) -> PlantState {
        PlantState {
            theta_m: self.x[0],
            theta_l: self.x[1],
            omega_m: self.x[2],
            omega_l: self.x[3],
        }
    }

    /// The mode being integrated. It changes by the direction in which an edge was crossed,
    /// never by re-testing θd, so it cannot chatter at an edge; the state is left just past
    /// the edge, inside the new mode's region.
    pub fn mode(&self) -> ContactMode {
        self.mode
    }

    /// Shaft torque Ts, N·m, of eq. (2) at the current state.
    pub fn shaft_torque(&self) -> f64 {
        shaft_torque(&self.params, &self.state())
    }

    /// Advances one control period with the motor torque `torque_nm`, N·m, held constant.
    ///
    /// Real-time path: no allocation, no blocking, bounded work (crossings are rare and each
    /// costs a bounded number of 6×6 matrix exponentials on the stack). A non-finite torque is
    /// applied as 0.0 so that a bad command cannot poison the state; callers are expected to
    /// filter such values before they get here.
    pub fn step(&mut self, torque_nm: f64) {
        let torque = if torque_nm.is_finite() { torque_nm } else { 0.0 };
        if self.dry.is_some() {
            for _ in 0..self.settings.substeps {
                self.dry_substep(torque);
            }
            return;
        }
        for _ in 0..self.settings.substeps {
            let start = self.x;
            let offset = self.mode.offset_sign() * self.params.a;
            let end = self.substep_flow(self.mode).apply(&start, torque, offset);
            self.x = match self.mode.exit(end[0] - end[1], self.params.a) {
                None => end,
                Some(exit) => self.cross(start, end, exit, torque),
            };
        }
    }

    /// Changes the true half gap (wear, temperature), rad. The contact offset of eqs. (4)
    /// and (5) is linear in a, so the precomputed flows stay valid; the mode is kept and
    /// the next substep's edge test sees the moved flanks. A value that is not finite and
    /// ≥ 0 is ignored.
    pub fn set_backlash(&mut self, a: f64) {
        if a.is_finite() && a >= 0.0 {
            self.params.a = a;
        }
    }

    /// Number of mode changes since the plant was built.
    pub fn edge_crossings(&self) -> u64 {
        self.crossings
    }

    /// The physical parameters the plant was built with.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// The control period, s, that one `step` advances.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    fn substep_flow(&self, mode: ContactMode) -> &Flow {
        match mode {
            ContactMode::Gap => &self.gap_substep,
            ContactMode::Positive | ContactMode::Negative => &self.contact_substep,
        }
    }

    fn dynamics(&self, mode: ContactMode) -> &Dynamics {
        match mode {
            ContactMode::Gap => &self.gap,
            ContactMode::Positive | ContactMode::Negative => &self.contact,
        }
    }

    /// Finishes a substep that left the current mode: locates the crossing, switches mode,
    /// and flows the rest of the substep in the new mode, which may cross again.
    fn cross(
        &mut self,
        mut start: Vector4<f64>,
        mut end: Vector4<f64>,
        mut exit: Exit,
        torque: f64,
    ) -> Vector4<f64> {
        let mut remaining = self.substep_s;
        for _ in 0..MAX_CROSSINGS_PER_SUBSTEP {
            let (tau, at_edge) = self.locate(&start, end, exit, torque, remaining);
            self.mode = exit.next;
            self.crossings += 1;
            remaining -= tau;
            start = at_edge;
            if remaining <= 0.0 {
                return start;
            }
            let offset = self.mode.offset_sign() * self.params.a;
            end = self.dynamics(self.mode).flow(remaining).apply(&start, torque, offset);
            match self.mode.exit(end[0] - end[1], self.params.a) {
                None => return end,
                Some(next) => exit = next,
            }
        }
        // Budget spent: keep the flow's end; the next substep's edge test picks it up.
        end
    }

    /// Illinois (modified regula falsi) on g(τ) = dir·(θd(τ) − edge) over [0, span], along
    /// the current mode's exact flow from `start`; g ≤ 0 before the edge and g(span) > 0.
    /// Returns the first bracket point past the edge and the state there, so the new mode
    /// starts strictly inside its own region and its own edge test is well posed.
    fn locate(
        &self,
        start: &Vector4<f64>,
        end: Vector4<f64>,
        exit: Exit,
        torque: f64,
        span: f64,
    ) -> (f64, Vector4<f64>) {
        let dynamics = self.dynamics(self.mode);
        let offset = self.mode.offset_sign() * self.params.a;
        let g = |x: &Vector4<f64>| exit.dir * ((x[0] - x[1]) - exit.edge);
        let flow_at = |t: f64| dynamics.flow(t).apply(start, torque, offset);
        illinois(g, flow_at, start, end, span, self.settings.edge_tolerance_s)
    }

    /// One substep with Coulomb friction: the hybrid flow, event by event.
    fn dry_substep(&mut self, torque: f64) {
        let mut x = self.x;
        let mut remaining = self.substep_s;
        self.settle(&mut x, torque);
        for events in 0..=MAX_CROSSINGS_PER_SUBSTEP {
            let Some(dry) = self.dry.as_deref() else { break };
            let (m, s) = dry.index(self.mode);
            let flow = if remaining == self.substep_s {
                dry.substep[m][s]
            } else {
                dry.dynamics[m][s].flow(remaining)
            };
            let mut end = flow.apply(&x, self.dry_inputs(torque));
            self.hold(&x, &mut end);
            // Budget spent: keep the flow's end; the next substep's tests pick it up.
            let found = if events < MAX_CROSSINGS_PER_SUBSTEP {
                self.first_event(&x, end, torque, remaining)
            } else {
                None
            };
            let Some((tau, mut at, event)) = found else {
                x = end;
                break;
            };
            self.hold(&x, &mut at);
            x = at;
            remaining -= tau;
            match event {
                DryEvent::Edge(exit) => {
                    self.mode = exit.next;
                    self.crossings += 1;
                }
                // Exactly at rest; `settle` says whether it sticks or turns round.
                DryEvent::Stop(body) => x[2 + body] = 0.0,
                DryEvent::Breakaway(body, sign) => {
                    if let Some(dry) = &mut self.dry {
                        dry.state[body] = Dry::sliding(sign);
                    }
                }
            }
            self.settle(&mut x, torque);
            if remaining <= 0.0 {
                break;
            }
        }
        self.x = x;
    }

    /// Keeps a stuck body exactly where it was in `from`: its held flow does so in exact
    /// arithmetic, and this keeps the matrix exponential's rounding from creeping it.
    fn hold(&self, from: &Vector4<f64>, to: &mut Vector4<f64>) {
        let Some(dry) = self.dry.as_deref() else { return };
        for body in 0..2 {
            if dry.force[body] > 0.0 && dry.state[body] == Dry::Stuck {
                to[body] = from[body];
                to[2 + body] = 0.0;
            }
        }
    }

    /// The torque on `body` (0 motor, 1 load) at `x` other than its dry friction, N·m:
    /// its inertia times the acceleration it would have if free to slide.
    fn net_torque(&self, body: usize, x: &Vector4<f64>, torque: f64) -> f64 {
        let d = self.dynamics(self.mode);
        let row = 2 + body;
        let offset = self.mode.offset_sign() * self.params.a;
        let acceleration = (d.a.row(row) * x)[0] + d.b[row] * torque + d.e[row] * offset;
        acceleration * [self.params.jm, self.params.jl][body]
    }

    /// Puts each body with dry friction in the state its speed and the torque on it say:
    /// a stuck body breaks away once the torque exceeds its friction; one that has just
    /// come to rest sticks unless the torque already exceeds it.
    fn settle(&mut self, x: &mut Vector4<f64>, torque: f64) {
        let Some(force) = self.dry.as_deref().map(|d| d.force) else { return };
        for body in 0..2 {
            if force[body] <= 0.0 {
                continue;
            }
            let net = self.net_torque(body, x, torque);
            let Some(dry) = &mut self.dry else { return };
            let state = &mut dry.state[body];
            match *state {
                Dry::Stuck => {
                    x[2 + body] = 0.0;
                    if net.abs() > force[body] {
                        *state = Dry::sliding(net);
                    }
                }
                Dry::Forward | Dry::Backward if x[2 + body] == 0.0 => {
                    *state = if net.abs() <= force[body] { Dry::Stuck } else { Dry::sliding(net) };
                }
                Dry::Forward | Dry::Backward => {}
            }
        }
    }

    /// The held inputs of the friction flow: the motor torque less the motor's sliding
    /// friction, the load's sliding friction, and the contact offset.
    fn dry_inputs(&self, torque: f64) -> [f64; 3] {
        let offset = self.mode.offset_sign() * self.params.a;
        let Some(dry) = self.dry.as_deref() else { return [torque, 0.0, offset] };
        let f = |body: usize| dry.force[body] * dry.state[body].sign();
        [torque - f(0), -f(1), offset]
    }

    /// The earliest event between `start` and `end` (a substep's flow over `span`): an
    /// edge, a sliding body stopping, a stuck one breaking away.
    fn first_event(
        &self,
        start: &Vector4<f64>,
        end: Vector4<f64>,
        torque: f64,
        span: f64,
    ) -> Option<(f64, Vector4<f64>, DryEvent)> {
        let dry = self.dry.as_deref()?;
        let (m, s) = dry.index(self.mode);
        let dynamics = &dry.dynamics[m][s];
        let inputs = self.dry_inputs(torque);
        let flow_at = |t: f64| dynamics.flow(t).apply(start, inputs);
        let tol = self.settings.edge_tolerance_s;
        let mut first: Option<(f64, Vector4<f64>, DryEvent)> = None;
        let mut consider = |event: DryEvent, g: &dyn Fn(&Vector4<f64>) -> f64| {
            let (tau, at) = illinois(g, flow_at, start, end, span, tol);
            if first.as_ref().is_none_or(|f| tau < f.0) {
                first = Some((tau, at, event));
            }
        };
        if let Some(exit) = self.mode.exit(end[0] - end[1], self.params.a) {
            let g = |x: &Vector4<f64>| exit.dir * ((x[0] - x[1]) - exit.edge);
            consider(DryEvent::Edge(exit), &g);
        }
        for body in 0..2 {
            let force = dry.force[body];
            if force <= 0.0 {
                continue;
            }
            match dry.state[body] {
                Dry::Stuck => {
                    let net = self.net_torque(body, &end, torque);
                    if net.abs() > force {
                        let sign = net.signum();
                        let g = |x: &Vector4<f64>| sign * self.net_torque(body, x, torque) - force;
                        consider(DryEvent::Breakaway(body, sign), &g);
                    }
                }
                state => {
                    let sign = state.sign();
                    if sign * end[2 + body] < 0.0 {
                        let g = |x: &Vector4<f64>| -sign * x[2 + body];
                        consider(DryEvent::Stop(body), &g);
                    }
                }
            }
        }
        first
    }
}

/// Illinois (modified regula falsi) on g along a flow from `start` over [0, span]
/// (`flow_at(τ)` the state at τ), with g ≤ 0 at the start and g(`end`) > 0. Returns the
/// first bracket point past the root (within `tolerance` s) and the state there.
fn illinois(
    g: impl Fn(&Vector4<f64>) -> f64,
    flow_at: impl Fn(f64) -> Vector4<f64>,
    start: &Vector4<f64>,
    end: Vector4<f64>,
    span: f64,
    tolerance: f64,
) -> (f64, Vector4<f64>) {
    let (mut lo, mut g_lo) = (0.0, g(start).min(0.0));
    let (mut hi, mut g_hi, mut x_hi) = (span, g(&end), end);
    let mut moved_hi_last = None;
    for _ in 0..MAX_LOCATE_ITERATIONS {
        if hi - lo <= tolerance {
            break;
        }
        let mut t = hi - g_hi * (hi - lo) / (g_hi - g_lo);
        if !(t > lo && t < hi) {
            t = 0.5 * (lo + hi);
        }
        let x = flow_at(t);
        let gt = g(&x);
        // Illinois: when the same end survives twice, halve its g so it moves next time.
        if gt > 0.0 {
            (hi, g_hi, x_hi) = (t, gt, x);
            if moved_hi_last == Some(true) {
                g_lo *= 0.5;
            }
            moved_hi_last = Some(true);
        } else {
            (lo, g_lo) = (t, gt);
            if moved_hi_last == Some(false) {
                g_hi *= 0.5;
            }
            moved_hi_last = Some(false);
        }
    }
    (hi, x_hi)
}

/// Coulomb friction's state of one body.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Dry {
    /// At rest, held by its friction.
    Stuck,
    /// Sliding forward (ω > 0, or just broken away forward).
    Forward,
    /// Sliding backward.
    Backward,
}

impl Dry {
    fn sign(self) -> f64 {
        match self {
            Dry::Stuck => 0.0,
            Dry::Forward => 1.0,
            Dry::Backward => -1.0,
        }
    }

    fn sliding(direction: f64) -> Dry {
        if direction > 0.0 { Dry::Forward } else { Dry::Backward }
    }

    /// The state of a body moving at `omega`: stuck at exactly zero.
    fn at_speed(omega: f64) -> Dry {
        if omega == 0.0 { Dry::Stuck } else { Dry::sliding(omega) }
    }
}

/// What ends a stretch of the friction flow.
#[derive(Debug, Clone, Copy)]
enum DryEvent {
    Edge(Exit),
    /// The body (0 motor, 1 load) came to rest.
    Stop(usize),
    /// The stuck body broke away in the direction given.
    Breakaway(usize, f64),
}

/// The plant's Coulomb friction: forces, state and the flows of every combination.
#[derive(Debug, Clone)]
struct DryFriction {
    /// [motor, load], N·m.
    force: [f64; 2],
    state: [Dry; 2],
    /// Indexed [gap 0, contact 1][stuck bodies: bit 0 motor, bit 1 load].
    dynamics: [[DryDynamics; 4]; 2],
    substep: [[DryFlow; 4]; 2],
}

impl DryFriction {
    fn new(p: &PlantParams, gap: &Dynamics, contact: &Dynamics, substep_s: f64) -> Self {
        let held = |d: &Dynamics, s: usize| DryDynamics::held(d, p.jl, [s & 1 != 0, s & 2 != 0]);
        let dynamics =
            [std::array::from_fn(|s| held(gap, s)), std::array::from_fn(|s| held(contact, s))];
        let substep = [
            std::array::from_fn(|s| dynamics[0][s].flow(substep_s)),
            std::array::from_fn(|s| dynamics[1][s].flow(substep_s)),
        ];
        // At rest, as `Plant::new` leaves the state.
        Self { force: [p.fcm, p.fcl], state: [Dry::Stuck; 2], dynamics, substep }
    }

    fn index(&self, mode: ContactMode) -> (usize, usize) {
        let m = usize::from(mode != ContactMode::Gap);
        let stuck =
            |body: usize| usize::from(self.force[body] > 0.0 && self.state[body] == Dry::Stuck);
        (m, stuck(0) | (stuck(1) << 1))
    }
}

/// ẋ = A x + Bm·(Tm − friction) + Bl·(−friction) + s·e, with a stuck body's speed row
/// held at zero.
#[derive(Debug, Clone, Copy)]
struct DryDynamics {
    a: Matrix4<f64>,
    b_m: Vector4<f64>,
    b_l: Vector4<f64>,
    e: Vector4<f64>,
}

impl DryDynamics {
    fn held(d: &Dynamics, jl: f64, stuck: [bool; 2]) -> Self {
        let mut h =
            DryDynamics { a: d.a, b_m: d.b, b_l: Vector4::new(0.0, 0.0, 0.0, 1.0 / jl), e: d.e };
        for (body, _) in stuck.iter().enumerate().filter(|(_, s)| **s) {
            let row = 2 + body;
            h.a.row_mut(row).fill(0.0);
            (h.b_m[row], h.b_l[row], h.e[row]) = (0.0, 0.0, 0.0);
        }
        h
    }

    /// Exact flow over `tau` seconds with the inputs held.
    fn flow(&self, tau: f64) -> DryFlow {
        let mut m = SMatrix::<f64, 7, 7>::zeros();
        m.fixed_view_mut::<4, 4>(0, 0).copy_from(&(self.a * tau));
        m.fixed_view_mut::<4, 1>(0, 4).copy_from(&(self.b_m * tau));
        m.fixed_view_mut::<4, 1>(0, 5).copy_from(&(self.b_l * tau));
        m.fixed_view_mut::<4, 1>(0, 6).copy_from(&(self.e * tau));
        let exp = m.exp();
        DryFlow {
            phi: exp.fixed_view::<4, 4>(0, 0).into_owned(),
            gamma: [4, 5, 6].map(|c| exp.fixed_view::<4, 1>(0, c).into_owned()),
        }
    }
}

/// x(τ) = Φ x(0) + Σ Γi·ui for the inputs [motor torque, load torque, offset].
#[derive(Debug, Clone, Copy)]
struct DryFlow {
    phi: Matrix4<f64>,
    gamma: [Vector4<f64>; 3],
}

impl DryFlow {
    fn apply(&self, x: &Vector4<f64>, inputs: [f64; 3]) -> Vector4<f64> {
        self.phi * x
            + self.gamma[0] * inputs[0]
            + self.gamma[1] * inputs[1]
            + self.gamma[2] * inputs[2]
    }
}

impl ContactMode {
    /// eq. (2): the mode a bare θd belongs to.
    fn of(theta_d: f64, a: f64) -> ContactMode {
        if theta_d > a {
            ContactMode::Positive
        } else if theta_d < -a {
            ContactMode::Negative
        } else {
            ContactMode::Gap
        }
    }

    /// Sign of the ±k·a offset: eq. (4) has +, eq. (5) has −, eq. (3) has none.
    fn offset_sign(self) -> f64 {
        match self {
            ContactMode::Gap => 0.0,
            ContactMode::Positive => 1.0,
            ContactMode::Negative => -1.0,
        }
    }

    /// The edge this mode's region was left through, if θd is outside it. Only strict
    /// excursions count, so a state resting exactly on an edge does not flip the mode.
    fn exit(self, theta_d: f64, a: f64) -> Option<Exit> {
        use ContactMode::*;
        match self {
            Gap if theta_d > a => Some(Exit { edge: a, dir: 1.0, next: Positive }),
            Gap if theta_d < -a => Some(Exit { edge: -a, dir: -1.0, next: Negative }),
            Positive if theta_d < a => Some(Exit { edge: a, dir: -1.0, next: Gap }),
            Negative if theta_d > -a => Some(Exit { edge: -a, dir: 1.0, next: Gap }),
            _ => None,
        }
    }
}

/// A crossing of θd = `edge` in direction `dir` (+1 upward), leading into mode `next`.
#[derive(Debug, Clone, Copy)]
struct Exit {
    edge: f64,
    dir: f64,
    next: ContactMode,
}

/// ẋ = A x + B Tm + s·e for one mode; s is the mode's `offset_sign`.
#[derive(Debug, Clone, Copy)]
struct Dynamics {
    a: Matrix4<f64>,
    b: Vector4<f64>,
    e: Vector4<f64>,
}

impl Dynamics {
    /// The gap dynamics (eq. 3) and the contact dynamics shared by eqs. (4) and (5), which
    /// differ only in the sign of the offset; sharing it makes mirror symmetry exact.
    fn of(p: &PlantParams) -> (Dynamics, Dynamics) {
        let (m, l) = (1.0 / p.jm, 1.0 / p.jl);
        let b = Vector4::new(0.0, 0.0, m, 0.0);
        #[rustfmt::skip]
        let gap = Matrix4::new(
            0.0, 0.0, 1.0, 0.0,
            0.0, 0.0, 0.0, 1.0,
            0.0, 0.0, -p.cm * m, 0.0,
            0.0, 0.0, 0.0, -p.cl * l,
        );
        #[rustfmt::skip]
        let contact = Matrix4::new(
            0.0, 0.0, 1.0, 0.0,
            0.0, 0.0, 0.0, 1.0,
            -p.k * m, p.k * m, -(p.cm + p.c) * m, p.c * m,
            p.k * l, -p.k * l, p.c * l, -(p.cl + p.c) * l,
        );
        // Per radian of half gap: the offset term scales with a, which may drift.
        let e = Vector4::new(0.0, 0.0, p.k * m, -p.k * l);
        (Dynamics { a: gap, b, e: Vector4::zeros() }, Dynamics { a: contact, b, e })
    }

    /// Exact flow over `tau` seconds with the input held: exp of the augmented matrix.
    fn flow(&self, tau: f64) -> Flow {
        let mut m = Matrix6::<f64>::zeros();
        m.fixed_view_mut::<4, 4>(0, 0).copy_from(&(self.a * tau));
        m.fixed_view_mut::<4, 1>(0, 4).copy_from(&(self.b * tau));
        m.fixed_view_mut::<4, 1>(0, 5).copy_from(&(self.e * tau));
        let exp = m.exp();
        Flow {
            phi: exp.fixed_view::<4, 4>(0, 0).into_owned(),
            gamma_t: exp.fixed_view::<4, 1>(0, 4).into_owned(),
            gamma_c: exp.fixed_view::<4, 1>(0, 5).into_owned(),
        }
    }
}

/// x(τ) = Φ x(0) + Γt·Tm + s·Γc for a fixed τ.
#[derive(Debug, Clone, Copy)]
struct Flow {
    phi: Matrix4<f64>,
    gamma_t: Vector4<f64>,
    gamma_c: Vector4<f64>,
}

impl Flow {
    /// `offset` is the mode's offset sign times the half gap a, rad.
    fn apply(&self, x: &Vector4<f64>, torque: f64, offset: f64) -> Vector4<f64> {
        self.phi * x + self.gamma_t * torque + self.gamma_c * offset
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use std::f64::consts::PI;

    const PERIOD: f64 = 1e-3;

    fn plant(params: PlantParams, settings: IntegratorSettings) -> Plant {
        Plant::new(params, settings, PERIOD).expect("valid plant")
    }

    fn fine() -> IntegratorSettings {
        IntegratorSettings { substeps: 512, edge_tolerance_s: 1e-15 }
    }

    /// 2 s at 1 ms of a 12 Hz, 60 N·m sinusoid, one value per period: each torque reversal
    /// throws the motor across the gap onto the other flank, where it stays until the next.
    fn sinusoid() -> Vec<f64> {
        (0..2000).map(|i| 60.0 * (2.0 * PI * 12.0 * i as f64 * PERIOD).sin()).collect()
    }

    fn run(plant: &mut Plant, profile: &[f64]) -> Vec<PlantState> {
        profile
            .iter()
            .map(|&u| {
                plant.step(u);
                plant.state()
            })
            .collect()
    }

    fn max_abs_diff(a: &[PlantState], b: &[PlantState]) -> (f64, f64) {
        a.iter().zip(b).fold((0.0, 0.0), |(m, l), (x, y)| {
            (f64::max(m, (x.theta_m - y.theta_m).abs()), f64::max(l, (x.theta_l - y.theta_l).abs()))
        })
    }

    /// Changes of contact side seen at the end of each period: one per passage through the
    /// gap from one flank to the other. Bounces back onto the same flank do not count.
    fn gap_traversals(plant: &mut Plant, profile: &[f64]) -> usize {
        let mut side = None;
        let mut traversals = 0;
        for &u in profile {
            plant.step(u);
            if plant.mode() != ContactMode::Gap {
                traversals += usize::from(side.is_some_and(|s| s != plant.mode()));
                side = Some(plant.mode());
            }
        }
        traversals
    }

    /// The same exact per-mode flows, but the mode is re-derived from θd only at substep
    /// ends: the usual shortcut, here to show what edge location buys.
    fn naive(plant: &Plant, profile: &[f64]) -> Vec<PlantState> {
        let (mut x, mut mode) = (plant.x, plant.mode);
        let mut out = Vec::with_capacity(profile.len());
        for &u in profile {
            for _ in 0..plant.settings.substeps {
                x = plant.substep_flow(mode).apply(&x, u, mode.offset_sign() * plant.params.a);
                mode = ContactMode::of(x[0] - x[1], plant.params.a);
            }
            out.push(PlantState { theta_m: x[0], theta_l: x[1], omega_m: x[2], omega_l: x[3] });
        }
        out
    }

    #[test]
    fn default_settings_converge_to_a_finer_solution_over_fifty_gap_crossings() {
        let profile = sinusoid();
        let params = PlantParams::default();
        let mut coarse = plant(params, IntegratorSettings::default());
        let mut reference = plant(params, fine());
        let got = run(&mut coarse, &profile);
        let want = run(&mut reference, &profile);
        let traversals =
            gap_traversals(&mut plant(params, IntegratorSettings::default()), &profile);
        let (dm, dl) = max_abs_diff(&got, &want);
        let (naive_dm, naive_dl) =
            max_abs_diff(&naive(&plant(params, Default::default()), &profile), &want);
        println!(
            "traversals {traversals}, edge crossings {} (fine {}), default vs fine: \
             |Δθm| {dm:.3e} |Δθl| {dl:.3e}; naive vs fine: |Δθm| {naive_dm:.3e} |Δθl| {naive_dl:.3e}",
            coarse.edge_crossings(),
            reference.edge_crossings()
        );
        // Measured (debug build, x86-64): 47 traversals, 96 edge crossings in both runs;
        // default vs fine |Δθm| 1.0e-11, |Δθl| 9.7e-12 rad; naive vs fine 2.8e-4, 2.4e-4 rad.
        // At 100 N·m the impacts bounce (108 crossings) and the drive grows to be sensitive:
        // a 1e-12 rad/s change of ωm(0) moves θ by 1e-7 rad after 2 s, and default vs fine
        // is then 2.9e-6 rad, rounding amplified by the plant rather than integration error.
        assert!((40..=70).contains(&traversals), "{traversals} gap traversals");
        // Each traversal leaves one flank and meets the other: at least two mode changes.
        assert!(coarse.edge_crossings() >= 2 * traversals as u64);
        assert_eq!(coarse.edge_crossings(), reference.edge_crossings());
        assert!(dm < 1e-4 && dl < 1e-4, "default vs fine: {dm:e}, {dl:e}");
        assert!(naive_dm.max(naive_dl) > 100.0 * dm.max(dl), "naive {naive_dm:e}, {naive_dl:e}");
    }

    #[test]
    fn the_gap_flow_matches_the_closed_form_free_motion() {
        let p = PlantParams::default();
        let (torque, omega_l0) = (0.05, 0.3);
        let start = PlantState { omega_l: omega_l0, ..Default::default() };
        let mut plant = plant(p, IntegratorSettings::default()).with_state(start);
        for n in 1..=20 {
            plant.step(torque);
            let t = f64::from(n) * PERIOD;
            let (decay_m, decay_l) = ((-p.cm * t / p.jm).exp(), (-p.cl * t / p.jl).exp());
            let s = plant.state();
            let want_omega_m = torque / p.cm * (1.0 - decay_m);
            let want_theta_m = torque / p.cm * (t - p.jm / p.cm * (1.0 - decay_m));
            let want_theta_l = omega_l0 * p.jl / p.cl * (1.0 - decay_l);
            assert_relative_eq!(s.omega_m, want_omega_m, epsilon = 1e-16, max_relative = 1e-12);
            assert_relative_eq!(s.theta_m, want_theta_m, epsilon = 1e-16, max_relative = 1e-12);
            assert_relative_eq!(
                s.omega_l,
                omega_l0 * decay_l,
                epsilon = 1e-16,
                max_relative = 1e-12
            );
            assert_relative_eq!(s.theta_l, want_theta_l, epsilon = 1e-16, max_relative = 1e-12);
            assert_eq!(plant.mode(), ContactMode::Gap);
            assert_eq!(plant.shaft_torque(), 0.0);
        }
        assert_eq!(plant.edge_crossings(), 0);
    }

    #[test]
    fn contact_flow_agrees_with_rk4_on_eqs_1_and_2() {
        // An independent check of the eq. (4)/(5) matrices: RK4 straight on eqs. (1)–(2),
        // in steady contact on either flank where Ts is smooth and RK4 is fourth order.
        let p = PlantParams::default();
        let rhs = |s: &PlantState, torque: f64| {
            let ts = shaft_torque(&p, s);
            let omega_m_dot = (-p.cm * s.omega_m - ts + torque) / p.jm;
            let omega_l_dot = (-p.cl * s.omega_l + ts) / p.jl;
            [s.omega_m, s.omega_l, omega_m_dot, omega_l_dot]
        };
        let shift = |s: &PlantState, d: [f64; 4], h: f64| PlantState {
            theta_m: s.theta_m + h * d[0],
            theta_l: s.theta_l + h * d[1],
            omega_m: s.omega_m + h * d[2],
            omega_l: s.omega_l + h * d[3],
        };
        for flank in [1.0, -1.0] {
            let torque = 20.0 * flank;
            let start = PlantState {
                theta_m: flank * (p.a + 4e-3),
                theta_l: 0.0,
                omega_m: flank,
                omega_l: flank,
            };
            let mut exact = plant(p, IntegratorSettings::default()).with_state(start);
            let mut s = start;
            let h = 1e-6;
            for _ in 0..50 {
                exact.step(torque);
                for _ in 0..1000 {
                    let k1 = rhs(&s, torque);
                    let k2 = rhs(&shift(&s, k1, h / 2.0), torque);
                    let k3 = rhs(&shift(&s, k2, h / 2.0), torque);
                    let k4 = rhs(&shift(&s, k3, h), torque);
                    let d: [f64; 4] =
                        std::array::from_fn(|i| (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) / 6.0);
                    s = shift(&s, d, h);
                }
                let e = exact.state();
                assert_relative_eq!(e.theta_m, s.theta_m, epsilon = 1e-10);
                assert_relative_eq!(e.theta_l, s.theta_l, epsilon = 1e-10);
                assert_relative_eq!(e.omega_m, s.omega_m, epsilon = 1e-8);
                assert_relative_eq!(e.omega_l, s.omega_l, epsilon = 1e-8);
            }
            assert_eq!(exact.edge_crossings(), 0, "the test must stay in contact");
        }
    }

    #[test]
    fn the_gap_transmits_no_torque_and_contact_follows_the_sign_of_eq_2() {
        let p = PlantParams::default();
        // θl = 0 keeps θd = θm exact, so the edges ±a themselves are tested.
        let at = |theta_d: f64, omega_d: f64| PlantState {
            theta_m: theta_d,
            theta_l: 0.0,
            omega_m: 2.0 + omega_d,
            omega_l: 2.0,
        };
        for theta_d in [-p.a, -0.05, 0.0, 1e-9, 0.099, p.a] {
            for omega_d in [-30.0, 0.0, 30.0] {
                assert_eq!(shaft_torque(&p, &at(theta_d, omega_d)), 0.0, "θd {theta_d}");
            }
        }
        let pushing = at(p.a + 0.01, 0.0);
        assert_relative_eq!(shaft_torque(&p, &pushing), p.k * 0.01, max_relative = 1e-9);
        assert_relative_eq!(
            shaft_torque(&p, &at(-p.a - 0.01, 0.0)),
            -p.k * 0.01,
            max_relative = 1e-9
        );
        // Separating fast: the damping term wins and eq. (2) goes negative, unclamped.
        assert!(shaft_torque(&p, &at(p.a + 0.001, -20.0)) < 0.0);
        assert!(shaft_torque(&p, &at(-p.a - 0.001, 20.0)) > 0.0);
        let plant = plant(p, IntegratorSettings::default()).with_state(pushing);
        assert_eq!(plant.mode(), ContactMode::Positive);
        assert_eq!(plant.shaft_torque(), shaft_torque(&p, &pushing));
    }

    #[test]
    fn mirrored_input_from_the_mirrored_state_gives_the_negated_trajectory() {
        let p = PlantParams::default();
        let s = PlantState { theta_m: 0.05, theta_l: -0.02, omega_m: 1.0, omega_l: 0.5 };
        let m = PlantState { theta_m: -0.05, theta_l: 0.02, omega_m: -1.0, omega_l: -0.5 };
        let mut a = plant(p, IntegratorSettings::default()).with_state(s);
        let mut b = plant(p, IntegratorSettings::default()).with_state(m);
        let profile = sinusoid();
        for &u in &profile[..800] {
            a.step(u);
            b.step(-u);
            let (x, y) = (a.state(), b.state());
            for (v, w) in [
                (x.theta_m, y.theta_m),
                (x.theta_l, y.theta_l),
                (x.omega_m, y.omega_m),
                (x.omega_l, y.omega_l),
            ] {
                assert!((v + w).abs() <= 1e-12, "{v} vs {w}");
            }
            let mirrored = match a.mode() {
                ContactMode::Gap => ContactMode::Gap,
                ContactMode::Positive => ContactMode::Negative,
                ContactMode::Negative => ContactMode::Positive,
            };
            assert_eq!(b.mode(), mirrored);
        }
        assert!(a.edge_crossings() > 10);
        assert_eq!(a.edge_crossings(), b.edge_crossings());
    }

    #[test]
    fn two_plants_fed_the_same_profile_end_bit_identical() {
        let bits = |s: PlantState| [s.theta_m, s.theta_l, s.omega_m, s.omega_l].map(f64::to_bits);
        let mut a = plant(PlantParams::default(), IntegratorSettings::default());
        let mut b = a.clone();
        for &u in &sinusoid() {
            a.step(u);
            b.step(u);
            assert_eq!(bits(a.state()), bits(b.state()));
        }
        assert_eq!(a.edge_crossings(), b.edge_crossings());
    }

    #[test]
    fn invalid_settings_and_params_are_rejected_naming_the_value() {
        let p = PlantParams::default();
        let ok = IntegratorSettings::default();
        let message = |r: Result<Plant, PlantError>| r.expect_err("must be rejected").to_string();
        for period in [0.0, -1e-3, f64::NAN, f64::INFINITY, 2.0] {
            let err = Plant::new(p, ok, period).expect_err("bad period");
            assert!(matches!(err, PlantError::Period(v) if v.to_bits() == period.to_bits()));
        }
        assert!(message(Plant::new(p, ok, 0.0)).contains("period 0 s"));
        assert!(message(Plant::new(p, ok, f64::NAN)).contains("NaN"));
        let zero = IntegratorSettings { substeps: 0, ..ok };
        assert_eq!(Plant::new(p, zero, PERIOD).expect_err("0 substeps"), PlantError::Substeps(0));
        assert!(message(Plant::new(p, zero, PERIOD)).contains("substeps 0"));
        for tol in [0.0, -1e-12, f64::NAN] {
            let bad = IntegratorSettings { edge_tolerance_s: tol, ..ok };
            assert!(matches!(Plant::new(p, bad, PERIOD), Err(PlantError::Tolerance(_))));
        }
        let negative_backlash = PlantParams { a: -0.1, ..p };
        let err = Plant::new(negative_backlash, ok, PERIOD).expect_err("a < 0");
        assert!(
            matches!(&err, PlantError::Param(e) if e.name == "backlash_rad" && e.value == -0.1)
        );
        assert!(err.to_string().contains("backlash_rad") && err.to_string().contains("-0.1"));
    }

    #[test]
    fn positive_to_gap_to_negative_within_one_substep_matches_the_fine_solution() {
        // A 2 µrad gap crossed at 10 rad/s takes 0.2 µs, inside a single 1 ms substep.
        let p = PlantParams { a: 1e-6, ..PlantParams::default() };
        let start = PlantState { theta_m: p.a + 1e-8, theta_l: 0.0, omega_m: -5.0, omega_l: 5.0 };
        let one = IntegratorSettings { substeps: 1, ..Default::default() };
        let mut coarse = plant(p, one).with_state(start);
        let mut reference = plant(p, fine()).with_state(start);
        assert_eq!(coarse.mode(), ContactMode::Positive);
        coarse.step(0.0);
        reference.step(0.0);
        assert_eq!((coarse.mode(), coarse.edge_crossings()), (ContactMode::Negative, 2));
        assert_eq!(reference.edge_crossings(), 2);
        for _ in 0..4 {
            let (x, y) = (coarse.state(), reference.state());
            assert_relative_eq!(x.theta_m, y.theta_m, epsilon = 1e-12);
            assert_relative_eq!(x.theta_l, y.theta_l, epsilon = 1e-12);
            assert_relative_eq!(x.omega_m, y.omega_m, epsilon = 1e-9);
            assert_relative_eq!(x.omega_l, y.omega_l, epsilon = 1e-9);
            coarse.step(0.0);
            reference.step(0.0);
        }
        assert_eq!(coarse.mode(), ContactMode::Negative);
    }

    #[test]
    fn a_non_finite_torque_is_applied_as_zero() {
        let mut a = plant(PlantParams::default(), IntegratorSettings::default());
        let mut b = a.clone();
        for u in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            a.step(u);
            b.step(0.0);
        }
        assert_eq!(a.state(), b.state());
    }

    fn dry(fcm: f64, fcl: f64) -> Plant {
        plant(PlantParams { fcm, fcl, ..PlantParams::default() }, IntegratorSettings::default())
    }

    #[test]
    fn a_motor_held_below_its_coulomb_friction_does_not_move_at_all() {
        let mut p = dry(2.0, 0.0);
        for k in 0..2000 {
            p.step(if k % 2 == 0 { 1.99 } else { -1.5 });
            assert_eq!(p.state(), PlantState::default(), "tick {k}");
        }
    }

    #[test]
    fn above_its_friction_the_free_motor_accelerates_by_the_net_torque() {
        // In the gap the motor is a lone inertia: Jm ω̇ = (T − Fc) − cm ω from rest.
        let (t_m, fc) = (5.0, 2.0);
        let mut p = dry(fc, 1.0);
        let params = PlantParams::default();
        let rate = params.cm / params.jm;
        for k in 1..=40 {
            p.step(t_m);
            let t = k as f64 * PERIOD;
            let omega = (t_m - fc) / params.cm * (1.0 - (-rate * t).exp());
            let theta = (t_m - fc) / params.cm * (t - (1.0 - (-rate * t).exp()) / rate);
            let s = p.state();
            assert_relative_eq!(s.omega_m, omega, max_relative = 1e-9);
            assert_relative_eq!(s.theta_m, theta, max_relative = 1e-9);
            assert_eq!((s.theta_l, s.omega_l), (0.0, 0.0), "the load stays stuck in the gap");
        }
    }

    #[test]
    fn a_sliding_load_stops_when_the_closed_form_says_and_then_stays_exactly_at_rest() {
        // Jl ω̇ = −cl ω − Fc from ω0 (motor free, no torque): ω(t) = (ω0 + Fc/cl)e^(−cl t/Jl)
        // − Fc/cl, at rest at ts = (Jl/cl) ln(1 + cl ω0/Fc), after θ(ts) = Jl ω0/cl − Fc ts/cl.
        let params = PlantParams::default();
        let (omega0, fc) = (1.0, 1.0);
        let mut p =
            dry(0.0, fc).with_state(PlantState { omega_l: omega0, ..PlantState::default() });
        let ts = params.jl / params.cl * (1.0 + params.cl * omega0 / fc).ln();
        let travel = params.jl * omega0 / params.cl - fc * ts / params.cl;
        let ticks = (ts / PERIOD).ceil() as usize;
        for _ in 0..ticks {
            p.step(0.0);
        }
        let rest = p.state();
        assert_eq!(rest.omega_l, 0.0, "exactly at rest");
        assert_relative_eq!(rest.theta_l, travel, max_relative = 1e-9);
        assert_eq!(p.mode(), ContactMode::Gap);
        for _ in 0..500 {
            p.step(0.0);
            assert_eq!(p.state(), rest, "no creep, no chatter");
        }
    }

    #[test]
    fn a_load_stuck_behind_the_teeth_breaks_away_only_when_the_shaft_torque_exceeds_its_friction() {
        // From the first touch of the flank, the motor presses the load through the teeth
        // with a slow ramp: the load holds while the shaft torque is within its 3 N·m,
        // then moves.
        let touch = PlantState { theta_m: 0.1 + 1e-9, ..PlantState::default() };
        let mut p = dry(0.0, 3.0).with_state(touch);
        assert_eq!(p.mode(), ContactMode::Positive);
        let mut moved_at = None;
        for k in 0..3000 {
            let torque = 0.004 * k as f64;
            let before = p.state().theta_l;
            p.step(torque);
            if moved_at.is_none() && p.state().theta_l != before {
                moved_at = Some((k, p.shaft_torque()));
            }
            if moved_at.is_none() {
                assert!(p.shaft_torque() <= 3.0 + 1e-9, "tick {k}: {}", p.shaft_torque());
            }
        }
        let (k, shaft) = moved_at.expect("the load breaks away");
        assert!(shaft > 2.9, "it broke away at tick {k} with only {shaft} N·m on it");
    }

    #[test]
    fn with_coulomb_friction_the_mirrored_input_still_gives_the_negated_trajectory() {
        let (mut p, mut q) = (dry(1.5, 2.5), dry(1.5, 2.5));
        for (k, u) in sinusoid().into_iter().enumerate() {
            p.step(u);
            q.step(-u);
            let (a, b) = (p.state(), q.state());
            assert_eq!(
                [a.theta_m, a.theta_l, a.omega_m, a.omega_l],
                [-b.theta_m, -b.theta_l, -b.omega_m, -b.omega_l],
                "tick {k}"
            );
        }
        assert!(p.edge_crossings() > 20, "{} crossings", p.edge_crossings());
    }

    #[test]
    fn a_negative_coulomb_friction_is_rejected_naming_it() {
        let bad = PlantParams { fcl: -1.0, ..PlantParams::default() };
        let e = Plant::new(bad, IntegratorSettings::default(), PERIOD).unwrap_err().to_string();
        assert!(e.contains("coulomb_load_nm") && e.contains("-1"), "{e}");
    }
}
