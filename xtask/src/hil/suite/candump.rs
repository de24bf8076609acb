//! Reading a `candump -L` log of the bus: its frames ([`Log`]), decoded with the test's CAN plan into what the
//! checks count: cycles and their worst-case bus time, torques (last, largest, after a fault), frozen encoder
//! counts, and each SYNC's answer latency.
//!
//! Not here: the verdicts (`check_*`), running candump (`guest/lib.sh`).

use tau_protocol::{Message, Plan};

/// SYNCs that must follow the zero torques of a fault in the log.
const AFTER_FAULT_SYNCS_MIN: usize = 20;

/// One frame of a `candump -L` log.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Logged {
    pub(super) t_s: f64,
    pub(super) id: u32,
    pub(super) extended: bool,
    pub(super) fd: bool,
    pub(super) data: Vec<u8>,
}

/// A parsed `candump -L` log (error frames and unparsable lines skipped).
pub(super) struct Log {
    pub(super) frames: Vec<Logged>,
}

impl Log {
    pub(super) fn parse(text: &str) -> Log {
        Log { frames: text.lines().filter_map(parse_candump_line).collect() }
    }
}

/// `(1797175470.832850) vcan0 123#0102` or `… 123##5AABB` (FD: flags nibble, then data).
fn parse_candump_line(line: &str) -> Option<Logged> {
    let mut words = line.split_whitespace();
    let t_s = words.next()?.trim_start_matches('(').trim_end_matches(')').parse().ok()?;
    let _iface = words.next()?;
    let frame = words.next()?;
    let (id, fd, data) = if let Some((id, rest)) = frame.split_once("##") {
        (id, true, rest.get(1..)?)
    } else {
        let (id, data) = frame.split_once('#')?;
        (id, false, data)
    };
    let extended = id.len() == 8;
    let id = u32::from_str_radix(id, 16).ok()?;
    if id & 0x2000_0000 != 0 || data.starts_with('R') {
        return None; // error or remote frame
    }
    let data =
        (0..data.len() / 2).map(|i| u8::from_str_radix(&data[2 * i..2 * i + 2], 16)).collect::<Result<_, _>>().ok()?;
    Some(Logged { t_s, id: id & 0x1FFF_FFFF, extended, fd, data })
}

/// What the log says about the bus load.
pub(super) struct LoggedLoad {
    pub(super) cycles: usize,
    pub(super) frames_per_cycle_mode: usize,
    pub(super) cycles_at_mode: usize,
    pub(super) worst_case_cycle_s: f64,
    pub(super) cycles_per_s: f64,
}

/// Groups the plan's frames into cycles (each starting at a SYNC) and evaluates the most common cycle with the
/// plan's worst-case frame times.
pub(super) fn bus_load_from_log(log: &Log, plan: &Plan) -> Result<LoggedLoad, String> {
    let mut cycles: Vec<Vec<&Logged>> = Vec::new();
    for f in &log.frames {
        match plan.decode(f.id, f.extended, f.fd, &f.data) {
            Ok(Message::Sync { .. }) => cycles.push(vec![f]),
            Ok(_) => {
                if let Some(c) = cycles.last_mut() {
                    c.push(f);
                }
            }
            Err(_) => {}
        }
    }
    // The SYNC starts the drives' answer; the daemon's torque frames of the next cycle precede the next SYNC, so a
    // cycle in the log is SYNC, encoder answers, next torques: the same frames as the plan's cycle.
    let full: Vec<&Vec<&Logged>> = cycles.iter().skip(1).collect();
    if full.len() < 10 {
        return Err(format!("only {} cycles in the log", full.len()));
    }
    let mut counts = std::collections::BTreeMap::new();
    for c in &full {
        *counts.entry(c.len()).or_insert(0usize) += 1;
    }
    let (&mode, &at_mode) = counts.iter().max_by_key(|(_, n)| **n).ok_or("no cycles")?;
    let typical = full.iter().find(|c| c.len() == mode).ok_or("no cycle")?;
    let worst: f64 = typical.iter().map(|f| plan.frame_time_s(f.data.len() as u8, f.fd)).sum();
    let span_s = full.last().and_then(|c| c.first()).map(|l| l.t_s).unwrap_or(0.0)
        - full.first().and_then(|c| c.first()).map(|l| l.t_s).unwrap_or(0.0);
    Ok(LoggedLoad {
        cycles: full.len(),
        frames_per_cycle_mode: mode,
        cycles_at_mode: at_mode,
        worst_case_cycle_s: worst,
        cycles_per_s: if span_s > 0.0 { (full.len() - 1) as f64 / span_s } else { 0.0 },
    })
}

/// Writes the torques (N·m) a torque frame carries into their joints' slots.
pub(super) fn torques_of(plan: &Plan, fields: &tau_protocol::Fields, out: &mut [f64; 6]) {
    for (j, (slot, axis)) in out.iter_mut().zip(plan.axes()).enumerate() {
        if fields.axis_mask & (1 << j) != 0 {
            *slot = axis.units_to_nm(fields.raw[j]);
        }
    }
}

/// The torques of the last torque frame set on the bus.
pub(super) fn last_torque_set(log: &Log, plan: &Plan) -> Option<[f64; 6]> {
    let mut last = None;
    let mut t = [0.0; 6];
    for f in &log.frames {
        if let Ok(Message::Torque(fields)) = plan.decode(f.id, f.extended, f.fd, &f.data) {
            torques_of(plan, &fields, &mut t);
            last = Some(t);
        }
    }
    last
}

/// After a fault: the last torque frames on the bus are zero, none follow them, and SYNCs go on. Returns the
/// SYNCs after the last torque frame.
pub(super) fn torques_after_fault(log: &Log, plan: &Plan) -> Result<usize, String> {
    let last = last_torque_set(log, plan).ok_or("no torque frames in the log")?;
    if last.iter().any(|t| *t != 0.0) {
        return Err(format!("the last torques on the bus are {last:?}, not zero"));
    }
    let last_torque_index = log
        .frames
        .iter()
        .rposition(|f| matches!(plan.decode(f.id, f.extended, f.fd, &f.data), Ok(Message::Torque(_))))
        .unwrap_or(0);
    let syncs = log.frames[last_torque_index..]
        .iter()
        .filter(|f| matches!(plan.decode(f.id, f.extended, f.fd, &f.data), Ok(Message::Sync { .. })))
        .count();
    // candump in the emulated guest drops frames when the loop runs unthrottled after a fault, so only the order
    // is checked strictly: zero torques last, then SYNCs (the loop went on), no torque frame after them.
    if syncs < AFTER_FAULT_SYNCS_MIN {
        return Err(format!("only {syncs} SYNCs after the zero torques: the loop did not go on"));
    }
    Ok(syncs)
}

/// The two longest runs of encoder answers (frame 1) whose counts equal the previous logged answer's while the
/// counter advanced, in answers: the counter's advance over the run, not the number of logged frames, since
/// candump in the slow guest drops frames (44 % of the encoder frames in one loaded run), which a count of logged
/// frames would take for a shorter run.
pub(super) fn frozen_runs(log: &Log, plan: &Plan) -> (usize, usize) {
    let (mut longest, mut second, mut run) = (0, 0, 0);
    let mut previous: Option<(u8, [i64; 6])> = None;
    let mut close = |run: usize| {
        if run > longest {
            second = longest;
            longest = run;
        } else if run > second {
            second = run;
        }
    };
    for f in &log.frames {
        if let Ok(Message::Encoder(e)) = plan.decode(f.id, f.extended, f.fd, &f.data)
            && e.frame == 0
        {
            if let Some((c, raw)) = previous
                && c != e.counter
                && raw == e.raw
            {
                // The counter rolls over at 2^counter_bits.
                let modulus = 1u16 << e.counter_bits;
                run += usize::from((u16::from(e.counter) + modulus - u16::from(c)) % modulus);
            } else {
                close(run);
                run = 0;
            }
            previous = Some((e.counter, e.raw));
        }
    }
    close(run);
    (longest, second)
}

/// The largest |torque| per joint (N·m) over every torque frame of the log, and how many frames there were.
pub(super) fn bus_torque_max(log: &Log, plan: &Plan) -> ([f64; 6], usize) {
    let (mut max, mut n) = ([0.0f64; 6], 0);
    for f in &log.frames {
        if let Ok(Message::Torque(fields)) = plan.decode(f.id, f.extended, f.fd, &f.data) {
            let mut nm = [0.0; 6];
            torques_of(plan, &fields, &mut nm);
            n += 1;
            for (m, x) in max.iter_mut().zip(nm) {
                *m = m.max(x.abs());
            }
        }
    }
    (max, n)
}

/// For every SYNC answered in the log: the time (s) from the SYNC to its first encoder frame (the one carrying
/// its counter), in log order. A SYNC not answered before the next one counts as not answered.
pub(super) fn answer_latencies_s(log: &Log, plan: &Plan) -> (Vec<f64>, usize) {
    let (mut out, mut unanswered) = (Vec::new(), 0);
    let mut pending: Option<(f64, u8)> = None;
    for f in &log.frames {
        match plan.decode(f.id, f.extended, f.fd, &f.data) {
            Ok(Message::Sync { counter }) => {
                unanswered += usize::from(pending.is_some());
                pending = Some((f.t_s, counter));
            }
            Ok(Message::Encoder(e)) if e.frame == 0 => {
                let mask = u8::try_from((1u16 << e.counter_bits) - 1).unwrap_or(u8::MAX);
                if let Some((t, c)) = pending
                    && c & mask == e.counter
                {
                    out.push(f.t_s - t);
                    pending = None;
                }
            }
            _ => {}
        }
    }
    (out, unanswered)
}

/// The `q` quantile of `v` (sorted in place; 0 when empty).
pub(super) fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { 0.0 } else { v[((v.len() as f64 * q).ceil() as usize).clamp(1, v.len()) - 1] }
}

#[cfg(test)]
mod tests {
    use std::fmt::Write as _;

    use tau_protocol::CanSettings;

    use super::super::workspace_root;
    use super::*;

    fn classic() -> CanSettings {
        tau_config::can::load_can(&workspace_root().join("config/can-classic.toml")).unwrap()
    }

    /// A synthetic log of `n` cycles as the kernel logs them: SYNC, two encoder answers, two torque frames.
    fn log_of(plan: &Plan, n: usize, torque_nm: f64) -> String {
        let mut s = String::new();
        let mut frames = [tau_protocol::Frame::empty(0, 0, false); 6];
        for i in 0..n {
            let c = i as u8;
            let t = i as f64 * 1e-3;
            let line = |s: &mut String, f: &tau_protocol::Frame, dt: f64| {
                let _ = writeln!(s, "({:.6}) vcan0 {f:?}", t + dt);
            };
            line(&mut s, &plan.sync_frame(c), 0.0);
            plan.encode_encoders(&[0.1 * i as f64; 6], c, &mut frames);
            line(&mut s, &frames[0], 1e-4);
            line(&mut s, &frames[1], 1e-4);
            plan.encode_torques(&[torque_nm; 6], c.wrapping_add(1), &mut frames);
            line(&mut s, &frames[0], 5e-4);
            line(&mut s, &frames[1], 5e-4);
        }
        s
    }

    #[test]
    fn candump_lines_parse_classic_fd_and_extended() {
        let l = parse_candump_line("(1797175470.832850) vcan0 123#0102").unwrap();
        assert_eq!((l.id, l.extended, l.fd, l.data.clone()), (0x123, false, false, vec![1, 2]));
        let l = parse_candump_line("(1.5) vcan0 1ABCDE00##5AABB").unwrap();
        assert_eq!((l.id, l.extended, l.fd, l.data), (0x1ABCDE00, true, true, vec![0xAA, 0xBB]));
        assert!(parse_candump_line("(1.5) vcan0 20000080#0000000000000000").is_none(), "error frame");
        assert!(parse_candump_line("(1.5) vcan0 123#R").is_none(), "remote frame");
        assert!(parse_candump_line("garbage").is_none());
    }

    #[test]
    fn the_bus_load_of_a_log_matches_the_plan_and_a_missing_frame_shows() {
        let s = classic();
        let log = Log::parse(&log_of(&s.plan, 50, 0.1));
        let load = bus_load_from_log(&log, &s.plan).unwrap();
        assert_eq!((load.frames_per_cycle_mode, load.cycles), (5, 49));
        assert!((load.worst_case_cycle_s - 585e-6).abs() < 1e-12);
        assert!((load.cycles_per_s - 1000.0).abs() < 1e-6);
        // Every torque frame 2 missing: 4 frames per cycle, not the plan's 5.
        let text: String =
            log_of(&s.plan, 50, 0.1).lines().filter(|l| !l.contains(" 202#")).map(|l| format!("{l}\n")).collect();
        assert_eq!(bus_load_from_log(&Log::parse(&text), &s.plan).unwrap().frames_per_cycle_mode, 4);
    }

    #[test]
    fn zero_torques_after_a_fault_are_found_and_nonzero_ones_fail() {
        let s = classic();
        let mut text = log_of(&s.plan, 50, 0.2);
        text.push_str(&log_of(&s.plan, 1, 0.0));
        for i in 0..150 {
            let _ = writeln!(text, "(9.{i:06}) vcan0 {:?}", s.plan.sync_frame(i as u8));
        }
        assert_eq!(torques_after_fault(&Log::parse(&text), &s.plan), Ok(150));
        let short: String = text.lines().take(50 * 5 + 5 + 10).map(|l| format!("{l}\n")).collect();
        assert!(torques_after_fault(&Log::parse(&short), &s.plan).unwrap_err().contains("did not go on"));
        let still_on = log_of(&s.plan, 50, 0.2);
        assert!(torques_after_fault(&Log::parse(&still_on), &s.plan).unwrap_err().contains("not zero"));
    }

    #[test]
    fn a_frozen_encoder_is_one_long_run() {
        let s = classic();
        let mut frames = [tau_protocol::Frame::empty(0, 0, false); 6];
        let mut text = String::new();
        for i in 0..200u32 {
            let q = if (100..150).contains(&i) { 0.1 } else { 1e-3 * f64::from(i) };
            s.plan.encode_encoders(&[q; 6], i as u8, &mut frames);
            let _ = writeln!(text, "(1.{i:06}) vcan0 {:?}", frames[0]);
        }
        assert_eq!(frozen_runs(&Log::parse(&text), &s.plan), (49, 0));
        // candump dropping frames (every third, and ten in a row inside the run) shortens it only at its edge: the
        // first frozen answer (100) is among the dropped, so the run counts from 101.
        let dropped: String = text
            .lines()
            .enumerate()
            .filter(|(i, _)| i % 3 != 1 && !(120..130).contains(i))
            .map(|(_, l)| format!("{l}\n"))
            .collect();
        assert_eq!(frozen_runs(&Log::parse(&dropped), &s.plan), (48, 0));
    }

    #[test]
    fn answer_latencies_pair_each_sync_with_its_counter() {
        let s = classic();
        // 50 cycles: answers 0.1 ms after their SYNC.
        let log = Log::parse(&log_of(&s.plan, 50, 0.1));
        let (mut lat, unanswered) = answer_latencies_s(&log, &s.plan);
        assert_eq!((lat.len(), unanswered), (50, 0));
        assert!((quantile(&mut lat, 1.0) - 1e-4).abs() < 1e-9);
        // Without the encoder frames of cycle 10 (counter 10): that SYNC is unanswered.
        let text: String = log_of(&s.plan, 50, 0.1)
            .lines()
            .enumerate()
            .filter(|(i, _)| !(i / 5 == 10 && (1..=2).contains(&(i % 5))))
            .map(|(_, l)| format!("{l}\n"))
            .collect();
        let (lat, unanswered) = answer_latencies_s(&Log::parse(&text), &s.plan);
        assert_eq!((lat.len(), unanswered), (49, 1));
    }
}
