//! The proof that the cycle does not allocate: a counting global allocator, armed only on the real-time
//! thread after warm-up, while the real machinery runs — `rt::start` (SCHED_FIFO when permitted, locked memory,
//! blocked signals), `clock_nanosleep` deadlines, the in-process simulated device with the wall-push scenario and
//! the real control cycle (`tau-cycle`: estimator, FK, rendering, gravity, LQR-I) as `taud` builds them, Free →
//! Contact, a fault (the injected stale encoder or the joint-speed fault of the diverging loop), an injected stale-encoder fault, a clear request (refused: the simulated device falls without torque,
//! so it is never still — the clear and re-arm paths allocate nothing either: tau-loop's tests run them on the
//! loopback device), a full ring dropping records, IPC commands applied at the cycle boundary (walls moved,
//! added and removed through the renderer, the stiffness scale, output off and on, clear — pushed by another
//! thread into the same lock-free queue the command server fills), every cycle recorded (`taud --record`: the
//! daemon's own `LoopHooks` and recorder thread), and the shutdown to SafeStop. Counted: allocations,
//! reallocations and frees, all of which must be zero. Then the recording of this run — commands of every kind, a
//! fault, a clear, the output toggled — is replayed offline (`tau_setup::replay`) and must be bit-identical.
//!
//! Not here: the logic of those paths (tau-loop's tests).

use std::sync::Arc;

use tau_ipc::{Command, CommandSink, WallSpec};
use tau_loop::{Clock, Driver, Link, LoopCore, ManualClock, Mode, StepEnd};
use tau_record::RecordingDevice;
use tau_setup::DaemonConfig;
use taud::clock::MonotonicClock;

use crate::rig::Faulty;

#[global_allocator]
static GLOBAL: tau_testkit::CountingAllocator = tau_testkit::CountingAllocator;

const WARMUP_CYCLES: u64 = 1_000;
const COUNTED_CYCLES: u64 = 10_500;
const PERIOD_NS: u64 = 1_000_000;

struct Seen {
    events: u64,
    modes: u32,
    fault: Option<Mode>,
    end: StepEnd,
    cycles: u64,
    dropped: u64,
    cycle_fn_cycles: u64,
    first_fault_at: Option<u64>,
    /// Commands the cycle function applied during the counted cycles.
    applied: u64,
    /// Commands taken from the queue over the whole run (all kinds).
    taken: u64,
    /// Counted cycles with the output switched off.
    output_off_cycles: u64,
}

#[test]
fn the_real_time_cycle_does_not_allocate() {
    // The test itself must not depend on privileges: degrade when RT is not permitted.
    let extra = "[rt]\nrequired = false\nring_capacity = 256\n\
                 [safety]\nauto_arm = true\nsoft_start_s = 0.2\nstill_cycles = 20\noverruns_max = 64\n\
                 overrun_window_cycles = 64\n[device.sim]\nscenario = \"SCENARIO\"\n";
    let scenario = crate::repo_config().parent().unwrap().join("scenarios/wall-push-10n.toml");
    let path = crate::config_with("alloc", &extra.replace("SCENARIO", scenario.to_str().unwrap()));
    let cfg = DaemonConfig::load(&path).expect("config");
    assert_eq!(cfg.period_ns, PERIOD_NS);
    let settings = cfg.loop_settings();
    let (sim, mut cycle, walls) = crate::rig::sim_rig(&cfg);
    let link = Arc::new(Link::new());
    let (mut tx, mut rx) = tau_loop::ring::ring(cfg.tau.daemon.rt.ring_capacity);
    let rt_link = Arc::clone(&link);

    // A slow consumer: the ring is sometimes full, so the drop path runs too.
    let consumer_link = Arc::clone(&link);
    let consumer = std::thread::spawn(move || {
        let mut n = 0u64;
        while !consumer_link.snapshot().zeroed {
            std::thread::sleep(std::time::Duration::from_millis(400)); // > 256 records at 1 kHz
            while rx.pop().is_some() {
                n += 1;
            }
        }
        n
    });

    // The command server's stand-in: batches of every command kind, pushed while the loop runs.
    let (mut cmd_tx, cmd_rx) = taud::bridge::command_queue(taud::ipc::COMMAND_QUEUE);
    let walls0 = walls.len();
    let point_m: [f64; 3] = walls.first().map_or([0.14, 0.0, 0.0], |w| w.point_m().into());
    // The recorder, as `taud --record` starts it.
    let record_path = std::env::temp_dir().join(format!("taud-alloc-{}.taurec", std::process::id()));
    let header = taud::record::header(&cfg, &settings, 1).expect("hash");
    let (record_tx, record_rx) = tau_loop::ring::ring(taud::record::RECORD_RING);
    let recorder = taud::record::Recorder::start(&record_path, header, record_rx).expect("the recorder starts");

    let commands_link = Arc::clone(&link);
    let commander = std::thread::spawn(move || {
        let spec = WallSpec { point_m, normal: [0.0, 0.0, 1.0] };
        let mut pushed = 0u64;
        // From 50 counted cycles on: wall and stiffness commands every 100 ms. Once, after 10 050 counted cycles,
        // the output goes off for ≈ 2 cycles and on again (disarm and bumpless re-arm; under the hand's 10 N push
        // and the soft start the tool may then leave the box: a fault is expected after that point).
        while commands_link.snapshot().cycle < WARMUP_CYCLES + 50 {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        let mut toggled = false;
        while !commands_link.snapshot().zeroed {
            for c in [
                Command::SetStiffnessScale(0.5),
                Command::AddWall(spec),
                Command::MoveWall { index: walls0, wall: spec },
                Command::RemoveWall { index: walls0 },
                Command::SetStiffnessScale(1.0),
            ] {
                pushed += u64::from(cmd_tx.push(c));
            }
            if !toggled && commands_link.snapshot().cycle >= WARMUP_CYCLES + 10_050 {
                toggled = true;
                pushed += u64::from(cmd_tx.push(Command::SetOutput(false)));
                std::thread::sleep(std::time::Duration::from_millis(2));
                for c in [Command::SetOutput(true), Command::ClearFault] {
                    pushed += u64::from(cmd_tx.push(c));
                }
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        pushed
    });

    let thread = taud::rt::start(&cfg.tau.daemon.rt, move || {
        let clock = MonotonicClock;
        let mut dev = RecordingDevice::new(Faulty::new(sim, std::rc::Rc::new(ManualClock::new(0))));
        let mut core = LoopCore::new(settings);
        let mut driver = Driver::new(PERIOD_NS, clock.now_ns());
        let mut boundary = taud::record::LoopHooks::new(Some(cmd_rx), Some(record_tx));
        for _ in 0..WARMUP_CYCLES {
            driver.step_with(&mut core, &mut dev, &mut cycle, &clock, &rt_link, &mut tx, &mut boundary);
        }
        let mut modes = 0u32;
        let mut fault = None;
        let mut cycle_fn_cycles = 0u64;
        let mut first_fault_at = None;
        let mut output_off_cycles = 0u64;
        let (applied0, _) = cycle.command_counts();
        tau_testkit::arm();
        for i in 0..COUNTED_CYCLES {
            match i {
                10_200 => dev.inner_mut().freeze = true,
                10_210 => dev.inner_mut().freeze = false,
                10_300 => rt_link.request_clear(),
                _ => {}
            }
            driver.step_with(&mut core, &mut dev, &mut cycle, &clock, &rt_link, &mut tx, &mut boundary);
            cycle_fn_cycles += u64::from(core.record().cycle_fn_ran);
            output_off_cycles += u64::from(core.output_off());
            modes |= 1 << core.mode().code();
            if matches!(core.mode(), Mode::Fault(_)) {
                fault = Some(core.mode());
                first_fault_at.get_or_insert(i);
            }
        }
        rt_link.request_shutdown();
        let end = driver.step_with(&mut core, &mut dev, &mut cycle, &clock, &rt_link, &mut tx, &mut boundary);
        modes |= 1 << core.mode().code();
        tau_testkit::disarm();
        let dropped = tx.dropped();
        let applied = cycle.command_counts().0 - applied0;
        Seen {
            events: tau_testkit::events(),
            modes,
            fault,
            end,
            cycles: core.cycles(),
            dropped,
            cycle_fn_cycles,
            first_fault_at,
            applied,
            taken: boundary.taken(),
            output_off_cycles,
        }
    })
    .expect("the real-time thread starts (degraded if not permitted)");
    eprintln!("real-time: {}", thread.report);
    let seen = thread.join().expect("the loop ran");
    let received = consumer.join().unwrap();
    let pushed = commander.join().unwrap();
    eprintln!(
        "commands: {pushed} pushed, {} taken, {} applied by the cycle function in the counted cycles, output off in {} cycles",
        seen.taken, seen.applied, seen.output_off_cycles
    );

    assert_eq!(seen.events, 0, "allocations, reallocations or frees on the real-time thread after warm-up");
    assert_eq!(seen.end, StepEnd::Stopped);
    assert_eq!(seen.cycles, WARMUP_CYCLES + COUNTED_CYCLES + 1);
    // The control cycle runs every counted cycle until the output toggle after 10 050 (or the injected freeze at
    // 10 200) leads to a fault; the fault path, the clear and the re-arm run after it.
    assert!(
        seen.cycle_fn_cycles + seen.output_off_cycles >= 10_000,
        "the control cycle ran {} counted cycles ({} with the output off; first fault {:?} at {:?})",
        seen.cycle_fn_cycles,
        seen.output_off_cycles,
        seen.fault,
        seen.first_fault_at
    );
    assert!(seen.first_fault_at.is_some_and(|i| i >= 10_050), "first fault at {:?}", seen.first_fault_at);
    assert!(matches!(seen.fault, Some(Mode::Fault(_))), "a fault happened");
    for m in [Mode::Contact, Mode::SafeStop] {
        assert!(seen.modes & (1 << m.code()) != 0, "mode {m} was exercised (seen {:#b})", seen.modes);
    }
    assert!(seen.applied >= 4 * 40, "wall and stiffness commands were applied in the counted cycles: {}", seen.applied);
    assert!(seen.taken > seen.applied, "the loop's own commands (output, clear) were taken too");
    assert!(
        seen.output_off_cycles > 0 && seen.output_off_cycles < COUNTED_CYCLES,
        "the output was switched off and on again"
    );
    assert!(
        seen.dropped > 0 && received > 0,
        "both the push and the drop paths ran ({received} received, {} dropped)",
        seen.dropped
    );

    // The recording holds every cycle and replays bit for bit.
    let recorded = recorder.finish().expect("the recorder ends");
    assert_eq!((recorded.frames, recorded.dropped, recorded.error.as_deref()), (seen.cycles, 0, None), "{recorded:?}");
    let replayed = tau_setup::replay::replay(&cfg, &record_path).expect("the recording replays");
    let _ = std::fs::remove_file(&record_path);
    eprintln!("replay: {replayed:?}");
    assert_eq!(replayed.difference, None, "bit-identical");
    assert_eq!((replayed.cycles, replayed.truncated), (seen.cycles, None));
    assert!(replayed.torque_cycles >= 10_000, "torque was applied in {} replayed cycles", replayed.torque_cycles);
}
