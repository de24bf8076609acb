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

/// A service with exactly the daemon's settings, created first by somebody else who publishes on it (fake states,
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
        .max_publishers(1)
        .max_nodes(NODES_MAX)
        .enable_safe_overflow(true)
        .create()
        .unwrap();
    let forger = forged.publisher_builder().create().unwrap();
    let fake = State { version: STATE_VERSION, cycle: FAKE_CYCLE, ..State::default() };

    let p = publisher::spawn(Counting(0, false), PublisherSettings::new(names.clone())).expect("the publisher starts");
    let mut reader = Reader::<State>::new(names.clone(), "late-reader", 64).unwrap();
    let t = Instant::now();
    let mut got = Vec::new();
    while got.len() < 200 && t.elapsed() < Duration::from_secs(20) {
        // The forger publishes all along, on what it created.
        forger.send_copy(fake).unwrap();
        reader.connect().unwrap();
        while let Some(s) = reader.receive().unwrap() {
            got.push(s.cycle);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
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
