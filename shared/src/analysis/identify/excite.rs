//! The excitation `lashctl identify` runs against a drive: a slow back-and-forth of the
//! motor that sweeps the gap in both directions (free motion of the motor in between, both
//! flanks pressed while the load is driven), with a random binary torque on top for the
//! contact resonance, the inertias and the delay; a rest at each end for the noise.
//!
//! It is a pure state machine: readings in, a torque out, so the in-process tests and the
//! online command run the same code. It never commands more than the torque bound, and it
//! stops (torque zero and the reason) when the load leaves its travel window or a body
//! exceeds the speed bound: a drive that runs away ends at rest, not at the stops.

use crate::model::sensing::SplitMix64;

/// What the excitation may do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExciteSpec {
    /// Ts, s.
    pub period_s: f64,
    /// The largest torque it commands, N·m.
    pub torque_nm: f64,
    /// Loop time it runs, s.
    pub duration_s: f64,
    /// Half-width of the window the load must stay in around where it started, rad.
    pub travel_rad: f64,
    /// Speed neither body may exceed, rad/s.
    pub max_speed_rad_s: f64,
    /// Seed of the random binary torque.
    pub seed: u64,
}

impl Default for ExciteSpec {
    /// 20 s at 1 kHz within 20 N·m, ±3 rad and 20 rad/s.
    fn default() -> Self {
        Self {
            period_s: 0.001,
            torque_nm: 20.0,
            duration_s: 20.0,
            travel_rad: 3.0,
            max_speed_rad_s: 20.0,
            seed: 1,
        }
    }
}

/// Why the excitation stopped the drive.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Runaway {
    /// The load left its window.
    #[error(
        "the load reached {theta:.3} rad, outside the --travel window ±{travel} rad around its start {start:.3} rad"
    )]
    Travel {
        /// Where it was.
        theta: f64,
        /// Where it started.
        start: f64,
        /// The window's half-width.
        travel: f64,
    },
    /// A body went faster than the bound.
    #[error("the {body} reached {speed:.2} rad/s, above the bound of {bound} rad/s")]
    Speed {
        /// "motor" or "load".
        body: &'static str,
        /// Its speed.
        speed: f64,
        /// The bound.
        bound: f64,
    },
    /// The motor did not move under the excitation.
    #[error(
        "the motor encoder moved {moved:.2e} rad in the first second of excitation: is the torque reaching the drive?"
    )]
    Still {
        /// How far it moved.
        moved: f64,
    },
}

/// The rest at each end, s.
const REST_S: f64 = 0.3;
/// The reference's frequency per 4 s segment, Hz, and the random torque's share of the
/// bound in it: different speeds separate viscous from dry friction, quiet segments show
/// the flanks and the friction without the resonance.
const SEGMENTS: [(f64, f64); 5] = [(0.25, 0.3), (0.5, 0.1), (0.8, 0.3), (0.4, 0.0), (0.6, 0.2)];
const SEGMENT_S: f64 = 4.0;
/// Ticks over which the speed is estimated.
const SPEED_SPAN: usize = 4;

/// The excitation's state.
#[derive(Debug, Clone)]
pub struct Excitation {
    spec: ExciteSpec,
    rng: SplitMix64,
    start: Option<[f64; 2]>,
    recent: [[f64; 2]; SPEED_SPAN + 1],
    phase: f64,
    binary: f64,
    hold: u32,
    ticks: u64,
    /// The farthest the motor has moved from its start, rad.
    moved: f64,
}

impl Excitation {
    /// The excitation of `spec`, before its first tick.
    pub fn new(spec: ExciteSpec) -> Self {
        Self {
            spec,
            rng: SplitMix64::new(spec.seed),
            start: None,
            recent: [[0.0; 2]; SPEED_SPAN + 1],
            phase: 0.0,
            binary: 0.0,
            hold: 0,
            ticks: (spec.duration_s / spec.period_s).round() as u64,
            moved: 0.0,
        }
    }

    /// Ticks it runs.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The torque for tick `k` (0, 1, … in order) from the readings of sample k: `None`
    /// once the run is over, an error (the caller commands zero) when the drive left its
    /// bounds.
    pub fn command(&mut self, k: u64, theta_m: f64, theta_l: f64) -> Result<Option<f64>, Runaway> {
        if k >= self.ticks {
            return Ok(None);
        }
        let start = *self.start.get_or_insert([theta_m, theta_l]);
        if k == 0 {
            self.recent = [[theta_m, theta_l]; SPEED_SPAN + 1];
        }
        self.recent.rotate_left(1);
        self.recent[SPEED_SPAN] = [theta_m, theta_l];
        let ts = self.spec.period_s;
        let span = SPEED_SPAN as f64 * ts;
        let speed = [0, 1].map(|b| (self.recent[SPEED_SPAN][b] - self.recent[0][b]) / span);
        self.moved = self.moved.max((theta_m - start[0]).abs());
        self.guard(start, theta_l, speed, k)?;
        let t = k as f64 * ts;
        let end = self.ticks as f64 * ts;
        if t < REST_S || t >= end - 0.1 {
            return Ok(Some(0.0));
        }
        let tau = self.spec.torque_nm;
        // The motor follows θref = θm0 + A sin φ by PD: stiff enough to drag the load,
        // soft enough for any delay of a few ticks.
        let amplitude = (0.4 * self.spec.travel_rad).min(1.5);
        let kp = 1.2 * tau;
        let kd = 0.1 * kp;
        let settling = t >= end - REST_S;
        let seg = (((t - REST_S) / SEGMENT_S) as usize) % SEGMENTS.len();
        let (freq, share) = SEGMENTS[seg];
        if !settling {
            self.phase += 2.0 * std::f64::consts::PI * freq * ts;
        }
        let reference = start[0] + amplitude * self.phase.sin();
        let pd = (kp * (reference - theta_m) - kd * speed[0]).clamp(-0.6 * tau, 0.6 * tau);
        let binary = if settling { 0.0 } else { self.binary_torque(share * tau) };
        Ok(Some((pd + binary).clamp(-tau, tau)))
    }

    /// A random telegraph of ±`amplitude`, each level held 1–8 ticks.
    fn binary_torque(&mut self, amplitude: f64) -> f64 {
        if self.hold == 0 {
            self.binary = if self.rng.unit() < 0.5 { -1.0 } else { 1.0 };
            self.hold = 1 + (self.rng.unit() * 8.0) as u32;
        }
        self.hold -= 1;
        self.binary * amplitude
    }

    fn guard(&self, start: [f64; 2], theta_l: f64, speed: [f64; 2], k: u64) -> Result<(), Runaway> {
        let travel = self.spec.travel_rad;
        if (theta_l - start[1]).abs() > travel {
            return Err(Runaway::Travel { theta: theta_l, start: start[1], travel });
        }
        for (b, body) in ["motor", "load"].into_iter().enumerate() {
            if speed[b].abs() > self.spec.max_speed_rad_s {
                return Err(Runaway::Speed {
                    body,
                    speed: speed[b],
                    bound: self.spec.max_speed_rad_s,
                });
            }
        }
        let one_second = ((REST_S + 1.0) / self.spec.period_s) as u64;
        if k == one_second && self.moved < 1e-3 {
            return Err(Runaway::Still { moved: self.moved });
        }
        Ok(())
    }
}
