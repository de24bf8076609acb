//! A state service that somebody else created first — with other settings, as a careless client or a hostile
//! group member could, which made the daemon's start fail (`DoesNotSupportRequestedMinBufferSize`) — is replaced
//! by the publisher, and a reader that still held the old one finds the new one by itself.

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
