//! Fault injection, from the command line: `KIND[=VALUE]@FROM[+CYCLES]`, cycles counted in SYNCs received
//! (the first SYNC is cycle 1); without `+CYCLES` the fault lasts to the end.
//!
//! | kind | what the drives do |
//! |---|---|
//! | `drop` | do not answer the SYNC |
//! | `delay=MS` | answer MS milliseconds late |
//! | `repeat` | answer with the previous cycle's frames (old counter) instead of new ones |
//! | `stuck` | the encoders keep the counts of the cycle the fault started in (the counter advances) |
//! | `jump=COUNTS` | joint 1's encoder reads COUNTS counts off |
//! | `silent` | send nothing at all (no answers, no flood) |
//! | `flood=N` | send N junk frames (id 0x7FF, 8 bytes) after each answer |
//!
//! Not here: doing it (`drive.rs`).

use std::fmt;
use std::str::FromStr;

/// What a fault does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FaultKind {
    /// No answer.
    Drop,
    /// Answer late by this many seconds.
    Delay {
        /// Delay (s).
        delay_s: f64,
    },
    /// Answer with the previous answer.
    Repeat,
    /// Encoders frozen.
    Stuck,
    /// Joint 1 reads off by this many counts.
    Jump {
        /// Offset (counts).
        counts: i64,
    },
    /// Nothing at all.
    Silent,
    /// Junk frames after each answer.
    Flood {
        /// Frames per cycle.
        frames: u32,
    },
}

/// One fault and when it is active.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fault {
    /// What.
    pub kind: FaultKind,
    /// First cycle (1-based SYNC count).
    pub from_cycle: u64,
    /// Cycles it lasts (`None`: to the end).
    pub cycles: Option<u64>,
}

impl Fault {
    /// Whether the fault is active in `cycle`.
    pub fn active(&self, cycle: u64) -> bool {
        cycle >= self.from_cycle && self.cycles.is_none_or(|n| cycle < self.from_cycle + n)
    }
}

/// A `--fault` argument that does not parse: the argument and what is expected.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FaultSyntaxError {
    /// The argument.
    pub arg: String,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for FaultSyntaxError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "--fault `{}`: {}; expected KIND[=VALUE]@FROM[+CYCLES] with KIND one of drop, delay=MS, repeat, stuck, \
             jump=COUNTS, silent, flood=N (e.g. drop@500+20)",
            self.arg, self.message
        )
    }
}

impl std::error::Error for FaultSyntaxError {}

impl FromStr for Fault {
    type Err = FaultSyntaxError;

    fn from_str(arg: &str) -> Result<Fault, FaultSyntaxError> {
        let bad = |message: String| FaultSyntaxError { arg: arg.to_string(), message };
        let (what, when) = arg.split_once('@').ok_or_else(|| bad("no `@FROM`".into()))?;
        let (from, cycles) = match when.split_once('+') {
            Some((f, n)) => (f, Some(n)),
            None => (when, None),
        };
        let from_cycle: u64 = from.parse().map_err(|_| bad(format!("`{from}` is not a cycle number")))?;
        if from_cycle == 0 {
            return Err(bad("cycles count from 1".into()));
        }
        let cycles = match cycles {
            Some(n) => Some(
                n.parse::<u64>()
                    .ok()
                    .filter(|n| *n > 0)
                    .ok_or_else(|| bad(format!("`{n}` is not a positive cycle count")))?,
            ),
            None => None,
        };
        let (name, value) = match what.split_once('=') {
            Some((n, v)) => (n, Some(v)),
            None => (what, None),
        };
        let number = |v: Option<&str>| -> Result<f64, FaultSyntaxError> {
            let v = v.ok_or_else(|| bad(format!("`{name}` needs a value (`{name}=…`)")))?;
            v.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| bad(format!("`{v}` is not a number")))
        };
        let none = |v: Option<&str>| match v {
            Some(_) => Err(bad(format!("`{name}` takes no value"))),
            None => Ok(()),
        };
        let kind = match name {
            "drop" => none(value).map(|()| FaultKind::Drop)?,
            "repeat" => none(value).map(|()| FaultKind::Repeat)?,
            "stuck" => none(value).map(|()| FaultKind::Stuck)?,
            "silent" => none(value).map(|()| FaultKind::Silent)?,
            "delay" => {
                let ms = number(value)?;
                if !(ms > 0.0 && ms <= 1000.0) {
                    return Err(bad(format!("a delay of {ms} ms is outside (0, 1000]")));
                }
                FaultKind::Delay { delay_s: ms * 1e-3 }
            }
            "jump" => FaultKind::Jump { counts: number(value)? as i64 },
            "flood" => {
                let n = number(value)?;
                if !(1.0..=10_000.0).contains(&n) {
                    return Err(bad(format!("{n} frames per cycle is outside 1..=10000")));
                }
                FaultKind::Flood { frames: n as u32 }
            }
            other => return Err(bad(format!("unknown fault `{other}`"))),
        };
        Ok(Fault { kind, from_cycle, cycles })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_parse_with_their_window() {
        let cases = [
            ("drop@500+20", FaultKind::Drop, 500, Some(20)),
            ("delay=5@10", FaultKind::Delay { delay_s: 0.005 }, 10, None),
            ("jump=-400@3+1", FaultKind::Jump { counts: -400 }, 3, Some(1)),
            ("flood=200@1", FaultKind::Flood { frames: 200 }, 1, None),
            ("silent@7", FaultKind::Silent, 7, None),
        ];
        for (arg, kind, from_cycle, cycles) in cases {
            assert_eq!(arg.parse::<Fault>(), Ok(Fault { kind, from_cycle, cycles }), "{arg}");
        }
        let f: Fault = "stuck@10+5".parse().unwrap();
        assert!(!f.active(9) && f.active(10) && f.active(14) && !f.active(15));
    }

    #[test]
    fn bad_faults_say_what_is_wrong() {
        let cases = [
            ("drop", "no `@FROM`"),
            ("drop@0", "cycles count from 1"),
            ("drop@x", "`x` is not a cycle number"),
            ("drop@5+0", "`0` is not a positive cycle count"),
            ("drop=3@5", "`drop` takes no value"),
            ("delay@5", "`delay` needs a value"),
            ("delay=0@5", "outside (0, 1000]"),
            ("wobble@5", "unknown fault `wobble`"),
        ];
        for (arg, fragment) in cases {
            let e = arg.parse::<Fault>().unwrap_err().to_string();
            assert!(e.contains(fragment) && e.contains(arg) && e.contains("KIND[=VALUE]@FROM"), "{arg}: {e}");
        }
    }
}
