//! Every fault cause of the safety chain, injected into the in-process simulated device (`rig::Faulty`) while the
//! daemon's real cycle holds the tool on the wall of the wall-push scenario: the fault comes within the latency
//! written in docs/realtime.md, and from then on the torque written, commanded and applied is zero and the device
//! disabled. Limits that another detector would trip first are raised in the case's configuration, so each case
//! isolates its cause.
//!
//! Not here: the same causes against the loopback device with a scripted cycle function (tau-loop's tests).

use tau_device::DeviceError;
use tau_loop::{FaultCause, Mode};

use crate::rig::Rig;

/// Cycles run before the injection, from the loop taking the tool (armed after the stillness check): the hand
/// has brought the tool to the wall.
const SETTLE_CYCLES: usize = 700;

fn rig(name: &str, safety: &str) -> Rig {
    let scenario = crate::repo_config().parent().unwrap().join("scenarios/wall-push-10n.toml");
    let text = crate::model_config_text();
    let path = crate::temp_dir(name).join("tau.toml");
    let daemon = format!(
        "[rt]\nrequired = false\n[safety]\nsoft_start_s = 0.0\n{safety}\n[device.sim]\nscenario = \"{}\"\n",
        scenario.display()
    );
    std::fs::write(&path, format!("{text}\n{daemon}")).unwrap();
    let mut rig = Rig::new(&path);
    rig.take();
    rig.steps(SETTLE_CYCLES);
    assert_eq!(rig.core.mode(), Mode::Contact, "{name}: the tool is on the wall before the injection");
    rig
}

#[test]
fn stale_encoders_fault_stale_cycles_max_plus_one_cycles_after_the_last_sample() {
    let mut rig = rig("stale", "stale_cycles_max = 3");
    rig.dev.freeze = true;
    assert_eq!(rig.cycles_until_fault(20), 3 + 1);
    rig.assert_zero_torque_for(50, Mode::Fault(FaultCause::StaleEncoder));
}

#[test]
fn an_implausible_encoder_jump_faults_in_the_cycle_that_reads_it() {
    let mut rig = rig("jump", "");
    rig.dev.offset_rad[2] = 0.2;
    assert_eq!(rig.cycles_until_fault(5), 1);
    rig.assert_zero_torque_for(50, Mode::Fault(FaultCause::EncoderJump { joint: 2 }));
}

#[test]
fn forward_kinematics_not_converging_faults_in_the_same_cycle() {
    // An arm encoder 1.2 rad off: no assembly of the platform near the last pose (the jump and speed limits are
    // raised so that they do not see it first).
    let speed = "encoder_jump_rad_max = 10\njoint_velocity_rad_per_s_max = [1e4, 1e4, 1e4, 1e4, 1e4, 1e4]\n\
                 tcp_velocity_m_per_s_max = 1e4\n";
    let mut rig = rig("fk", speed);
    rig.dev.offset_rad[1] = 1.2;
    assert_eq!(rig.cycles_until_fault(5), 1);
    rig.assert_zero_torque_for(50, Mode::Fault(FaultCause::FkNotConverged));
}

/// The three column joints: turning them together turns the whole device about the column (a consistent pose).
const COLUMNS: [usize; 3] = [0, 2, 4];

/// Ramps `joints` by `rad_per_cycle`; the fault must come in the first cycle whose record shows `beyond`.
fn ramp_until(rig: &mut Rig, joints: &[usize], rad_per_cycle: f64, beyond: impl Fn(&tau_loop::Telemetry) -> bool) {
    for &j in joints {
        rig.dev.ramp_rad[j] = rad_per_cycle;
    }
    let n = rig.cycles_until_fault(2_000);
    let log = &rig.log[rig.log.len() - n..];
    let first = log.iter().position(&beyond).expect("the record of the faulting cycle shows the violation");
    assert_eq!(first, n - 1, "the fault comes in the first cycle that shows the violation (after {n} cycles)");
}

#[test]
fn the_tcp_outside_the_workspace_beyond_the_margin_faults_in_the_same_cycle() {
    let mut rig = rig("workspace", "tcp_velocity_m_per_s_max = 100\nworkspace_margin_m = 0.005\n");
    let (c, h) = (rig.core.settings().safety.workspace.center_m, rig.core.settings().safety.workspace.half_extent_m);
    // The reported TCP walks along +y at 0.2 mm per cycle (angles consistent with it, FK converging) until it is
    // past the box's face and the margin.
    rig.dev.kinematics = Some(rig.cycle.cycle().kinematics().clone());
    rig.dev.shift_ramp_m = [0.0, 0.0002, 0.0];
    let n = rig.cycles_until_fault(2_000);
    let log = &rig.log[rig.log.len() - n..];
    let beyond = |r: &tau_loop::Telemetry| {
        r.fk_status == tau_loop::FkStatus::Converged
            && (0..3).any(|i| (r.tcp_position_m[i] - c[i]).abs() > h[i] + 0.005)
    };
    let first = log.iter().position(beyond).expect("the record of the faulting cycle shows the TCP outside");
    assert_eq!(first, n - 1, "the fault comes in the first cycle that shows it (after {n} cycles)");
    rig.assert_zero_torque_for(50, Mode::Fault(FaultCause::OutsideWorkspace));
}

#[test]
fn a_joint_beyond_its_range_faults_in_the_cycle_that_reads_it() {
    let mut rig = rig("joint-limit", "joint_rad_max = [1.6, 0.1, 1.6, 1.6, 1.6, 1.6]\n");
    ramp_until(&mut rig, &[1], 0.001, |r| r.q_rad[1] > 0.1);
    rig.assert_zero_torque_for(50, Mode::Fault(FaultCause::JointLimit { joint: 1 }));
}

#[test]
fn a_joint_too_fast_faults_in_the_cycle_that_reads_it() {
    let mut rig = rig("joint-velocity", "");
    rig.dev.ramp_rad[1] = 0.02; // 20 rad/s against the 10 rad/s limit, below the 0.05 rad jump limit
    assert_eq!(rig.cycles_until_fault(5), 1);
    rig.assert_zero_torque_for(50, Mode::Fault(FaultCause::JointVelocity { joint: 1 }));
}

#[test]
fn the_tcp_too_fast_faults_in_the_same_cycle() {
    let mut rig = rig("tcp-velocity", "tcp_velocity_m_per_s_max = 0.5\n");
    let speed = |r: &tau_loop::Telemetry| r.tcp_velocity_m_per_s.iter().map(|v| v * v).sum::<f64>().sqrt();
    ramp_until(&mut rig, &COLUMNS, 0.006, |r| speed(r) > 0.5);
    rig.assert_zero_torque_for(50, Mode::Fault(FaultCause::TcpVelocity));
}

#[test]
fn repeated_overruns_fault_in_the_cycle_after_the_last_one() {
    let mut rig = rig("overruns", "overruns_max = 5\noverrun_window_cycles = 1000\n");
    rig.dev.stall_ns = 1_500_000; // every cycle ends after the next deadline
    // Overrun k is taken into account in cycle k + 1: the 5th in the 6th cycle.
    assert_eq!(rig.cycles_until_fault(20), 5 + 1);
    rig.dev.stall_ns = 0;
    rig.assert_zero_torque_for(50, Mode::Fault(FaultCause::Overruns));
}

#[test]
fn device_errors_fault_in_the_cycle_of_the_error() {
    for (name, error) in [("read", DeviceError::BusOff), ("write", DeviceError::WriteFailed)] {
        let mut rig = rig(&format!("device-{name}"), "");
        if name == "read" {
            rig.dev.fail_read = Some(error);
        } else {
            rig.dev.fail_write = Some(error);
        }
        assert_eq!(rig.cycles_until_fault(3), 1, "{name}");
        rig.dev.fail_write = None; // zero torque must still be writable
        rig.assert_zero_torque_for(50, Mode::Fault(FaultCause::Device(error)));
    }
}
