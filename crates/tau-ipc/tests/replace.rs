//! A state service that somebody else created first — with other settings, as a careless client or a hostile
//! group member could, which made the daemon's start fail (`DoesNotSupportRequestedMinBufferSize`) — is replaced
//! by the publisher, and a reader that still held the old one finds the new one by itself. One with the same
//! settings is replaced too, never joined.

use std::time::{Duration, Instant};

use tau_ipc::state::{PHASES, STATE_VERSION};
use tau_ipc::{PhaseSummary, PublisherSettings, Reader, ServiceNames, State, StateSource, publisher};

/// One state per call of `pop` after one that found nothing (the publisher drains until `None`).
struct Counting(u64, bool);

impl StateSource for Counting {
    fn pop(&mut self) -> Option<State> {
        self.1 = !self.1;
        if self.1 {
            return None;
        }
        self.0 += 1;
        Some(State { version: STATE_VERSION, cycle: self.0, ..State::default() })
    }
    fn dropped(&self) -> u64 {
        0
    }
    fn take_phase_summaries(&mut self) -> [PhaseSummary; PHASES] {
        [PhaseSummary::default(); PHASES]
    }
}

/// 200 states (or what 20 s give) read by `reader` while `forger` publishes `fake` every 2 ms.
fn read_while_forging(
    reader: &mut Reader<State>,
    forger: &iceoryx2::port::publisher::Publisher<iceoryx2::prelude::ipc::Service, State, ()>,
    fake: State,
) -> Vec<u64> {
    let t = Instant::now();
    let mut got = Vec::new();
    while got.len() < 200 && t.elapsed() < Duration::from_secs(20) {
        forger.send_copy(fake).unwrap();
        reader.connect().unwrap();
        while let Some(s) = reader.receive().unwrap() {
            got.push(s.cycle);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    got
}

#[test]
fn a_service_created_first_with_other_settings_is_replaced_and_its_reader_moves_over() {
    let names = ServiceNames::new(&format!("tau-test-{}-foreign", std::process::id())).unwrap();
    // The squatter: the daemon's state service a buffer of 1 where the daemon asks for 256.
    let node = tau_ipc::services::node("squatter").unwrap();
    let squat = node
        .service_builder(&names.state())
        .publish_subscribe::<State>()
        .history_size(1)
        .subscriber_max_buffer_size(1)
        .create()
        .unwrap();
    let mut reader = Reader::<State>::new(names.clone(), "early-reader", 1).unwrap();
    assert!(reader.connect().unwrap(), "the reader opened the squatter's service");
    drop(squat);

    let p =
        publisher::spawn(Counting(0, false), PublisherSettings::new(names.clone())).expect("the publisher replaces it");
    let t = Instant::now();
    let mut got = Vec::new();
    while got.len() < 20 && t.elapsed() < Duration::from_secs(20) {
        reader.connect().unwrap();
        while let Some(s) = reader.receive().unwrap() {
            got.push(s.cycle);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let r = p.stop().unwrap();
    assert!(
        got.len() >= 20,
        "the early reader reads the new service: {got:?} ({r:?}, {:?}, connected {})",
        reader.waiting_for(),
        reader.is_connected()
    );
    assert!(got.windows(2).all(|w| w[1] > w[0]), "{got:?}");
    drop(node);
}

/// A service the daemon's publisher could join (its settings, room for a second publisher), created first by
/// somebody else who publishes on it (fake states,
/// or a service whose management data they scribbled on where an `open` still works): the publisher does not join
/// it but creates its own, so a reader that opens the service afterwards receives the publisher's states only; and
/// nobody can add a publisher of their own to the new one.
#[test]
fn a_compatible_service_somebody_else_created_and_publishes_on_is_not_joined_but_replaced() {
    use tau_ipc::services::{HISTORY, NODES_MAX, STATE_BUFFER_MAX, STATE_SUBSCRIBERS_MAX};
    const FAKE_CYCLE: u64 = 1 << 40;
    let names = ServiceNames::new(&format!("tau-test-{}-compatible", std::process::id())).unwrap();
    let node = tau_ipc::services::node("forger").unwrap();
    let forged = node
        .service_builder(&names.state())
        .publish_subscribe::<State>()
        .history_size(HISTORY)
        .subscriber_max_buffer_size(STATE_BUFFER_MAX)
        .subscriber_max_borrowed_samples(4)
        .max_subscribers(STATE_SUBSCRIBERS_MAX)
        // Room for the daemon's publisher as well: a gateway that opened what it found would join this one.
        .max_publishers(2)
        .max_nodes(NODES_MAX)
        .enable_safe_overflow(true)
        .create()
        .unwrap();
    let forger = forged.publisher_builder().create().unwrap();
    let fake = State { version: STATE_VERSION, cycle: FAKE_CYCLE, ..State::default() };

    let p = publisher::spawn(Counting(0, false), PublisherSettings::new(names.clone())).expect("the publisher starts");
    let mut reader = Reader::<State>::new(names.clone(), "late-reader", 64).unwrap();
    // The forger publishes all along, on what it created.
    let got = read_while_forging(&mut reader, &forger, fake);
    // (Another node: the forger's still holds its registration on the removed service of this name.)
    let joiner = tau_ipc::services::node("joiner").unwrap();
    let joined = joiner.service_builder(&names.state()).publish_subscribe::<State>().open().unwrap();
    assert!(joined.publisher_builder().create().is_err(), "a second publisher on the daemon's service is refused");
    drop(joined);
    let r = p.stop().unwrap();
    assert!(got.len() >= 200, "the reader reads the publisher: {} states ({r:?})", got.len());
    assert!(!got.contains(&FAKE_CYCLE), "no forged state reaches the reader: {got:?}");
    assert!(got.windows(2).all(|w| w[1] > w[0]), "{got:?}");
    drop(forger);
    drop(forged);
}

/// Across a publisher restart (a new gateway creates its services anew), two readers that both held the old
/// service move over and then read on without a gap. iceoryx2 removes a service's files by name when the last
/// holder lets go, so the old service's last reader deletes the new one's; the publisher creates it again, and
/// keeps every service it created until it ends so that a reader of one it replaced is never that last holder
/// (else two readers took turns deleting each other's service, each reading about a second at a time).
#[test]
fn two_readers_read_on_without_a_gap_after_a_restart() {
    let names = ServiceNames::new(&format!("tau-test-{}-two-readers", std::process::id())).unwrap();
    let first = publisher::spawn(Counting(0, false), PublisherSettings::new(names.clone())).unwrap();
    let mut readers: Vec<Reader<State>> =
        (0..2).map(|i| Reader::<State>::new(names.clone(), &format!("reader-{i}"), 64).unwrap()).collect();
    // `n`: the readers polled this time, the first n (the second starts polling later after the restart, as two
    // monitors in two processes notice it at different times).
    let read_all = |readers: &mut Vec<Reader<State>>, got: &mut [Vec<(Instant, u64)>], n: usize| {
        for (r, g) in readers.iter_mut().zip(got.iter_mut()).take(n) {
            r.connect().unwrap();
            while let Some(s) = r.receive().unwrap() {
                g.push((Instant::now(), s.cycle));
            }
        }
    };
    let mut before = vec![Vec::new(), Vec::new()];
    let t = Instant::now();
    while before.iter().any(|g| g.len() < 50) && t.elapsed() < Duration::from_secs(10) {
        read_all(&mut readers, &mut before, 2);
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(before.iter().all(|g| g.len() >= 50), "both read the first publisher");
    first.stop().unwrap();
    // The new publisher counts from 1_000_000: its states are told from the first's.
    let second = publisher::spawn(Counting(1_000_000, false), PublisherSettings::new(names.clone())).unwrap();
    let restart = Instant::now();
    let mut after = vec![Vec::new(), Vec::new()];
    while restart.elapsed() < Duration::from_secs(12) {
        // Reader 0 from the restart on, reader 1 from 0.5 s after it.
        let n = if restart.elapsed() < Duration::from_millis(500) { 1 } else { 2 };
        read_all(&mut readers, &mut after, n);
        std::thread::sleep(Duration::from_millis(2));
    }
    let r = second.stop().unwrap();
    for (i, g) in after.iter().enumerate() {
        let per_s: Vec<usize> = (0..12)
            .map(|k| g.iter().filter(|(at, c)| *c > 1_000_000 && at.duration_since(restart).as_secs() == k).count())
            .collect();
        eprintln!("reader {i}: new states per second after the restart {per_s:?}");
        let new: Vec<&(Instant, u64)> = g.iter().filter(|(_, c)| *c > 1_000_000).collect();
        let first_new = new.first().map(|(at, _)| at.duration_since(restart));
        assert!(first_new.is_some_and(|d| d < Duration::from_secs(6)), "reader {i} moved over: {first_new:?} ({r:?})");
        // From 6 s on, no gap longer than 0.3 s.
        let settled: Vec<Instant> =
            new.iter().map(|(at, _)| *at).filter(|at| at.duration_since(restart) >= Duration::from_secs(6)).collect();
        let gap = settled.windows(2).map(|w| w[1].duration_since(w[0])).max().unwrap_or(Duration::MAX);
        assert!(
            settled.len() > 100 && gap < Duration::from_millis(300),
            "reader {i}: {} states, longest gap {gap:?}",
            settled.len()
        );
    }
}

/// While the publisher runs, a member of the runtime folder's group removes its state service's files and creates a
/// service of their own under the name, publishing forged states: within the publisher's next check (1 s) the
/// name leads to its own service again, and a reader that opens it then receives no forged state.
#[test]
fn a_service_forged_under_the_name_of_a_running_one_is_replaced() {
    use tau_ipc::services::{HISTORY, NODES_MAX, STATE_BUFFER_MAX, STATE_SUBSCRIBERS_MAX};
    const FAKE_CYCLE: u64 = 1 << 41;
    let names = ServiceNames::new(&format!("tau-test-{}-forged-later", std::process::id())).unwrap();
    let p = publisher::spawn(Counting(0, false), PublisherSettings::new(names.clone())).expect("the publisher starts");
    let node = tau_ipc::services::node("forger-later").unwrap();
    #[allow(unsafe_code)]
    // SAFETY: a test of what another local user can do; the publisher is in this process and survives it.
    let removed =
        unsafe { node.force_remove_service(&names.state(), iceoryx2::prelude::MessagingPattern::PublishSubscribe) };
    assert!(removed.unwrap(), "the forger removed the service's files");
    let forged = node
        .service_builder(&names.state())
        .publish_subscribe::<State>()
        .history_size(HISTORY)
        .subscriber_max_buffer_size(STATE_BUFFER_MAX)
        .max_subscribers(STATE_SUBSCRIBERS_MAX)
        .max_publishers(2)
        .max_nodes(NODES_MAX)
        .create()
        .unwrap();
    let forger = forged.publisher_builder().create().unwrap();
    let fake = State { version: STATE_VERSION, cycle: FAKE_CYCLE, ..State::default() };
    let t = Instant::now();
    while t.elapsed() < Duration::from_millis(2500) {
        forger.send_copy(fake).unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    let mut reader = Reader::<State>::new(names.clone(), "reader-after", 64).unwrap();
    let got = read_while_forging(&mut reader, &forger, fake);
    let r = p.stop().unwrap();
    assert!(got.len() >= 200, "the reader reads the publisher: {} states ({r:?})", got.len());
    assert!(!got.contains(&FAKE_CYCLE), "no forged state reaches the reader: {got:?}");
    drop(forger);
    drop(forged);
}

/// Somebody who removes the publisher's state service again and again makes it create the services again each
/// time, keeping the replaced ones, up to a bound: then it ends with an error that says why (the daemon starts a
/// new gateway), rather than map ever more segments.
#[test]
fn a_publisher_whose_services_are_removed_again_and_again_ends_with_a_reason() {
    let names = ServiceNames::new(&format!("tau-test-{}-removed", std::process::id())).unwrap();
    let p = publisher::spawn(Counting(0, false), PublisherSettings::new(names.clone())).expect("the publisher starts");
    let node = tau_ipc::services::node("remover").unwrap();
    let t = Instant::now();
    let mut removals = 0;
    while p.is_running() && t.elapsed() < Duration::from_secs(60) {
        #[allow(unsafe_code)]
        // SAFETY: a test of what another local user can do; the publisher is in this process and survives it.
        let removed =
            unsafe { node.force_remove_service(&names.state(), iceoryx2::prelude::MessagingPattern::PublishSubscribe) };
        removals += usize::from(removed.unwrap_or(false));
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(!p.is_running(), "the publisher ended ({removals} removals in {:?})", t.elapsed());
    let e = p.stop().expect_err("with an error").to_string();
    assert!(e.contains("replaced 16 times"), "{e}");
    assert!(removals >= 16, "{removals}");
}
