//! The loop's ring → `RingSource` → the state publisher → subscribers, over real iceoryx2 services in this
//! process: a stream of 10 000 records at the loop's 1 kHz pace arrives with consecutive counters; a late
//! subscriber gets the present state at once; subscribers attach and detach while the stream goes on without
//! the loop's side noticing; fault transitions are announced.
//!
//! Not here: the daemon's publisher wiring (`ipc.rs`), the binary (`cli.rs`).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use tau_ipc::services::FAULT_CLEARED_EVENT;
use tau_ipc::{FaultListener, PublisherSettings, Reader, ServiceNames, State, Stats, publisher};
use tau_loop::Telemetry;
use tau_loop::ring::{Producer, ring};
use taud::bridge::RingSource;

fn names(test: &str) -> ServiceNames {
    ServiceNames::new(&format!("tau-test-{}-{test}", std::process::id())).unwrap()
}

fn record(cycle: u64) -> Telemetry {
    let mut r = Telemetry { cycle, t_ns: cycle * 1_000_000, mode: 2, ..Default::default() };
    r.q_rad[0] = cycle as f64 * 1e-3;
    r.phase_ns[6] = 20_000 + (cycle % 100) as u32;
    r
}

/// Pushes `n` records, `burst` at a time every `pause` (the loop's pace: 1 kHz is 1 per ms).
fn feed(mut tx: Producer<Telemetry>, n: u64, burst: u64, pause: Duration) -> std::thread::JoinHandle<u64> {
    std::thread::spawn(move || {
        let mut refused = 0;
        for c in 1..=n {
            if !tx.push(record(c)) {
                refused += 1;
            }
            if c % burst == 0 {
                std::thread::sleep(pause);
            }
        }
        refused
    })
}

/// Receives until `stop` says so (and the queue is empty), returning the cycle counters in order.
fn receive_until(reader: &mut Reader<State>, mut stop: impl FnMut(&[u64]) -> bool) -> Vec<u64> {
    let mut cycles = Vec::new();
    loop {
        match reader.receive().unwrap() {
            Some(s) => cycles.push(s.cycle),
            None if stop(&cycles) => return cycles,
            None => std::thread::sleep(Duration::from_micros(200)),
        }
    }
}

#[test]
fn a_stream_of_ten_thousand_records_arrives_with_consecutive_counters() {
    const N: u64 = 10_000;
    let names = names("stream");
    let (tx, rx) = ring(4096);
    let publisher = publisher::spawn(RingSource::new(rx), PublisherSettings::new(names.clone())).unwrap();
    let mut reader = Reader::<State>::new(names.clone(), "stream-reader", 256).unwrap();
    assert!(reader.connect().unwrap(), "the daemon created the service before spawn returned");
    // One record per ms, the loop's rate: 10 s. (The subscriber's queue, 256 samples, is the daemon's
    // allowance for a reader descheduled by 256 ms at 1 kHz; feeding faster shrinks it and measures the
    // test machine's scheduler instead.)
    let feeder = feed(tx, N, 1, Duration::from_millis(1));
    let deadline = Instant::now() + Duration::from_secs(60);
    let cycles = receive_until(&mut reader, |c| c.last() == Some(&N) || Instant::now() > deadline);
    let refused = feeder.join().unwrap();
    let report = publisher.stop().unwrap();

    let consecutive = cycles.windows(2).filter(|w| w[1] == w[0] + 1).count() + 1;
    let share = consecutive as f64 / N as f64;
    eprintln!(
        "received {} of {N}, {consecutive} consecutive ({:.3} %), ring refused {refused}, published {}",
        cycles.len(),
        share * 100.0,
        report.published
    );
    assert_eq!(cycles.first(), Some(&1));
    assert_eq!(cycles.last(), Some(&N));
    assert!(cycles.windows(2).all(|w| w[1] > w[0]), "in order, no duplicates");
    assert!(share >= 0.999, "only {consecutive} of {N} consecutive");
    // Every record is accounted for: published, or dropped by the ring and counted there.
    assert_eq!(report.published + report.ring_dropped, N);
    assert_eq!(report.ring_dropped, refused);
    assert_eq!(report.publish_failed, 0);
}

#[test]
fn a_late_subscriber_sees_the_present_state_at_once() {
    let names = names("late");
    let (mut tx, rx) = ring(1024);
    let publisher = publisher::spawn(RingSource::new(rx), PublisherSettings::new(names.clone())).unwrap();
    for c in 1..=500 {
        assert!(tx.push(record(c)));
    }
    while publisher.published() < 500 {
        std::thread::sleep(Duration::from_millis(1));
    }
    // The loop is quiet now: the history (1 sample) is all a new subscriber can get.
    let mut reader = Reader::<State>::new(names.clone(), "late-reader", 16).unwrap();
    assert!(reader.connect().unwrap());
    let deadline = Instant::now() + Duration::from_secs(10);
    let first = loop {
        if let Some(s) = reader.receive().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "no history sample");
        std::thread::sleep(Duration::from_millis(1));
    };
    assert_eq!(first.cycle, 500, "the present state, not an old one");
    assert_eq!(first.q_rad[0], 0.5);
    assert_eq!(first.version, tau_ipc::state::STATE_VERSION);
    assert_eq!(reader.receive().unwrap(), None, "history is one sample");
    // The statistics service also has its present value.
    let mut stats = Reader::<Stats>::new(names, "late-stats", 4).unwrap();
    assert!(stats.connect().unwrap());
    drop(publisher); // the final drain publishes a last summary
    let s = stats.receive().unwrap().expect("a statistics sample");
    assert_eq!((s.published, s.cycle, s.ring_dropped), (500, 500, 0));
    let cycle_phase = &s.phases[6];
    assert!(cycle_phase.count > 0 && (20_000..=20_100).contains(&cycle_phase.max_ns), "{cycle_phase:?}");
}

#[test]
fn subscribers_attach_and_detach_twenty_times_while_publishing() {
    let names = names("attach");
    let (mut tx, rx) = ring(8192);
    let publisher = publisher::spawn(RingSource::new(rx), PublisherSettings::new(names.clone())).unwrap();
    let running = Arc::new(AtomicBool::new(true));
    let feeder = {
        let running = Arc::clone(&running);
        std::thread::spawn(move || {
            let (mut c, mut refused) = (0u64, 0u64);
            while running.load(Ordering::Relaxed) {
                c += 1;
                if !tx.push(record(c)) {
                    refused += 1;
                }
                std::thread::sleep(Duration::from_millis(1));
            }
            (c, refused)
        })
    };
    let mut last_seen = 0;
    for i in 0..20 {
        let mut reader = Reader::<State>::new(names.clone(), &format!("attach-{i}"), 64).unwrap();
        assert!(reader.connect().unwrap());
        let cycles = receive_until(&mut reader, |c| c.len() >= 5);
        assert!(cycles[0] >= last_seen, "attach {i}: went back from {last_seen} to {}", cycles[0]);
        last_seen = *cycles.last().unwrap();
        assert!(cycles.windows(2).all(|w| w[1] == w[0] + 1), "attach {i}: {cycles:?}");
    }
    running.store(false, Ordering::Relaxed);
    let (sent, refused) = feeder.join().unwrap();
    let report = publisher.stop().unwrap();
    assert_eq!(refused, 0, "the loop's side never found the ring full");
    assert_eq!((report.published, report.publish_failed), (sent, 0));
}

#[test]
fn fault_transitions_are_announced_on_the_event_service() {
    let names = names("faults");
    let (mut tx, rx) = ring(64);
    let publisher = publisher::spawn(RingSource::new(rx), PublisherSettings::new(names.clone())).unwrap();
    let listener = FaultListener::open(&names, "fault-listener").unwrap().expect("the daemon created it");
    let modes = [(2, 0), (4, 5), (4, 5), (0, 0), (1, 0)];
    for (i, (mode, cause)) in modes.into_iter().enumerate() {
        assert!(tx.push(Telemetry { cycle: i as u64 + 1, mode, fault: cause, ..Default::default() }));
    }
    let mut ids = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    while ids.len() < 2 && Instant::now() < deadline {
        ids.extend(listener.wait(Duration::from_millis(50)).unwrap());
    }
    ids.sort_unstable();
    assert_eq!(ids, vec![5, FAULT_CLEARED_EVENT], "enter (cause 5, joint limit) and leave, once each");
    assert_eq!(publisher.stop().unwrap().fault_events, 2);
}
