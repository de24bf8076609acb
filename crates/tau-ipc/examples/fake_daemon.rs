//! A stand-in daemon for trying `tau-monitor` and the Python reader without `taud`: publishes synthetic
//! states at about 1 kHz (a TCP circling above a wall at z = 0.10 m, in contact below it) and answers
//! commands with the default limits. `cargo run -p tau-ipc --example fake_daemon -- INSTANCE` (its own instance, never `taud`); Ctrl-C stops.

use std::time::{Duration, Instant};

use tau_ipc::state::{PHASES, STATE_VERSION, flags};
use tau_ipc::{
    Command, CommandLimits, CommandSink, PhaseSummary, PublisherSettings, ServerSettings, ServiceNames, State,
    StateSource, publisher, server,
};

struct Synthetic {
    start: Instant,
    next: u64,
    window: Vec<u32>,
}

impl StateSource for Synthetic {
    fn pop(&mut self) -> Option<State> {
        if self.next > self.start.elapsed().as_millis() as u64 + 1 {
            return None;
        }
        let c = self.next;
        self.next += 1;
        let t = c as f64 * 1e-3;
        let z = 0.11 + 0.02 * (0.5 * t).sin();
        let penetration_m = (0.10 - z).max(0.0);
        let mut s = State { version: STATE_VERSION, cycle: c, t_ns: c * 1_000_000, ..Default::default() };
        s.mode = if penetration_m > 0.0 { 3 } else { 2 };
        s.flags = flags::FRESH | flags::CYCLE_FN_RAN | if penetration_m > 0.0 { flags::CONTACT } else { 0 };
        s.tcp_position_m = [0.14 + 0.01 * t.cos(), 0.01 * t.sin(), z];
        s.reference_position_m = [s.tcp_position_m[0], s.tcp_position_m[1], z.max(0.10)];
        s.penetration_m = penetration_m;
        s.force_n = [0.0, 0.0, 2000.0 * penetration_m];
        s.q_rad = std::array::from_fn(|j| 0.1 * (t + j as f64).sin());
        s.torque_nm = std::array::from_fn(|j| 0.2 * (t + j as f64).cos());
        s.torque_scale = 1.0;
        s.fk_iterations = 3;
        s.condition = 0.4;
        s.phase_ns = [3_000, 9_000, 1_000, 6_000, 2_000, 4_000, 25_000, 40_000 + (c % 17) as u32 * 1_000];
        self.window.push(s.phase_ns[6]);
        Some(s)
    }
    fn dropped(&self) -> u64 {
        0
    }
    fn take_phase_summaries(&mut self) -> [PhaseSummary; PHASES] {
        let n = self.window.len() as u64;
        let max = self.window.drain(..).max().unwrap_or(0);
        let mut out = [PhaseSummary::default(); PHASES];
        out[6] = PhaseSummary { count: n, p50_ns: 25_000, p99_ns: max, p999_ns: max, max_ns: max };
        out
    }
}

struct Log;

impl CommandSink for Log {
    fn push(&mut self, cmd: Command) -> bool {
        eprintln!("fake_daemon: would apply: {cmd}");
        true
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // A publisher replaces whatever services of its instance exist: never run this on a live daemon's.
    let instance = std::env::args().nth(1).filter(|i| i != tau_ipc::services::DEFAULT_INSTANCE).ok_or(
        "usage: fake_daemon INSTANCE, an instance name of its own (not the daemon's `taud`: a publisher creates its \
         services anew and would replace a running daemon's)",
    )?;
    let names = ServiceNames::new(&instance)?;
    let limits = CommandLimits {
        walls_max: 16,
        wall_point_m_min: [0.115, -0.025, -0.025],
        wall_point_m_max: [0.165, 0.025, 0.2],
        stiffness_scale_min: 0.1,
        stiffness_scale_max: 1.0,
    };
    let source = Synthetic { start: Instant::now(), next: 1, window: Vec::new() };
    let _publisher = publisher::spawn(source, PublisherSettings::new(names.clone()))?;
    let _server = server::spawn(Log, ServerSettings::new(names, limits, 1))?;
    eprintln!("fake_daemon: publishing {instance}/state; Ctrl-C stops");
    loop {
        std::thread::sleep(Duration::from_secs(1));
    }
}
