//! One cycle of the loop, composed: read → detectors → cycle function (FK → collide → IK → control, supplied
//! by the caller) → output checks → mode transitions → soft-started clamp → write → sync → telemetry.
//! [`LoopCore`] owns all the state the cycle needs, allocated in [`LoopCore::new`]; [`LoopCore::cycle`]
//! allocates nothing, takes no lock, logs nothing and has no unbounded loop.
//!
//! **Plug-in point.** [`CycleFn`] is where FK, collision, IK and the control law go. It gets the sample and the
//! telemetry (pre-filled with cycle, mode, q, q̇ and `rearm`), fills the *(cycle function)* fields of
//! [`Telemetry`], may mark phase boundaries on the [`Lap`], and returns the torques it asks for. A plain
//! closure `FnMut(&EncoderSample, &mut Telemetry) -> [f64; 6]` is a `CycleFn` (all its time counts as
//! `control`).
//!
//! Not here: sleeping and the deadline grid (`driver.rs`, `schedule.rs`), threads and signals (`taud`).

use tau_device::{Device, EncoderSample, JOINTS};

use crate::detect::{EncoderMonitor, OverrunMonitor, SafetyLimits, StillDetector, check_outputs};
use crate::torque::{SoftStart, clamp};
use crate::{Clock, Event, FaultCause, Mode, Phase, Telemetry, Timing, transition};

/// Everything the cycle is configured with (validated before the first cycle).
#[derive(Clone, Debug, PartialEq)]
pub struct LoopSettings {
    /// Loop period (ns).
    pub period_ns: u64,
    /// Per-joint torque limits at full scale (N·m).
    pub torque_nm_max: [f64; JOINTS],
    /// Soft-start duration of the torque limits after each arming (ns), measured on the cycles' deadlines (not the
    /// clock read at the start of the cycle), so a replay of the same inputs ramps bit for bit alike.
    pub soft_start_ns: u64,
    /// The shortest soft start of every arming but an automatic first one (ns): arming by command
    /// ([`Commands::arm`], IPC "output on") or automatically after a cleared fault ramps over
    /// `max(soft_start_ns, rearm_soft_start_ns_min)`, so that no command steps the torque even with
    /// `soft_start_ns = 0` (docs/rendering.md, "Commands at run time"). The first arming of a run, when automatic,
    /// ramps over `soft_start_ns` alone (a simulated device that starts at rest, held at once).
    pub rearm_soft_start_ns_min: u64,
    /// Arm by itself once the loop is in `Ready` (at start and after a cleared fault) and the device has been
    /// still for `safety.still_cycles` cycles, the same check a clear needs (otherwise wait for [`Commands::arm`],
    /// which arms after one `Ready` cycle whatever the motion: an explicit request is the user's decision).
    pub auto_arm: bool,
    /// Only to replay recordings made before automatic arming waited for the stillness check (their header says
    /// so): `auto_arm` then arms one `Ready` cycle after `Ready` whatever the motion. `false` everywhere else.
    pub auto_arm_without_stillness: bool,
    /// Detector thresholds.
    pub safety: SafetyLimits,
}

/// Requests from outside the loop, taken once per cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Commands {
    /// Arm (Ready → Free).
    pub arm: bool,
    /// Clear a fault (honoured only with a still device).
    pub clear: bool,
    /// Shut down (→ SafeStop).
    pub shutdown: bool,
    /// Stop now: zero torque, disable, leave the loop without a further cycle (second signal).
    pub force: bool,
    /// Output off (Free/Contact → Ready, torque zero); latched until the next `arm`, so `auto_arm` does not
    /// re-arm by itself.
    pub disarm: bool,
}

/// What the driver tells the cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CycleInput {
    /// This cycle's deadline (ns).
    pub deadline_ns: u64,
    /// Wake-up latency of this cycle (ns).
    pub wakeup_ns: u64,
    /// The previous cycle overran.
    pub overran: bool,
    /// Deadline overruns since start.
    pub overruns: u64,
    /// Requests taken this cycle.
    pub commands: Commands,
}

/// Phase marks inside the cycle function: `mark(p)` charges the time since the previous mark (or since the
/// read) to `p`. Only `Fk`, `Collide`, `Ik` and `Control` are meaningful; time not marked counts as `Control`.
pub struct Lap<'a> {
    clock: &'a dyn Clock,
    last_ns: u64,
    ns: [u64; Phase::COUNT],
}

impl<'a> Lap<'a> {
    /// Starts timing at `start_ns`.
    pub fn new(clock: &'a dyn Clock, start_ns: u64) -> Lap<'a> {
        Lap { clock, last_ns: start_ns, ns: [0; Phase::COUNT] }
    }

    /// Charges the time since the previous mark to `phase`.
    pub fn mark(&mut self, phase: Phase) {
        let now = self.clock.now_ns();
        let phase = match phase {
            Phase::Fk | Phase::Collide | Phase::Ik => phase,
            _ => Phase::Control,
        };
        self.ns[phase.index()] += now.saturating_sub(self.last_ns);
        self.last_ns = now;
    }
}

/// The caller-supplied part of the cycle: FK, collision, IK and the control law.
pub trait CycleFn {
    /// Computes the torques (N·m) for this cycle from `sample`; fills the *(cycle function)* fields of `rec`
    /// (`fk_status`, TCP, reference, contact, …). `rec.rearm` asks for a bumpless start from the present pose.
    /// Must not allocate, lock, log or block.
    fn run(&mut self, sample: &EncoderSample, rec: &mut Telemetry, lap: &mut Lap<'_>) -> [f64; JOINTS];
}

impl<F> CycleFn for F
where
    F: FnMut(&EncoderSample, &mut Telemetry) -> [f64; JOINTS],
{
    fn run(&mut self, sample: &EncoderSample, rec: &mut Telemetry, _lap: &mut Lap<'_>) -> [f64; JOINTS] {
        self(sample, rec)
    }
}

/// The loop's state: mode, detectors, soft start, the current sample and telemetry, timing histograms.
pub struct LoopCore {
    settings: LoopSettings,
    mode: Mode,
    encoder: EncoderMonitor,
    overruns: OverrunMonitor,
    still: StillDetector,
    ramp: SoftStart,
    sample: EncoderSample,
    rec: Telemetry,
    timing: Timing,
    cycle: u64,
    output_off: bool,
    /// The loop has armed before in this run.
    armed_before: bool,
}

const ZERO: [f64; JOINTS] = [0.0; JOINTS];

fn ns32(ns: u64) -> u32 {
    u32::try_from(ns).unwrap_or(u32::MAX)
}

impl LoopCore {
    /// A loop in `Init`; allocates its histograms here.
    pub fn new(settings: LoopSettings) -> LoopCore {
        LoopCore {
            ramp: SoftStart::new(settings.soft_start_ns),
            settings,
            mode: Mode::Init,
            encoder: EncoderMonitor::new(),
            overruns: OverrunMonitor::new(),
            still: StillDetector::new(),
            sample: EncoderSample::default(),
            rec: Telemetry::default(),
            timing: Timing::new(),
            cycle: 0,
            output_off: false,
            armed_before: false,
        }
    }

    /// A loop that starts latched in `Fault(cause)` (a fault kept from an earlier run: `taud`'s fault file):
    /// zero torque and the device disabled from the first cycle on, until an explicit clear with a still device
    /// (`Fault → Init → Ready`, and with `auto_arm` armed only after the stillness check). Allocates here only.
    pub fn start_faulted(settings: LoopSettings, cause: FaultCause) -> LoopCore {
        let mut core = LoopCore::new(settings);
        core.mode = Mode::Fault(cause);
        core
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The settings it runs with.
    pub fn settings(&self) -> &LoopSettings {
        &self.settings
    }

    /// The last cycle's telemetry.
    pub fn record(&self) -> &Telemetry {
        &self.rec
    }

    /// Per-phase histograms since start.
    pub fn timing(&self) -> &Timing {
        &self.timing
    }

    /// Whether the output was switched off ([`Commands::disarm`]) and not switched on again since.
    pub fn output_off(&self) -> bool {
        self.output_off
    }

    /// Cycles run.
    pub fn cycles(&self) -> u64 {
        self.cycle
    }

    /// Zero torque and disable at once, and go to `SafeStop` (the second signal). Errors are ignored: this is
    /// the last thing the loop does, and the drives' own timeouts cover a dead bus.
    pub fn emergency_stop<D: Device>(&mut self, dev: &mut D) {
        let _ = dev.write_torques(&ZERO);
        let _ = dev.disable();
        self.mode = transition(self.mode, Event::ShutdownRequested);
        self.rec.mode = self.mode.code();
        self.rec.torque_nm = ZERO;
        self.rec.torque_scale = 0.0;
    }

    /// Runs one cycle against `dev` with the cycle function `f`; returns its telemetry.
    pub fn cycle<D: Device, F: CycleFn, C: Clock>(
        &mut self,
        dev: &mut D,
        f: &mut F,
        clock: &C,
        input: &CycleInput,
    ) -> &Telemetry {
        let limits = &self.settings.safety;
        let t_start = clock.now_ns();
        self.cycle += 1;
        let mode_before = self.mode;
        self.rec = Telemetry {
            cycle: self.cycle,
            t_ns: input.deadline_ns,
            mode: mode_before.code(),
            overran: input.overran,
            overruns: u32::try_from(input.overruns).unwrap_or(u32::MAX),
            ..Telemetry::default()
        };

        // Read and check the encoders.
        let read = dev.read(&mut self.sample);
        let t_read = clock.now_ns();
        let enc = self.encoder.check(read, &self.sample, limits);
        self.still.update(&enc, limits);
        let mut fault = enc.fault;
        if input.overran {
            fault = fault.or(self.overruns.record(self.cycle, limits));
        }
        self.rec.encoder_counter = self.sample.counter;
        self.rec.fresh = enc.fresh;
        self.rec.q_rad = self.sample.q_rad;
        self.rec.qd_rad_per_s = enc.qd_rad_per_s;

        // The cycle function, in the modes that follow the device.
        let mut request = ZERO;
        let mut lap = Lap::new(clock, t_read);
        let cycle_fn_ran = fault.is_none() && matches!(mode_before, Mode::Ready | Mode::Free | Mode::Contact);
        if cycle_fn_ran {
            self.rec.rearm = mode_before == Mode::Ready;
            self.rec.torque_scale = if mode_before.applies_torque() { self.ramp.scale(input.deadline_ns) } else { 0.0 };
            request = f.run(&self.sample, &mut self.rec, &mut lap);
            lap.mark(Phase::Control);
            fault = fault.or(check_outputs(&self.rec, &request, limits));
        }
        let t_law = clock.now_ns();

        // Transitions: faults first, then requests, then the mode's own progress.
        let mut mode = mode_before;
        if let Some(cause) = fault {
            mode = transition(mode, Event::FaultDetected(cause));
        }
        if input.commands.shutdown {
            mode = transition(mode, Event::ShutdownRequested);
        }
        if input.commands.clear && matches!(mode, Mode::Fault(_)) {
            let device_still = self.still.is_still(limits);
            mode = transition(mode, Event::ClearRequested { device_still });
            if mode == Mode::Init {
                self.overruns.reset();
            }
        }
        if mode == Mode::Init {
            if !dev.is_enabled()
                && let Err(e) = dev.enable()
            {
                mode = transition(mode, Event::FaultDetected(FaultCause::Device(e)));
            }
            if mode == Mode::Init && dev.is_enabled() && enc.fresh && fault.is_none() {
                mode = transition(mode, Event::DeviceReady);
            }
        }
        if input.commands.disarm {
            self.output_off = true;
            mode = transition(mode, Event::Disarm);
        } else if input.commands.arm {
            self.output_off = false;
        }
        // Automatic arming only with a still device (the check a clear needs): never into a moving tool.
        let still_enough = self.settings.auto_arm_without_stillness || self.still.is_still(limits);
        let arm = input.commands.arm || (self.settings.auto_arm && !self.output_off && still_enough);
        if mode == Mode::Ready && mode_before == Mode::Ready && arm && !input.commands.disarm {
            mode = transition(mode, Event::Arm);
            if mode == Mode::Free {
                // Only the first arming of the run, and only an automatic one, may use a shorter ramp.
                let first_auto = !self.armed_before && !input.commands.arm;
                let ramp_ns_min = if first_auto { 0 } else { self.settings.rearm_soft_start_ns_min };
                self.ramp.restart_over(input.deadline_ns, ramp_ns_min);
                self.armed_before = true;
            }
        }
        if cycle_fn_ran {
            if mode == Mode::Free && self.rec.contact {
                mode = transition(mode, Event::ContactEntered);
            } else if mode == Mode::Contact && !self.rec.contact {
                mode = transition(mode, Event::ContactLeft);
            }
        }

        // Torque: clamped to the soft-started limits in Free/Contact, zero otherwise.
        let (mut torque, mut scale, mut limited) = (ZERO, 0.0, false);
        if mode.applies_torque() {
            scale = self.ramp.scale(input.deadline_ns);
            (torque, limited) = clamp(&request, &self.settings.torque_nm_max, scale);
        }
        if matches!(mode, Mode::Fault(_) | Mode::SafeStop) {
            if dev.is_enabled() {
                let _ = dev.write_torques(&ZERO);
                let _ = dev.disable();
            }
        } else if let Err(e) = dev.write_torques(&torque) {
            mode = transition(mode, Event::FaultDetected(FaultCause::Device(e)));
            (torque, scale) = (ZERO, 0.0);
            let _ = dev.write_torques(&ZERO);
            let _ = dev.disable();
        }
        if let Err(e) = dev.sync() {
            mode = transition(mode, Event::FaultDetected(FaultCause::Device(e)));
            (torque, scale) = (ZERO, 0.0);
            let _ = dev.write_torques(&ZERO);
            let _ = dev.disable();
        }
        let t_end = clock.now_ns();

        // Record.
        self.mode = mode;
        let r = &mut self.rec;
        r.mode = mode.code();
        if let Mode::Fault(cause) = mode {
            (r.fault, r.fault_detail) = cause.code();
        }
        r.torque_request_nm = request;
        r.torque_nm = torque;
        r.torque_scale = scale;
        r.torque_limited = limited;
        r.cycle_fn_ran = cycle_fn_ran;
        let mut ns = [0u32; Phase::COUNT];
        ns[Phase::Read.index()] = ns32(t_read - t_start);
        for p in [Phase::Fk, Phase::Collide, Phase::Ik, Phase::Control] {
            ns[p.index()] = ns32(lap.ns[p.index()]);
        }
        ns[Phase::Write.index()] = ns32(t_end - t_law);
        ns[Phase::Cycle.index()] = ns32(t_end - t_start);
        ns[Phase::Wakeup.index()] = ns32(input.wakeup_ns);
        r.phase_ns = ns;
        self.timing.record_cycle(&ns, cycle_fn_ran);
        &self.rec
    }
}
