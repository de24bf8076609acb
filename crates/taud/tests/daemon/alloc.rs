//! The proof that the cycle does not allocate: a counting global allocator, armed only on the real-time
//! thread after warm-up, while the real machinery runs — `rt::start` (SCHED_FIFO when permitted, locked memory,
//! blocked signals), `clock_nanosleep` deadlines, the loopback device, the stand-in cycle with real FK and IK,
//! Free ⇄ Contact, an injected stale-encoder fault, a clear and re-arm, a full ring dropping records, and the
//! shutdown to SafeStop. Counted: allocations, reallocations and frees, all of which must be zero.
//!
//! Not here: the logic of those paths (tau-loop's tests).

use std::sync::Arc;

use tau_device::{LoopbackDevice, LoopbackParams};
use tau_loop::{Clock, Driver, FaultCause, Link, LoopCore, Mode, StepEnd};
use taud::clock::MonotonicClock;
use taud::config::DaemonConfig;
use taud::demo::DemoCycle;

#[global_allocator]
static GLOBAL: tau_testkit::CountingAllocator = tau_testkit::CountingAllocator;

const WARMUP_CYCLES: u64 = 1_000;
const COUNTED_CYCLES: u64 = 12_000;
const PERIOD_NS: u64 = 250_000;

struct Seen {
    events: u64,
    modes: u32,
    fault: Option<Mode>,
    end: StepEnd,
    cycles: u64,
    dropped: u64,
}

#[test]
fn the_real_time_cycle_does_not_allocate() {
    // The test itself must not depend on privileges: degrade when RT is not permitted.
    let extra = "[rt]\nrequired = false\nring_capacity = 256\n\
                 [safety]\nauto_arm = true\nstill_cycles = 20\noverruns_max = 64\noverrun_window_cycles = 64\n";
    let path = crate::config_with("alloc", extra);
    let text = std::fs::read_to_string(&path).unwrap();
    let quick = text.replacen("\nperiod_s = 0.001 ", "\nperiod_s = 0.00025 ", 1);
    assert_ne!(quick, text, "the fixture edit (a 250 µs period) applies");
    std::fs::write(&path, quick).unwrap();
    let cfg = DaemonConfig::load(&path).expect("config");
    assert_eq!(cfg.period_ns, PERIOD_NS);
    let settings = cfg.loop_settings();
    let period_s = PERIOD_NS as f64 * 1e-9;
    let kin = cfg.tau.kinematics.clone();
    let mut dev =
        LoopbackDevice::new(LoopbackParams { period_s, q0_rad: kin.home_joints().into(), ..Default::default() });
    let mut law = DemoCycle::new(kin, period_s);
    let link = Arc::new(Link::new());
    let (mut tx, mut rx) = tau_loop::ring::ring(cfg.tau.daemon.rt.ring_capacity);
    let rt_link = Arc::clone(&link);

    // A slow consumer: the ring is sometimes full, so the drop path runs too.
    let consumer_link = Arc::clone(&link);
    let consumer = std::thread::spawn(move || {
        let mut n = 0u64;
        while !consumer_link.snapshot().zeroed {
            std::thread::sleep(std::time::Duration::from_millis(100));
            while rx.pop().is_some() {
                n += 1;
            }
        }
        n
    });

    let thread = taud::rt::start(&cfg.tau.daemon.rt, move || {
        let clock = MonotonicClock;
        let mut core = LoopCore::new(settings);
        let mut driver = Driver::new(PERIOD_NS, clock.now_ns());
        for _ in 0..WARMUP_CYCLES {
            driver.step(&mut core, &mut dev, &mut law, &clock, &rt_link, &mut tx);
        }
        let mut modes = 0u32;
        let mut fault = None;
        tau_testkit::arm();
        for i in 0..COUNTED_CYCLES {
            match i {
                2_000 => dev.freeze_encoders(true),
                2_010 => dev.freeze_encoders(false),
                8_000 => rt_link.request_clear(),
                _ => {}
            }
            driver.step(&mut core, &mut dev, &mut law, &clock, &rt_link, &mut tx);
            modes |= 1 << core.mode().code();
            if matches!(core.mode(), Mode::Fault(_)) {
                fault = Some(core.mode());
            }
        }
        rt_link.request_shutdown();
        let end = driver.step(&mut core, &mut dev, &mut law, &clock, &rt_link, &mut tx);
        modes |= 1 << core.mode().code();
        tau_testkit::disarm();
        Seen { events: tau_testkit::events(), modes, fault, end, cycles: core.cycles(), dropped: tx.dropped() }
    })
    .expect("the real-time thread starts (degraded if not permitted)");
    eprintln!("real-time: {}", thread.report);
    let seen = thread.join().expect("the loop ran");
    let received = consumer.join().unwrap();

    assert_eq!(seen.events, 0, "allocations, reallocations or frees on the real-time thread after warm-up");
    assert_eq!(seen.end, StepEnd::Stopped);
    assert_eq!(seen.cycles, WARMUP_CYCLES + COUNTED_CYCLES + 1);
    assert_eq!(seen.fault, Some(Mode::Fault(FaultCause::StaleEncoder)), "the injected fault happened");
    // Init is passed through inside the clearing cycle (Fault → Init → Ready), so it never ends a cycle here.
    for m in [Mode::Ready, Mode::Free, Mode::Contact, Mode::SafeStop] {
        assert!(seen.modes & (1 << m.code()) != 0, "mode {m} was exercised (seen {:#b})", seen.modes);
    }
    assert!(
        seen.dropped > 0 && received > 0,
        "both the push and the drop paths ran ({received} received, {} dropped)",
        seen.dropped
    );
}
