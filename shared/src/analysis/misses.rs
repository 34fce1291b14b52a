//! Deadline-miss patterns for the in-process simulator: replayed from the `events.csv` of
//! a real run, or generated in bursts from a seed, so that what a miss costs is
//! reproducible, testable and benchmarkable.

use std::collections::BTreeSet;

use crate::model::sensing::SplitMix64;

/// How an injected miss at a tick plays out (the plant's realtime semantics).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Miss {
    /// The first tick of a burst: it goes round the loop, and its command is dropped as
    /// late.
    Late,
    /// A later tick of the burst: the loop is stalled and never reads it.
    Stalled,
}

/// The ticks whose command misses its deadline.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MissPattern {
    ticks: BTreeSet<u64>,
}

/// Why a miss file cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MissFileError {
    /// The header has no `tick` column.
    #[error("{file}: line 1: no `tick` column in the header {header:?}")]
    NoTickColumn {
        /// The file.
        file: String,
        /// The header line.
        header: String,
    },
    /// A tick that is not a whole number ≥ 0.
    #[error("{file}: line {line}, column `tick`: {value:?} is not a tick (a whole number >= 0)")]
    BadTick {
        /// The file.
        file: String,
        /// 1-based line number.
        line: usize,
        /// The offending text.
        value: String,
    },
    /// A quoted cell that does not end on its line (an odd number of `"`).
    #[error("{file} line {line}: a quoted cell is not closed: {text:?}")]
    Unterminated {
        /// The file.
        file: String,
        /// 1-based line number.
        line: usize,
        /// The line, cut to 200 characters.
        text: String,
    },
    /// The file is empty.
    #[error("{file}: empty; expected a CSV header with a `tick` column")]
    Empty {
        /// The file.
        file: String,
    },
}

/// Bad generator settings.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MissGenError {
    /// Rate outside [0, 1).
    #[error("--miss-rate {0} is invalid: use a fraction of ticks in [0, 1)")]
    Rate(f64),
    /// Burst below 1.
    #[error("--miss-burst {0} is invalid: use a mean burst length >= 1 tick")]
    Burst(f64),
    /// A rate the bursts cannot reach: between two bursts at least one tick is met, so
    /// bursts of mean length b miss at most b/(b+1) of the ticks.
    #[error(
        "--miss-rate {rate} is out of reach with --miss-burst {burst}: bursts of mean length {burst} miss at most {max} of the ticks; use a rate up to {max} or longer bursts"
    )]
    Unreachable {
        /// The rate asked for.
        rate: f64,
        /// The mean burst length.
        burst: f64,
        /// burst / (burst + 1).
        max: f64,
    },
}

impl MissPattern {
    /// From an `events.csv` (`tick,kind,...`): the ticks of its `deadline_miss` rows; a
    /// file without a `kind` column is a plain list of ticks. `file` names it in errors.
    pub fn from_events_csv(text: &str, file: &str) -> Result<Self, MissFileError> {
        let mut lines = text.lines();
        let header = lines.next().ok_or_else(|| MissFileError::Empty { file: file.into() })?;
        let columns: Vec<&str> = header.split(',').map(str::trim).collect();
        let tick_at = columns.iter().position(|c| *c == "tick").ok_or_else(|| {
            MissFileError::NoTickColumn { file: file.into(), header: header.into() }
        })?;
        let kind_at = columns.iter().position(|c| *c == "kind");
        let mut ticks = BTreeSet::new();
        for (i, line) in lines.enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            // Records are one line each; `""` inside a quoted cell is a quote.
            if line.bytes().filter(|&b| b == b'"').count() % 2 == 1 {
                return Err(MissFileError::Unterminated {
                    file: file.into(),
                    line: i + 2,
                    text: line.chars().take(200).collect(),
                });
            }
            let fields: Vec<&str> = line.splitn(columns.len(), ',').collect();
            if kind_at.is_some_and(|k| fields.get(k).map(|f| f.trim()) != Some("deadline_miss")) {
                continue;
            }
            let value = fields.get(tick_at).map_or("", |f| f.trim());
            let tick = value.parse::<u64>().map_err(|_| MissFileError::BadTick {
                file: file.into(),
                line: i + 2,
                value: value.into(),
            })?;
            if tick > 0 {
                ticks.insert(tick);
            }
        }
        Ok(Self { ticks })
    }

    /// Bursts over `ticks` ticks: a two-state chain that misses a fraction `rate` of the
    /// ticks in bursts of mean length `burst` (geometric), from `seed`. Deterministic.
    pub fn generate(rate: f64, burst: f64, seed: u64, ticks: u64) -> Result<Self, MissGenError> {
        if !(rate.is_finite() && (0.0..1.0).contains(&rate)) {
            return Err(MissGenError::Rate(rate));
        }
        if !(burst.is_finite() && burst >= 1.0) {
            return Err(MissGenError::Burst(burst));
        }
        // Stationary miss fraction s/(s + 1/burst) = rate with s the start probability,
        // which is a probability only up to rate = burst/(burst + 1).
        let go_on = 1.0 - 1.0 / burst;
        let start = rate / (burst * (1.0 - rate));
        if start > 1.0 {
            return Err(MissGenError::Unreachable { rate, burst, max: burst / (burst + 1.0) });
        }
        let mut rng = SplitMix64::new(seed);
        let mut missing = false;
        let mut out = BTreeSet::new();
        for k in 1..ticks {
            missing = rng.unit() < if missing { go_on } else { start };
            if missing {
                out.insert(k);
            }
        }
        Ok(Self { ticks: out })
    }

    /// Whether tick k misses its deadline. Tick 0 never does (the plant waits for it).
    pub fn is_missed(&self, k: u64) -> bool {
        self.ticks.contains(&k)
    }

    /// What an injected miss does at tick k of a run of `ticks` ticks, if one is there.
    /// The last tick never misses: it ends the run. The simulator and plant-proc both ask
    /// this, so a lockstep replay is the simulator's bit for bit.
    pub fn at(&self, k: u64, ticks: u64) -> Option<Miss> {
        if k + 1 >= ticks || !self.is_missed(k) {
            None
        } else if self.is_missed(k - 1) {
            Some(Miss::Stalled)
        } else {
            Some(Miss::Late)
        }
    }

    /// Number of missed ticks.
    pub fn len(&self) -> usize {
        self.ticks.len()
    }

    /// Whether nothing misses.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The longest run of consecutive missed ticks.
    pub fn longest_burst(&self) -> u64 {
        let (mut best, mut run, mut prev) = (0, 0, None::<u64>);
        for &k in &self.ticks {
            run = if prev.is_some_and(|p| p + 1 == k) { run + 1 } else { 1 };
            best = best.max(run);
            prev = Some(k);
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_deadline_misses_of_an_events_file_are_read_and_nothing_else() {
        let csv = "tick,kind,detail\n12,deadline_miss,no actuator command by the deadline; holding\n\
                   12,mode,contact -> accelerate\n13,deadline_miss,held, with a comma\n40,swap,x\n";
        let p = MissPattern::from_events_csv(csv, "e.csv").unwrap();
        assert_eq!(p.len(), 2);
        assert!(p.is_missed(12) && p.is_missed(13) && !p.is_missed(40));
        assert_eq!(p.longest_burst(), 2);
        // A plain list of ticks.
        let p = MissPattern::from_events_csv("tick\n5\n6\n7\n9\n", "t.csv").unwrap();
        assert_eq!((p.len(), p.longest_burst()), (4, 3));
    }

    #[test]
    fn a_miss_file_without_a_tick_column_or_with_a_bad_tick_names_file_line_and_column() {
        let e = MissPattern::from_events_csv("time,kind\n1,deadline_miss\n", "a.csv").unwrap_err();
        assert!(e.to_string().contains("a.csv: line 1: no `tick` column"), "{e}");
        let e =
            MissPattern::from_events_csv("tick,kind\n3,deadline_miss\nx1,deadline_miss\n", "b.csv")
                .unwrap_err();
        assert!(e.to_string().contains("b.csv: line 3, column `tick`: \"x1\""), "{e}");
        let e = MissPattern::from_events_csv("tick\n-4\n", "c.csv").unwrap_err();
        assert!(e.to_string().contains("\"-4\""), "{e}");
        assert!(MissPattern::from_events_csv("", "d.csv").is_err());
    }

    #[test]
    fn generated_bursts_have_the_asked_rate_and_mean_length_and_repeat_with_the_seed() {
        let p = MissPattern::generate(0.01, 10.0, 7, 1_000_000).unwrap();
        let rate = p.len() as f64 / 1e6;
        assert!((rate - 0.01).abs() < 0.002, "rate {rate}");
        let ticks: Vec<u64> = p.ticks.iter().copied().collect();
        let bursts = 1 + ticks.windows(2).filter(|w| w[1] != w[0] + 1).count();
        let mean = ticks.len() as f64 / bursts as f64;
        assert!((mean - 10.0).abs() < 1.5, "mean burst {mean}");
        assert_eq!(p, MissPattern::generate(0.01, 10.0, 7, 1_000_000).unwrap());
        assert_ne!(p, MissPattern::generate(0.01, 10.0, 8, 1_000_000).unwrap());
        assert!(MissPattern::generate(0.0, 1.0, 1, 1000).unwrap().is_empty());
    }

    #[test]
    fn a_negative_or_impossible_rate_or_burst_is_refused_naming_it() {
        assert_eq!(MissPattern::generate(-0.1, 5.0, 0, 10), Err(MissGenError::Rate(-0.1)));
        assert_eq!(MissPattern::generate(1.0, 5.0, 0, 10), Err(MissGenError::Rate(1.0)));
        assert_eq!(MissPattern::generate(0.1, 0.5, 0, 10), Err(MissGenError::Burst(0.5)));
        assert!(MissGenError::Burst(-3.0).to_string().contains("-3"));
    }
}
