//! The daemon's side of the inter-process interface, between `tau-loop` and `tau-ipc`:
//!
//! - [`state_from_telemetry`]: the loop's [`Telemetry`] as the published [`State`].
//! - [`RingSource`]: the loop's SPSC ring of telemetry as a [`StateSource`] for [`tau_ipc::publisher::spawn`],
//!   with the per-phase histograms of the statistics service.
//! - [`command_queue`]: the lock-free SPSC queue from the command server ([`CommandSender`], a
//!   [`CommandSink`]) to the loop ([`CommandReceiver`]), emptied at a cycle boundary: `ClearFault`,
//!   `SetOutput(true)` and `SetOutput(false)` become the loop's own [`Commands`]; the others go to the cycle function (walls,
//!   stiffness) through a callback. The loop side allocates nothing, takes no lock and handles a bounded
//!   number of commands per cycle.
//! - [`cycle_command`]: an IPC command for the cycle function (walls, stiffness) as the cycle's own
//!   [`CycleCommand`] (which a recording holds: `tau_setup::CycleCommand::recorded`).
//!
//! Not here: iceoryx2 (only `tau-ipc` links it; nothing here calls it on the loop's thread), threads.

use tau_ipc::state::{PHASES, flags};
use tau_ipc::{Command, CommandSink, PhaseSummary, State, StateSource};
use tau_loop::ring::{Consumer, Producer};
use tau_loop::{Commands, Phase, Telemetry, Timing};
use tau_setup::CycleCommand;

const _: () = assert!(PHASES == Phase::COUNT);
const _: () = assert!(tau_ipc::state::PAYLOAD_JOINTS == tau_device::JOINTS, "the payload carries every joint");

/// The published state of one cycle's telemetry (`ring_dropped` is set by the publisher).
pub fn state_from_telemetry(r: &Telemetry) -> State {
    let bit = |on: bool, b: u32| if on { b } else { 0 };
    State {
        version: tau_ipc::state::STATE_VERSION,
        flags: bit(r.fresh, flags::FRESH)
            | bit(r.contact, flags::CONTACT)
            | bit(r.overran, flags::OVERRAN)
            | bit(r.torque_limited, flags::TORQUE_LIMITED)
            | bit(r.cycle_fn_ran, flags::CYCLE_FN_RAN)
            | bit(r.rearm, flags::REARM),
        cycle: r.cycle,
        t_ns: r.t_ns,
        mode: r.mode,
        fault_cause: r.fault,
        fault_detail: r.fault_detail,
        fk_status: r.fk_status as u8,
        cycle_fn_fault: r.cycle_fn_fault,
        _pad0: [0; 3],
        encoder_counter: r.encoder_counter,
        fk_iterations: r.fk_iterations,
        overruns: r.overruns,
        _pad1: 0,
        ring_dropped: 0,
        q_rad: r.q_rad,
        qd_rad_per_s: r.qd_rad_per_s,
        tcp_position_m: r.tcp_position_m,
        tcp_rpy_rad: r.tcp_rpy_rad,
        tcp_velocity_m_per_s: r.tcp_velocity_m_per_s,
        tcp_angular_velocity_rad_per_s: r.tcp_angular_velocity_rad_per_s,
        reference_position_m: r.reference_position_m,
        reference_rpy_rad: r.reference_rpy_rad,
        q_reference_rad: r.q_reference_rad,
        torque_request_nm: r.torque_request_nm,
        torque_nm: r.torque_nm,
        torque_scale: r.torque_scale,
        penetration_m: r.penetration_m,
        force_n: r.force_n,
        fk_residual_m: r.fk_residual_m,
        condition: r.condition,
        phase_ns: r.phase_ns,
    }
}

/// The loop's ring as the publisher's source; keeps the statistics window's per-phase histograms.
pub struct RingSource {
    rx: Consumer<Telemetry>,
    window: Timing,
    tap: Option<Producer<Telemetry>>,
}

impl RingSource {
    /// Reads `rx` (the consumer end of the ring the loop pushes into).
    pub fn new(rx: Consumer<Telemetry>) -> RingSource {
        RingSource { rx, window: Timing::new(), tap: None }
    }

    /// Also copies all telemetry into `tap` (e.g. a recorder's ring; full ⇒ dropped and counted there).
    pub fn with_tap(mut self, tap: Producer<Telemetry>) -> RingSource {
        self.tap = Some(tap);
        self
    }
}

impl StateSource for RingSource {
    fn pop(&mut self) -> Option<State> {
        let r = self.rx.pop()?;
        self.window.record_cycle(&r.phase_ns, r.cycle_fn_ran);
        if let Some(tap) = &mut self.tap {
            tap.push(r);
        }
        Some(state_from_telemetry(&r))
    }

    fn dropped(&self) -> u64 {
        self.rx.dropped()
    }

    fn take_phase_summaries(&mut self) -> [PhaseSummary; PHASES] {
        phase_summaries(&mut self.window)
    }
}

/// The per-phase summaries of `window` (the statistics payload), which then starts anew.
pub fn phase_summaries(window: &mut Timing) -> [PhaseSummary; PHASES] {
    let ns32 = |v: u64| u32::try_from(v).unwrap_or(u32::MAX);
    let out = Phase::ALL.map(|p| {
        let s = window.phase(p).summary();
        PhaseSummary {
            count: s.count,
            p50_ns: ns32(s.p50_ns),
            p99_ns: ns32(s.p99_ns),
            p999_ns: ns32(s.p999_ns),
            max_ns: ns32(s.max_ns),
        }
    });
    window.clear();
    out
}

/// Most commands the loop takes in one cycle (the rest wait for the next cycles).
pub const COMMANDS_PER_CYCLE_MAX: usize = 4;

/// The server's end of the command queue.
pub struct CommandSender(Producer<Command>);

/// The loop's end of the command queue.
pub struct CommandReceiver(Consumer<Command>);

/// A command queue holding at least `capacity` commands; all memory is allocated here.
pub fn command_queue(capacity: usize) -> (CommandSender, CommandReceiver) {
    let (tx, rx) = tau_loop::ring::ring(capacity);
    (CommandSender(tx), CommandReceiver(rx))
}

impl CommandSink for CommandSender {
    fn push(&mut self, cmd: Command) -> bool {
        self.0.push(cmd)
    }
}

impl CommandReceiver {
    /// At a cycle boundary: takes up to [`COMMANDS_PER_CYCLE_MAX`] commands in order. `ClearFault` sets
    /// `commands.clear`, `SetOutput(true)` sets `commands.arm` (and cancels an earlier disarm of the same
    /// boundary), `SetOutput(false)` sets `commands.disarm` (and cancels an earlier arm); every other command
    /// (walls, stiffness) is passed to `apply` as a [`CycleCommand`]; `apply` must not allocate, lock or block.
    /// Returns how many were taken. Allocation-free and lock-free.
    pub fn take(&mut self, commands: &mut Commands, mut apply: impl FnMut(CycleCommand)) -> usize {
        let mut n = 0;
        while n < COMMANDS_PER_CYCLE_MAX {
            let Some(cmd) = self.0.pop() else { break };
            n += 1;
            match cmd {
                Command::ClearFault => commands.clear = true,
                Command::SetOutput(true) => (commands.arm, commands.disarm) = (true, false),
                Command::SetOutput(false) => (commands.arm, commands.disarm) = (false, true),
                Command::MoveWall { index, wall } => {
                    apply(CycleCommand::MoveWall { index, point_m: wall.point_m, normal: wall.normal })
                }
                Command::AddWall(wall) => apply(CycleCommand::AddWall { point_m: wall.point_m, normal: wall.normal }),
                Command::RemoveWall { index } => apply(CycleCommand::RemoveWall { index }),
                Command::SetStiffnessScale(s) => apply(CycleCommand::SetStiffnessScale(s)),
            }
        }
        n
    }

    /// Commands waiting (a snapshot).
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether none are waiting (a snapshot).
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tau_device::DeviceError;
    use tau_loop::{FaultCause, Mode};

    /// tau-ipc's code tables (which a monitor uses without linking the loop) agree with the loop's own.
    #[test]
    fn mode_and_fault_names_agree_with_the_loop() {
        let mut modes = vec![Mode::Init, Mode::Ready, Mode::Free, Mode::Contact, Mode::SafeStop];
        modes.extend(FaultCause::ALL.map(Mode::Fault));
        for m in modes {
            assert_eq!(tau_ipc::state::mode_name(m.code()), Some(m.name()));
            if let Mode::Fault(c) = m {
                let (cause, detail) = c.code();
                assert_eq!(m.code(), tau_ipc::state::MODE_FAULT);
                let name = tau_ipc::state::fault_name(cause, detail).unwrap();
                match c {
                    FaultCause::Device(_) => assert_eq!(name, format!("device error (code {detail})")),
                    _ => assert_eq!(name, c.to_string()),
                }
            }
        }
        let c = FaultCause::Device(DeviceError::DriveFault { joint: 2 });
        assert!(tau_ipc::state::fault_name(c.code().0, c.code().1).unwrap().starts_with("device error"));
    }

    #[test]
    fn a_record_becomes_the_same_numbers() {
        let mut r = Telemetry {
            cycle: 42,
            t_ns: 7,
            mode: 3,
            fault: 0,
            contact: true,
            fresh: true,
            fk_iterations: 3,
            overruns: 2,
            penetration_m: 0.001,
            ..Default::default()
        };
        r.q_rad[5] = 0.5;
        r.torque_nm[0] = -1.25;
        r.force_n = [1.0, 2.0, 3.0];
        r.phase_ns[6] = 12_345;
        let s = state_from_telemetry(&r);
        assert_eq!((s.cycle, s.t_ns, s.mode, s.fk_iterations, s.overruns), (42, 7, 3, 3, 2));
        assert_eq!(s.flags, flags::CONTACT | flags::FRESH);
        assert_eq!((s.q_rad[5], s.torque_nm[0], s.force_n, s.penetration_m), (0.5, -1.25, [1.0, 2.0, 3.0], 0.001));
        assert_eq!(s.phase_ns[6], 12_345);
    }

    #[test]
    fn the_loop_takes_a_bounded_number_of_commands_in_order() {
        let (mut tx, mut rx) = command_queue(16);
        for c in [
            Command::RemoveWall { index: 1 },
            Command::ClearFault,
            Command::SetOutput(true),
            Command::SetStiffnessScale(0.5),
            Command::SetOutput(false),
        ] {
            assert!(tx.push(c));
        }
        let mut commands = Commands::default();
        let mut other = Vec::new();
        assert_eq!(rx.take(&mut commands, |c| other.push(c)), COMMANDS_PER_CYCLE_MAX);
        assert!(commands.clear && commands.arm && !commands.disarm && !commands.shutdown);
        assert_eq!(other, vec![CycleCommand::RemoveWall { index: 1 }, CycleCommand::SetStiffnessScale(0.5)]);
        let mut commands = Commands::default();
        assert_eq!(rx.take(&mut commands, |c| other.push(c)), 1);
        assert_eq!(commands, Commands { disarm: true, ..Commands::default() });
        assert_eq!(other.len(), 2, "disable goes to the loop, not to the cycle function");
        assert!(rx.is_empty());
    }

    /// The recording's kind codes are the IPC requests' (recordings made before the cycle had its own command
    /// type replay unchanged).
    #[test]
    fn the_recordings_command_codes_are_the_ipc_kinds() {
        use tau_ipc::command::kind;
        use tau_record::command_kind;
        assert_eq!(
            [command_kind::MOVE_WALL, command_kind::ADD_WALL, command_kind::REMOVE_WALL, command_kind::SET_STIFFNESS],
            [kind::MOVE_WALL, kind::ADD_WALL, kind::REMOVE_WALL, kind::SET_STIFFNESS]
        );
    }

    /// Every IPC command for the cycle reaches it as the same numbers, and survives the recording.
    #[test]
    fn cycle_commands_pass_the_queue_and_survive_the_recording() {
        use tau_ipc::WallSpec;
        let w = WallSpec { point_m: [0.1, -0.2, 0.3], normal: [0.0, -0.0, 1.0] };
        let cases = [
            (
                Command::MoveWall { index: 3, wall: w },
                CycleCommand::MoveWall { index: 3, point_m: w.point_m, normal: w.normal },
            ),
            (Command::AddWall(w), CycleCommand::AddWall { point_m: w.point_m, normal: w.normal }),
            (Command::RemoveWall { index: 15 }, CycleCommand::RemoveWall { index: 15 }),
            (Command::SetStiffnessScale(0.37), CycleCommand::SetStiffnessScale(0.37)),
        ];
        let (mut tx, mut rx) = command_queue(8);
        for (ipc, expected) in cases {
            assert!(tx.push(ipc));
            let mut got = None;
            assert_eq!(rx.take(&mut Commands::default(), |c| got = Some(c)), 1);
            assert_eq!(got, Some(expected), "{ipc:?}");
            let frame = tau_record::Frame { commands: [expected.recorded(); 4], n_commands: 1, ..Default::default() };
            let back = tau_record::Frame::decode(&frame.encode(), 0, 0).unwrap();
            assert_eq!(CycleCommand::from_recorded(&back.commands[0]), Some(expected), "{expected:?}");
        }
        let unknown = tau_record::RecordedCommand { kind: 99, ..Default::default() };
        assert_eq!(CycleCommand::from_recorded(&unknown), None);
    }
}
