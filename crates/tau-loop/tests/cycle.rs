//! Whole cycles against the loopback device with a manual clock: start-up and soft start, every fault cause
//! injected with its latency checked and the torque zero from then on, clearing (still and moving), bumpless
//! re-arming, contact, manual arming, shutdown and forced stop.
//!
//! Not here: the pure pieces (unit tests next to them), real time and threads (`taud`'s tests).

use tau_device::{Device, DeviceError, EncoderSample, JOINTS, LoopbackDevice, LoopbackParams};
use tau_loop::ring::{Consumer, Producer, ring};
use tau_loop::{
    Clock, Commands, CycleFn, Driver, FaultCause, FkStatus, Lap, Link, LoopCore, LoopSettings, ManualClock, Mode,
    Phase, SafetyLimits, StepEnd, Telemetry, WorkspaceBox,
};

const PERIOD_NS: u64 = 1_000_000;
const CENTER_M: [f64; 3] = [0.14, 0.0, 0.0];

fn settings() -> LoopSettings {
    LoopSettings {
        period_ns: PERIOD_NS,
        torque_nm_max: [1.0; JOINTS],
        soft_start_ns: 100 * PERIOD_NS,
        rearm_soft_start_ns_min: 0,
        auto_arm: true,
        auto_arm_without_stillness: false,
        safety: SafetyLimits {
            period_s: 1e-3,
            stale_cycles_max: 3,
            encoder_jump_rad_max: 0.05,
            joint_rad_min: [-1.0; JOINTS],
            joint_rad_max: [1.0; JOINTS],
            joint_velocity_rad_per_s_max: [10.0; JOINTS],
            tcp_velocity_m_per_s_max: 0.5,
            workspace: WorkspaceBox { center_m: CENTER_M, half_extent_m: [0.025; 3] },
            workspace_margin_m: 0.005,
            overruns_max: 3,
            overrun_window_cycles: 1000,
            still_rad_per_s_max: 0.05,
            still_cycles: 20,
        },
    }
}

/// A joint PD around the pose captured at (re-)arming, plus a constant bias so the torque is never zero in
/// `Free`; a fake TCP (centre + 1 cm/rad × q[0..3]) when `fk` is set; knobs to inject faults.
struct TestLaw<'c> {
    clock: &'c ManualClock,
    q_ref: [f64; JOINTS],
    rearms: u32,
    work_ns: u64,
    fk: Option<FkStatus>,
    tcp_offset_m: [f64; 3],
    tcp_velocity_m_per_s: [f64; 3],
    contact: bool,
    nan: bool,
    own_fault: u8,
    scales_seen: Vec<f64>,
}

const BIAS_NM: f64 = 0.05;

impl<'c> TestLaw<'c> {
    fn new(clock: &'c ManualClock) -> TestLaw<'c> {
        TestLaw {
            clock,
            q_ref: [0.0; JOINTS],
            rearms: 0,
            work_ns: 2_000,
            fk: Some(FkStatus::Converged),
            tcp_offset_m: [0.0; 3],
            tcp_velocity_m_per_s: [0.0; 3],
            contact: false,
            nan: false,
            own_fault: 0,
            scales_seen: Vec::with_capacity(1024),
        }
    }
}

impl CycleFn for TestLaw<'_> {
    fn run(&mut self, s: &EncoderSample, rec: &mut Telemetry, lap: &mut Lap<'_>) -> [f64; JOINTS] {
        if rec.rearm {
            self.q_ref = s.q_rad;
            self.rearms += 1;
        }
        self.clock.advance_ns(self.work_ns / 2);
        lap.mark(Phase::Fk);
        if let Some(status) = self.fk {
            rec.fk_status = status;
            rec.tcp_position_m = std::array::from_fn(|i| CENTER_M[i] + 0.01 * s.q_rad[i] + self.tcp_offset_m[i]);
            rec.tcp_velocity_m_per_s =
                std::array::from_fn(|i| 0.01 * rec.qd_rad_per_s[i] + self.tcp_velocity_m_per_s[i]);
        }
        rec.contact = self.contact;
        rec.cycle_fn_fault = self.own_fault;
        rec.q_reference_rad = self.q_ref;
        if self.scales_seen.len() < self.scales_seen.capacity() {
            self.scales_seen.push(rec.torque_scale);
        }
        self.clock.advance_ns(self.work_ns - self.work_ns / 2);
        let mut t: [f64; JOINTS] =
            std::array::from_fn(|j| BIAS_NM + 2.0 * (self.q_ref[j] - s.q_rad[j]) - 0.05 * rec.qd_rad_per_s[j]);
        if self.nan {
            t[4] = f64::NAN;
        }
        t
    }
}

struct Rig {
    core: LoopCore,
    dev: LoopbackDevice,
    driver: Driver,
    link: Link,
    tx: Producer<Telemetry>,
    rx: Consumer<Telemetry>,
    log: Vec<Telemetry>,
}

impl Rig {
    fn new(settings: LoopSettings) -> Rig {
        let (tx, rx) = ring(64);
        Rig {
            driver: Driver::new(settings.period_ns, 0),
            core: LoopCore::new(settings),
            dev: LoopbackDevice::new(LoopbackParams::default()),
            link: Link::new(),
            tx,
            rx,
            log: Vec::new(),
        }
    }

    fn step(&mut self, law: &mut TestLaw<'_>) -> StepEnd {
        let end = self.driver.step(&mut self.core, &mut self.dev, law, law.clock, &self.link, &mut self.tx);
        while let Some(r) = self.rx.pop() {
            self.log.push(r);
        }
        end
    }

    /// One cycle with the output switched off at its boundary.
    fn disarm(&mut self, law: &mut TestLaw<'_>) -> StepEnd {
        let mut disarm = true;
        let end = self.driver.step_with(
            &mut self.core,
            &mut self.dev,
            law,
            law.clock,
            &self.link,
            &mut self.tx,
            &mut |c: &mut Commands, _: &mut TestLaw<'_>| c.disarm = std::mem::take(&mut disarm),
        );
        while let Some(r) = self.rx.pop() {
            self.log.push(r);
        }
        end
    }

    fn steps(&mut self, law: &mut TestLaw<'_>, n: usize) {
        for _ in 0..n {
            assert_eq!(self.step(law), StepEnd::Running);
        }
    }

    fn last(&self) -> &Telemetry {
        self.log.last().expect("a cycle ran")
    }

    /// Runs until the mode is a fault (at most `bound` cycles); returns the number of cycles it took.
    fn cycles_until_fault(&mut self, law: &mut TestLaw<'_>, bound: usize) -> usize {
        for n in 1..=bound {
            self.step(law);
            if matches!(self.core.mode(), Mode::Fault(_)) {
                return n;
            }
        }
        panic!("no fault within {bound} cycles; mode {}", self.core.mode());
    }

    /// Torque is zero everywhere, for `n` more cycles, and the mode stays `expected`.
    fn assert_zero_torque_for(&mut self, law: &mut TestLaw<'_>, n: usize, expected: Mode) {
        for _ in 0..n {
            self.step(law);
            let r = *self.last();
            assert_eq!(r.torque_nm, [0.0; JOINTS], "cycle {}", r.cycle);
            assert_eq!(self.dev.commanded_torques_nm(), [0.0; JOINTS]);
            assert_eq!(self.dev.applied_torques_nm(), [0.0; JOINTS]);
            assert!(!self.dev.is_enabled(), "the device must be disabled in a fault");
            assert_eq!(self.core.mode(), expected, "the first cause stays latched");
        }
    }
}

/// Runs a rig to steady `Free` with full torque limits.
fn armed_rig(clock: &ManualClock, settings: LoopSettings) -> (Rig, TestLaw<'_>) {
    let mut rig = Rig::new(settings);
    let mut law = TestLaw::new(clock);
    rig.steps(&mut law, 150);
    assert_eq!(rig.core.mode(), Mode::Free);
    assert!(rig.last().torque_nm.iter().all(|&t| t.abs() > 0.01), "the law applies torque: {:?}", rig.last().torque_nm);
    (rig, law)
}

#[test]
fn start_up_goes_init_ready_free_and_ramps_the_limits() {
    let clock = ManualClock::new(0);
    let mut rig = Rig::new(settings());
    let mut law = TestLaw::new(&clock);
    // auto_arm waits in Ready until the device has been still for still_cycles (20) cycles: the loopback device
    // reads fresh from cycle 1, so the 20th still cycle is cycle 20, and the loop arms in it.
    rig.steps(&mut law, 22);
    let modes: Vec<u8> = rig.log.iter().map(|r| r.mode).collect();
    let mut expected = vec![Mode::Ready.code(); 19];
    expected.extend([Mode::Free.code(); 3]);
    assert_eq!(modes, expected);
    let arm = 20; // the arming cycle
    assert!(!rig.log[0].rearm && rig.log[1..arm].iter().all(|r| r.rearm) && !rig.log[arm].rearm);
    assert_eq!(law.rearms, arm as u32 - 1, "the cycle function saw every Ready cycle after Init with rearm");
    assert!(rig.log[..arm].iter().all(|r| r.torque_nm == [0.0; JOINTS]), "no torque before Free");
    assert_eq!(rig.log[arm - 1].torque_scale, 0.0, "the ramp starts at zero: bumpless");
    rig.steps(&mut law, 181);
    // Linear over 100 cycles from the arming cycle.
    for r in &rig.log[arm - 1..arm + 120] {
        let expected = ((r.cycle - arm as u64) as f64 / 100.0).min(1.0);
        assert!((r.torque_scale - expected).abs() < 1e-9, "cycle {}: {}", r.cycle, r.torque_scale);
        for j in 0..JOINTS {
            assert!(r.torque_nm[j].abs() <= expected + 1e-12, "clamped to the ramp");
        }
    }
    // The cycle function saw the scale the loop then applied (0 in the Ready cycle).
    for (seen, r) in law.scales_seen.iter().zip(&rig.log[1..]) {
        assert_eq!(*seen, if r.rearm { 0.0 } else { r.torque_scale }, "cycle {}", r.cycle);
    }
    // Phase times come from the manual clock: 1 µs charged to FK, 1 µs to control.
    let r = rig.last();
    assert_eq!((r.phase_ns[Phase::Fk.index()], r.phase_ns[Phase::Control.index()]), (1_000, 1_000));
    assert_eq!(r.phase_ns[Phase::Cycle.index()], 2_000);
    assert_eq!(rig.core.timing().phase(Phase::Cycle).count(), 203);
}

#[test]
fn stale_encoders_fault_stale_cycles_max_plus_one_cycles_after_the_last_sample() {
    let clock = ManualClock::new(0);
    let (mut rig, mut law) = armed_rig(&clock, settings());
    rig.dev.freeze_encoders(true);
    rig.cycles_until_fault(&mut law, 10);
    let last_fresh = rig.log.iter().rev().find(|r| r.fresh).unwrap().cycle;
    assert_eq!(rig.last().cycle - last_fresh, 3 + 1, "stale_cycles_max + 1");
    assert_eq!(rig.core.mode(), Mode::Fault(FaultCause::StaleEncoder));
    rig.assert_zero_torque_for(&mut law, 100, Mode::Fault(FaultCause::StaleEncoder));
}

#[test]
fn an_encoder_jump_faults_in_the_cycle_that_reads_it() {
    let clock = ManualClock::new(0);
    let (mut rig, mut law) = armed_rig(&clock, settings());
    rig.dev.offset_encoder(2, 0.2);
    // The sample already taken at the last sync is clean; the next one carries the jump.
    assert_eq!(rig.cycles_until_fault(&mut law, 5), 2);
    let n = rig.log.len();
    assert!((rig.log[n - 1].q_rad[2] - rig.log[n - 2].q_rad[2]).abs() > 0.15, "the faulting cycle read the jump");
    rig.assert_zero_torque_for(&mut law, 100, Mode::Fault(FaultCause::EncoderJump { joint: 2 }));
}

#[test]
fn device_errors_fault_in_the_next_cycle() {
    for (inject, error) in [
        (LoopbackDevice::fail_reads as fn(&mut LoopbackDevice, Option<DeviceError>), DeviceError::BusOff),
        (LoopbackDevice::fail_writes, DeviceError::WriteFailed),
    ] {
        let clock = ManualClock::new(0);
        let (mut rig, mut law) = armed_rig(&clock, settings());
        inject(&mut rig.dev, Some(error));
        assert_eq!(rig.cycles_until_fault(&mut law, 3), 1, "{error}");
        rig.assert_zero_torque_for(&mut law, 100, Mode::Fault(FaultCause::Device(error)));
    }
}

#[test]
fn an_enable_failure_faults_at_start() {
    let clock = ManualClock::new(0);
    let mut rig = Rig::new(settings());
    let mut law = TestLaw::new(&clock);
    rig.dev.fail_enable(Some(DeviceError::Timeout));
    assert_eq!(rig.cycles_until_fault(&mut law, 1), 1);
    rig.assert_zero_torque_for(&mut law, 10, Mode::Fault(FaultCause::Device(DeviceError::Timeout)));
}

#[test]
fn a_joint_limit_faults_in_the_cycle_of_the_sample_beyond_it() {
    let clock = ManualClock::new(0);
    let mut s = settings();
    s.safety.joint_rad_max[1] = 0.04; // the bias alone holds joint 2 at 0.025 rad
    let (mut rig, mut law) = armed_rig(&clock, s);
    rig.dev.push_nm([0.0, 0.2, 0.0, 0.0, 0.0, 0.0]); // a hand pushing joint 2 past its limit, slowly
    rig.cycles_until_fault(&mut law, 2000);
    let n = rig.log.len();
    assert!(rig.log[n - 1].q_rad[1] > 0.04 && rig.log[n - 2].q_rad[1] <= 0.04);
    rig.assert_zero_torque_for(&mut law, 100, Mode::Fault(FaultCause::JointLimit { joint: 1 }));
}

#[test]
fn a_joint_velocity_faults_in_the_cycle_of_the_sample() {
    let clock = ManualClock::new(0);
    let (mut rig, mut law) = armed_rig(&clock, settings());
    let (q, mut qd) = rig.dev.state();
    qd[3] = 20.0; // 20 mrad per cycle: plausible as a jump, too fast as a speed
    rig.dev.set_state(q, qd);
    assert_eq!(rig.cycles_until_fault(&mut law, 5), 2, "integrated at the next sync, read one cycle later");
    assert!(rig.last().qd_rad_per_s[3] > 10.0);
    rig.assert_zero_torque_for(&mut law, 100, Mode::Fault(FaultCause::JointVelocity { joint: 3 }));
}

#[test]
fn cycle_function_reports_fault_in_the_same_cycle() {
    type Inject = fn(&mut TestLaw<'_>);
    let cases: [(Inject, FaultCause); 5] = [
        (|l| l.fk = Some(FkStatus::Failed), FaultCause::FkNotConverged),
        (|l| l.tcp_offset_m = [0.0, 0.031, 0.0], FaultCause::OutsideWorkspace),
        (|l| l.tcp_velocity_m_per_s = [0.0, 0.0, 0.6], FaultCause::TcpVelocity),
        (|l| l.nan = true, FaultCause::NonFinite),
        (|l| l.own_fault = 2, FaultCause::CycleFn { code: 2 }),
    ];
    for (inject, cause) in cases {
        let clock = ManualClock::new(0);
        let (mut rig, mut law) = armed_rig(&clock, settings());
        inject(&mut law);
        assert_eq!(rig.cycles_until_fault(&mut law, 3), 1, "{cause}");
        assert_eq!(rig.last().torque_nm, [0.0; JOINTS], "{cause}: zero in the detecting cycle");
        rig.assert_zero_torque_for(&mut law, 100, Mode::Fault(cause));
    }
}

#[test]
fn repeated_overruns_fault_the_cycle_after_the_kth() {
    let clock = ManualClock::new(0);
    let (mut rig, mut law) = armed_rig(&clock, settings());
    law.work_ns = 1_500_000; // every cycle now misses the next deadline
    // Overruns in cycles k+1, k+2, k+3 are seen at k+2, k+3, k+4: the third (overruns_max) faults.
    assert_eq!(rig.cycles_until_fault(&mut law, 10), 4);
    assert!(rig.driver.scheduler().overruns() >= 3);
    let starts: Vec<u64> = rig.log.iter().rev().take(4).map(|r| r.t_ns).collect();
    for w in starts.windows(2) {
        assert_eq!(w[0] - w[1], 2 * PERIOD_NS, "one deadline skipped per overrun, no burst");
    }
    rig.assert_zero_torque_for(&mut law, 100, Mode::Fault(FaultCause::Overruns));
}

#[test]
fn clearing_needs_a_still_device_and_rearms_bumplessly() {
    let clock = ManualClock::new(0);
    let (mut rig, mut law) = armed_rig(&clock, settings());
    law.fk = Some(FkStatus::Failed);
    rig.cycles_until_fault(&mut law, 2);
    law.fk = Some(FkStatus::Converged);
    // Moving (a hand pushes the disabled device): the clear is refused.
    rig.dev.push_nm([0.05; JOINTS]);
    rig.steps(&mut law, 50);
    rig.link.request_clear();
    rig.steps(&mut law, 1);
    assert_eq!(rig.core.mode(), Mode::Fault(FaultCause::FkNotConverged));
    // Still for long enough: the clear is accepted, the loop re-arms from the present pose with a fresh ramp.
    rig.dev.push_nm([0.0; JOINTS]);
    let (q, _) = rig.dev.state();
    rig.dev.set_state(q, [0.0; JOINTS]);
    rig.steps(&mut law, 30);
    let rearms = law.rearms;
    rig.link.request_clear();
    rig.steps(&mut law, 1);
    assert_eq!(rig.core.mode(), Mode::Ready, "Fault → Init → Ready in the clearing cycle");
    rig.steps(&mut law, 1);
    assert_eq!(rig.core.mode(), Mode::Free);
    assert_eq!(law.rearms, rearms + 1);
    assert!(law.q_ref.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-5), "reference = present pose");
    assert_eq!(rig.last().torque_scale, 0.0, "the soft start restarts");
    rig.steps(&mut law, 50);
    assert!((rig.last().torque_scale - 0.5).abs() < 1e-9);
    assert!(rig.dev.is_enabled());
}

#[test]
fn clearing_a_persistent_fault_faults_again() {
    let clock = ManualClock::new(0);
    let (mut rig, mut law) = armed_rig(&clock, settings());
    law.fk = Some(FkStatus::Failed);
    rig.cycles_until_fault(&mut law, 2);
    rig.steps(&mut law, 30);
    rig.link.request_clear();
    rig.steps(&mut law, 3);
    assert_eq!(rig.core.mode(), Mode::Fault(FaultCause::FkNotConverged));
    assert!(rig.log.iter().rev().take(3).all(|r| r.torque_nm == [0.0; JOINTS]));
}

#[test]
fn contact_follows_the_cycle_function() {
    let clock = ManualClock::new(0);
    let (mut rig, mut law) = armed_rig(&clock, settings());
    law.contact = true;
    rig.steps(&mut law, 1);
    assert_eq!(rig.core.mode(), Mode::Contact);
    assert!(rig.last().torque_nm.iter().any(|&t| t != 0.0), "torque in contact");
    law.contact = false;
    rig.steps(&mut law, 1);
    assert_eq!(rig.core.mode(), Mode::Free);
}

#[test]
fn auto_arm_waits_for_a_still_device_and_an_explicit_arm_does_not() {
    let clock = ManualClock::new(0);
    let mut rig = Rig::new(settings());
    let mut law = TestLaw::new(&clock);
    // A hand moves the (unpowered) tool: auto_arm does not take it.
    rig.dev.push_nm([0.05; JOINTS]);
    rig.steps(&mut law, 200);
    assert_eq!(rig.core.mode(), Mode::Ready);
    assert!(rig.log.iter().all(|r| r.torque_nm == [0.0; JOINTS]));
    // Held still: armed once still_cycles (20) still cycles have passed, not before.
    rig.dev.push_nm([0.0; JOINTS]);
    let (q, _) = rig.dev.state();
    rig.dev.set_state(q, [0.0; JOINTS]);
    rig.steps(&mut law, 19);
    assert_eq!(rig.core.mode(), Mode::Ready);
    rig.steps(&mut law, 2);
    assert_eq!(rig.core.mode(), Mode::Free);
    // An explicit arm is the user's decision: after one Ready cycle, moving or not.
    let mut rig = Rig::new(settings());
    rig.dev.push_nm([0.05; JOINTS]);
    rig.steps(&mut law, 50);
    rig.link.request_arm();
    rig.steps(&mut law, 1);
    assert_eq!(rig.core.mode(), Mode::Free);
    // Replaying a recording from before the stillness rule: arms after one Ready cycle.
    let mut legacy = settings();
    legacy.auto_arm_without_stillness = true;
    let mut rig = Rig::new(legacy);
    rig.dev.push_nm([0.05; JOINTS]);
    rig.steps(&mut law, 2);
    assert_eq!(rig.core.mode(), Mode::Free);
}

#[test]
fn a_loop_started_faulted_keeps_zero_torque_until_a_still_clear_then_auto_arms_after_stillness() {
    let clock = ManualClock::new(0);
    let cause = FaultCause::JointVelocity { joint: 5 };
    let mut rig = Rig::new(settings());
    rig.core = LoopCore::start_faulted(settings(), cause);
    let mut law = TestLaw::new(&clock);
    assert_eq!(rig.core.mode(), Mode::Fault(cause));
    // auto_arm is on: the latched fault holds regardless, the device never enabled.
    rig.assert_zero_torque_for(&mut law, 300, Mode::Fault(cause));
    assert!(rig.log.iter().all(|r| (r.mode, r.fault, r.fault_detail) == (4, 6, 5)), "the cause in every record");
    assert_eq!(law.rearms, 0, "the cycle function never ran");
    // A clear while moving is refused.
    rig.dev.push_nm([0.05; JOINTS]);
    rig.steps(&mut law, 10);
    rig.link.request_clear();
    rig.steps(&mut law, 1);
    assert_eq!(rig.core.mode(), Mode::Fault(cause));
    // Still: the clear goes Fault → Init → Ready; auto_arm arms in the next cycle (it has been still since).
    rig.dev.push_nm([0.0; JOINTS]);
    let (q, _) = rig.dev.state();
    rig.dev.set_state(q, [0.0; JOINTS]);
    rig.steps(&mut law, 25);
    rig.link.request_clear();
    rig.steps(&mut law, 1);
    assert_eq!(rig.core.mode(), Mode::Ready);
    assert!(rig.dev.is_enabled());
    rig.steps(&mut law, 1);
    assert_eq!(rig.core.mode(), Mode::Free);
}

#[test]
fn without_auto_arm_the_loop_waits_in_ready_with_zero_torque() {
    let clock = ManualClock::new(0);
    let mut s = settings();
    s.auto_arm = false;
    let mut rig = Rig::new(s);
    let mut law = TestLaw::new(&clock);
    rig.steps(&mut law, 100);
    assert_eq!(rig.core.mode(), Mode::Ready);
    assert!(rig.log.iter().all(|r| r.torque_nm == [0.0; JOINTS]));
    assert_eq!(law.rearms, 99, "rearm in every Ready cycle");
    rig.link.request_arm();
    rig.steps(&mut law, 1);
    assert_eq!(rig.core.mode(), Mode::Free);
}

#[test]
fn disarm_goes_to_ready_with_zero_torque_stays_there_despite_auto_arm_and_rearms_bumplessly() {
    let clock = ManualClock::new(0);
    let (mut rig, mut law) = armed_rig(&clock, settings());
    assert_eq!(rig.disarm(&mut law), StepEnd::Running);
    assert_eq!(rig.core.mode(), Mode::Ready, "Free → Ready in the disarming cycle");
    assert_eq!(rig.last().torque_nm, [0.0; JOINTS], "no torque in the disarming cycle");
    assert!(rig.core.output_off());
    // auto_arm is on, but the output stays off until an explicit arm.
    rig.steps(&mut law, 50);
    assert_eq!(rig.core.mode(), Mode::Ready);
    assert!(rig.log.iter().rev().take(50).all(|r| r.torque_nm == [0.0; JOINTS] && r.rearm));
    assert!(rig.dev.is_enabled(), "disarmed, not faulted: the device stays enabled");
    let rearms = law.rearms;
    rig.link.request_arm();
    rig.steps(&mut law, 2);
    assert_eq!(rig.core.mode(), Mode::Free);
    assert!(!rig.core.output_off());
    assert_eq!(law.rearms, rearms + 1, "the cycle function re-armed from the present pose");
    assert_eq!(rig.log[rig.log.len() - 2].torque_scale, 0.0, "the soft start restarts: bumpless");
}

/// With `soft_start_ns = 0` the first, automatic arming applies the limits at once; arming again by command
/// (after output off) or automatically after a cleared fault ramps over `rearm_soft_start_ns_min`, so the torque
/// rises by at most `torque_nm_max / rearm_soft_start` per cycle beyond the law's own change.
#[test]
fn with_no_soft_start_a_rearm_by_command_or_after_a_clear_still_ramps() {
    const RAMP_CYCLES: u64 = 200;
    let clock = ManualClock::new(0);
    let mut s = settings();
    (s.soft_start_ns, s.rearm_soft_start_ns_min) = (0, RAMP_CYCLES * PERIOD_NS);
    let max_nm = s.torque_nm_max;
    let mut rig = Rig::new(s);
    let mut law = TestLaw::new(&clock);
    // The first automatic arming, once the device has been still (`safety.still_cycles`).
    for _ in 0..10_000 {
        if rig.core.mode() == Mode::Free {
            break;
        }
        rig.steps(&mut law, 1);
    }
    assert_eq!((rig.core.mode(), rig.last().torque_scale), (Mode::Free, 1.0), "the first auto-arm: at once");
    // Output off, the device moves away (the law's reference is re-taken at the re-arm), output on.
    assert_eq!(rig.disarm(&mut law), StepEnd::Running);
    rig.steps(&mut law, 5);
    assert_eq!(rig.core.mode(), Mode::Ready);
    let worst_step = |rig: &Rig, from: usize| {
        let log = &rig.log[from..];
        log.windows(2)
            .map(|w| (0..JOINTS).map(|j| (w[1].torque_nm[j] - w[0].torque_nm[j]).abs() / max_nm[j]).fold(0.0, f64::max))
            .fold(0.0, f64::max)
    };
    let from = rig.log.len() - 1;
    rig.link.request_arm();
    rig.steps(&mut law, RAMP_CYCLES as usize + 20);
    assert_eq!(rig.core.mode(), Mode::Free);
    let armed = &rig.log[from + 1..];
    let scales: Vec<f64> = armed.iter().take(3).map(|r| r.torque_scale).collect();
    assert_eq!(scales, [0.0, 1.0 / RAMP_CYCLES as f64, 2.0 / RAMP_CYCLES as f64], "re-armed by command: ramps");
    assert_eq!(rig.last().torque_scale, 1.0);
    // The law asks for BIAS_NM at once: the torque follows the ramp, 1/200 of the limit per cycle.
    let step = worst_step(&rig, from);
    eprintln!("re-arm by command: largest per-cycle |Δτ| {step:.4} × torque_nm_max (ramp 1/{RAMP_CYCLES})");
    assert!(step <= 1.0 / RAMP_CYCLES as f64 + 1e-12, "re-arm by command steps the torque: {step} × the limit");
    // The same after a cleared fault (auto_arm on).
    law.fk = Some(FkStatus::Failed);
    rig.cycles_until_fault(&mut law, 2);
    law.fk = Some(FkStatus::Converged);
    let (q, _) = rig.dev.state();
    rig.dev.set_state(q, [0.0; JOINTS]);
    rig.steps(&mut law, 30);
    let from = rig.log.len() - 1;
    rig.link.request_clear();
    rig.steps(&mut law, RAMP_CYCLES as usize + 20);
    assert_eq!(rig.core.mode(), Mode::Free, "cleared and re-armed by itself");
    let first = rig.log[from..].iter().position(|r| r.mode == Mode::Free.code()).unwrap() + from;
    let scales: Vec<f64> = rig.log[first..first + 2].iter().map(|r| r.torque_scale).collect();
    assert_eq!(scales, [0.0, 1.0 / RAMP_CYCLES as f64], "re-armed after a clear: ramps");
    let step = worst_step(&rig, from);
    eprintln!("re-arm after a clear: largest per-cycle |Δτ| {step:.4} × torque_nm_max");
    assert!(step <= 1.0 / RAMP_CYCLES as f64 + 1e-12, "re-arm after a clear steps the torque: {step} × the limit");
}

#[test]
fn shutdown_finishes_the_cycle_zeroes_and_disables() {
    let clock = ManualClock::new(0);
    let (mut rig, mut law) = armed_rig(&clock, settings());
    rig.link.request_shutdown();
    assert_eq!(rig.step(&mut law), StepEnd::Stopped);
    assert_eq!(rig.core.mode(), Mode::SafeStop);
    assert_eq!(rig.last().torque_nm, [0.0; JOINTS]);
    assert!(!rig.dev.is_enabled());
    assert_eq!(rig.dev.applied_torques_nm(), [0.0; JOINTS]);
    assert!(rig.link.snapshot().zeroed);
    assert_eq!(rig.link.snapshot().mode, Some(Mode::SafeStop));
}

#[test]
fn a_forced_stop_zeroes_without_a_cycle() {
    let clock = ManualClock::new(0);
    let (mut rig, mut law) = armed_rig(&clock, settings());
    let cycles = rig.core.cycles();
    rig.link.request_force();
    assert_eq!(rig.step(&mut law), StepEnd::Forced);
    assert_eq!(rig.core.cycles(), cycles);
    assert!(!rig.dev.is_enabled());
    assert_eq!(rig.dev.commanded_torques_nm(), [0.0; JOINTS]);
    assert!(rig.link.snapshot().zeroed);
}

#[test]
fn run_stops_itself_after_max_cycles_through_safe_stop() {
    let clock = ManualClock::new(0);
    let mut rig = Rig::new(settings());
    let mut law = TestLaw::new(&clock);
    let end = rig.driver.run(&mut rig.core, &mut rig.dev, &mut law, &clock, &rig.link, &mut rig.tx, Some(40));
    assert_eq!(end, StepEnd::Stopped);
    assert_eq!(rig.core.cycles(), 41);
    assert_eq!(rig.core.mode(), Mode::SafeStop);
    assert_eq!((rig.rx.len(), rig.tx.dropped()), (41, 0), "every record reached the ring");
    assert_eq!(clock.now_ns(), 41 * PERIOD_NS + 2_000);
}

#[test]
fn a_plain_closure_is_a_cycle_function() {
    let clock = ManualClock::new(0);
    let mut core = LoopCore::new(settings());
    let mut dev = LoopbackDevice::new(LoopbackParams::default());
    let (mut tx, mut rx) = ring(8);
    let link = Link::new();
    let mut driver = Driver::new(PERIOD_NS, 0);
    let mut law = |_s: &EncoderSample, rec: &mut Telemetry| {
        rec.penetration_m = 0.001;
        [0.1; JOINTS]
    };
    for _ in 0..25 {
        driver.step(&mut core, &mut dev, &mut law, &clock, &link, &mut tx);
    }
    let records: Vec<Telemetry> = std::iter::from_fn(|| rx.pop()).collect();
    assert_eq!(records.len(), 8, "the ring keeps the first 8");
    assert_eq!(records[4].penetration_m, 0.001);
    assert!(core.record().torque_nm[0] > 0.0 && core.record().torque_nm[0] < 0.1, "soft start");
}
