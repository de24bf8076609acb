//! `tau-hil-driver`: what the HIL tests run on the daemon's side of the bus until `taud` drives a CAN device
//! itself (then `taud --config <can config>` takes its place in the harness).
//!
//! - `conformance`: the `tau_device` conformance suite over `tau-can` against `tau-simdev` on the interface.
//! - `run`: a simple loop over `tau-can`: read (waiting for the SYNC's answer up to `--answer-timeout-ms`, since
//!   an emulated guest is not real time; not once faulted), the loop's own encoder fault detectors (`tau_loop::detect`), the hold
//!   law, write, SYNC, paced at the period. On the first fault: zero torque, disable, Fault until the end. The
//!   report (`key=value` lines) goes to `--report`.
//!
//! Not here: the daemon's safety chain, modes and control law (`taud`, `tau-loop`, `tau-law`).

#![allow(clippy::print_stdout, reason = "the verdict is this program's output")]

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use tau_device::{Device, EncoderSample, JOINTS, ReadStatus, conformance};
use tau_loop::detect::EncoderMonitor;
use tau_loop::{SafetyLimits, WorkspaceBox};
use tau_simdev::hold::Hold;

/// The HIL driver.
#[derive(Parser, Debug)]
#[command(name = "tau-hil-driver")]
struct Args {
    /// The `[device.can]` file.
    #[arg(long, global = true, default_value = "config/can-classic.toml")]
    can: PathBuf,
    /// Interface, overriding the file's.
    #[arg(long, global = true)]
    interface: Option<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the `Device` conformance suite.
    Conformance {
        /// Wait after each SYNC for its answer (ms).
        #[arg(long, default_value_t = 30)]
        settle_ms: u64,
    },
    /// Run the loop.
    Run {
        /// The device configuration (model for the gravity torques, torque limits).
        #[arg(long, default_value = "config/tau.toml")]
        config: PathBuf,
        /// Cycles to run.
        #[arg(long)]
        cycles: u64,
        /// How long a cycle waits for the answer to the previous SYNC (ms).
        #[arg(long, default_value_t = 20)]
        answer_timeout_ms: u64,
        /// Cycles without a fresh sample tolerated (one more is a fault).
        #[arg(long, default_value_t = 3)]
        stale_cycles_max: u32,
        /// Largest plausible joint-angle change per cycle (rad).
        #[arg(long, default_value_t = 0.02)]
        encoder_jump_rad_max: f64,
        /// Move the held position at this rate (rad/s, all joints), so that the encoders change every cycle.
        #[arg(long, default_value_t = 0.0)]
        drift_rad_per_s: f64,
        /// Where to write the report.
        #[arg(long)]
        report: PathBuf,
    },
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("tau-hil-driver: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<()> {
    let mut settings = tau_config::can::load_can(&args.can)?;
    if let Some(i) = args.interface {
        settings.interface = i;
    }
    match args.command {
        Command::Conformance { settle_ms } => {
            let open = || tau_can::open(&settings).unwrap_or_else(|e| panic!("opening {}: {e}", settings.interface));
            conformance::run_all(open, || std::thread::sleep(Duration::from_millis(settle_ms)));
            println!("tau-hil-driver: conformance OK on {}", settings.interface);
            Ok(())
        }
        Command::Run {
            config,
            cycles,
            answer_timeout_ms,
            stale_cycles_max,
            encoder_jump_rad_max,
            drift_rad_per_s,
            report,
        } => {
            let setup = tau_setup::Setup::load(&config)?;
            let gravity = setup.model.equilibrium_torques(&setup.model.home()).context("gravity torques at home")?;
            let torque_nm_max = setup.config.torque_nm_max;
            let period_s = settings.plan.spec().period_s;
            let limits = SafetyLimits {
                period_s,
                stale_cycles_max,
                encoder_jump_rad_max,
                joint_rad_min: [-std::f64::consts::PI; JOINTS],
                joint_rad_max: [std::f64::consts::PI; JOINTS],
                joint_velocity_rad_per_s_max: [50.0; JOINTS],
                tcp_velocity_m_per_s_max: f64::INFINITY,
                workspace: WorkspaceBox { center_m: [0.0; 3], half_extent_m: [f64::INFINITY; 3] },
                workspace_margin_m: 0.0,
                overruns_max: 1,
                overrun_window_cycles: 1,
                still_rad_per_s_max: 0.0,
                still_cycles: 0,
            };
            let mut hold = Hold::new(std::array::from_fn(|j| gravity[j]), torque_nm_max, period_s);
            let mut dev = tau_can::open(&settings).with_context(|| format!("opening {}", settings.interface))?;
            let mut monitor = EncoderMonitor::new();
            let mut sample = EncoderSample::default();
            let mut fault: Option<(u64, String)> = None;
            let (mut fresh, mut stale, mut max_torque) = (0u64, 0u64, [0.0f64; JOINTS]);
            // Runs of fresh samples whose angles equal the previous fresh sample's (a stuck encoder), seen here
            // without loss, where candump in the guest drops frames: the longest and the next.
            let (mut frozen, mut last_fresh_q) = (FrozenRuns::default(), None::<[f64; JOINTS]>);
            dev.enable().context("enable")?;
            let start = Instant::now();
            let period = Duration::from_secs_f64(period_s);
            let answer_timeout = Duration::from_millis(answer_timeout_ms);
            for cycle in 1..=cycles {
                let waited_from = Instant::now();
                let mut status = dev.read(&mut sample);
                while fault.is_none()
                    && cycle > 1
                    && status == Ok(ReadStatus::Stale)
                    && waited_from.elapsed() < answer_timeout
                {
                    std::thread::sleep(Duration::from_micros(200));
                    status = dev.read(&mut sample);
                }
                match status {
                    Ok(ReadStatus::Fresh) => {
                        fresh += 1;
                        frozen.push(last_fresh_q == Some(sample.q_rad));
                        last_fresh_q = Some(sample.q_rad);
                    }
                    _ => stale += 1,
                }
                let check = monitor.check(status, &sample, &limits);
                let mut cause = if fault.is_none() { check.fault.map(|c| c.to_string()) } else { None };
                if fault.is_none() && cause.is_none() {
                    hold.set_offset([drift_rad_per_s * cycle as f64 * period_s; JOINTS]);
                    let torques = hold.update(&sample.q_rad, check.fresh);
                    if let Err(e) = dev.write_torques(&torques) {
                        cause = Some(format!("device: {e}"));
                    }
                }
                if let Some(c) = cause {
                    fault = Some((cycle, c));
                    let _ = dev.write_torques(&[0.0; JOINTS]);
                    let _ = dev.disable();
                }
                for (m, t) in max_torque.iter_mut().zip(dev.commanded_torques_nm()) {
                    *m = m.max(t.abs());
                }
                if let Err(e) = dev.sync()
                    && fault.is_none()
                {
                    fault = Some((cycle, format!("device: {e}")));
                    let _ = dev.disable();
                }
                let due = start + period.mul_f64(cycle as f64);
                if let Some(rest) = due.checked_duration_since(Instant::now()) {
                    std::thread::sleep(rest);
                }
            }
            dev.disable().context("disable")?;
            let st = dev.stats();
            let mut text = String::new();
            let _ = writeln!(text, "cycles={cycles}");
            let _ = writeln!(text, "elapsed_s={:.3}", start.elapsed().as_secs_f64());
            let _ = writeln!(text, "mode={}", if fault.is_some() { "fault" } else { "running" });
            let _ = writeln!(text, "fault_cycle={}", fault.as_ref().map_or(0, |f| f.0));
            let _ = writeln!(text, "fault_cause={}", fault.as_ref().map_or("none", |f| f.1.as_str()));
            let _ = writeln!(text, "fresh={fresh}\nstale={stale}");
            let (longest, next) = frozen.finish();
            let _ = writeln!(text, "frozen_runs={longest},{next}");
            let _ = writeln!(text, "max_abs_torque_nm={}", join(&max_torque));
            let _ = writeln!(text, "torque_nm_max={}", join(&torque_nm_max));
            let _ = writeln!(
                text,
                "stats=samples:{} syncs_sent:{} torque_frames_sent:{} unknown_id:{} wrong_length:{} stale_frames:{} \
                 repeated_frames:{} ahead_frames:{} foreign_frames:{} skipped_samples:{} write_failures:{} \
                 read_bound_hits:{} error_frames:{}",
                st.samples,
                st.syncs_sent,
                st.torque_frames_sent,
                st.unknown_id,
                st.wrong_length,
                st.stale_frames,
                st.repeated_frames,
                st.ahead_frames,
                st.foreign_frames,
                st.skipped_samples,
                st.write_failures,
                st.read_bound_hits,
                st.error_frames
            );
            std::fs::write(&report, &text).with_context(|| format!("writing {}", report.display()))?;
            print!("{text}");
            Ok(())
        }
    }
}

fn join(xs: &[f64; JOINTS]) -> String {
    xs.iter().map(|x| format!("{x:.4}")).collect::<Vec<_>>().join(",")
}

/// The two longest runs of `push(true)` (a sample equal to the one before).
#[derive(Default)]
struct FrozenRuns {
    run: u64,
    longest: u64,
    next: u64,
}

impl FrozenRuns {
    fn push(&mut self, same: bool) {
        if same {
            self.run += 1;
        } else {
            self.close();
        }
    }

    fn close(&mut self) {
        let run = std::mem::take(&mut self.run);
        if run > self.longest {
            self.next = self.longest;
            self.longest = run;
        } else if run > self.next {
            self.next = run;
        }
    }

    fn finish(mut self) -> (u64, u64) {
        self.close();
        (self.longest, self.next)
    }
}

#[cfg(test)]
mod tests {
    use super::FrozenRuns;

    #[test]
    fn frozen_runs_are_the_two_longest_runs_of_repeats() {
        let mut f = FrozenRuns::default();
        // A moving device (no repeats), a run of 3, moving, a stuck encoder (49 repeats), moving, a run of 5 last.
        let pattern = [vec![false; 10], vec![true; 3], vec![false; 4], vec![true; 49], vec![false; 2], vec![true; 5]];
        for same in pattern.concat() {
            f.push(same);
        }
        assert_eq!(f.finish(), (49, 5));
        assert_eq!(FrozenRuns::default().finish(), (0, 0));
    }
}
