//! The per-wall contact state machine: every state × event, the classification thresholds, hysteresis against
//! chatter, and the rejected configurations.
//!
//! Not here: the force estimate and the reference (`render`).

use tau_haptics::contact::{classify, transition};
use tau_haptics::{ContactConfig, ContactConfigError, ContactState, WallEvent};

const N: u32 = 5;

fn config() -> ContactConfig {
    ContactConfig { release_cycles: N, ..ContactConfig::default() }
}

#[test]
fn every_state_and_event() {
    use ContactState::{Contact, Free};
    use WallEvent::{Inside, Near, NearPulled, Outside};
    let table = [
        (Free, Inside, Contact { pulled_cycles: 0 }),
        (Free, Near, Free),
        (Free, NearPulled, Free),
        (Free, Outside, Free),
        (Contact { pulled_cycles: 0 }, Inside, Contact { pulled_cycles: 0 }),
        (Contact { pulled_cycles: 0 }, Near, Contact { pulled_cycles: 0 }),
        (Contact { pulled_cycles: 0 }, NearPulled, Contact { pulled_cycles: 1 }),
        (Contact { pulled_cycles: 0 }, Outside, Free),
        (Contact { pulled_cycles: N - 2 }, Inside, Contact { pulled_cycles: 0 }),
        (Contact { pulled_cycles: N - 2 }, Near, Contact { pulled_cycles: 0 }),
        (Contact { pulled_cycles: N - 2 }, NearPulled, Contact { pulled_cycles: N - 1 }),
        (Contact { pulled_cycles: N - 2 }, Outside, Free),
        (Contact { pulled_cycles: N - 1 }, Inside, Contact { pulled_cycles: 0 }),
        (Contact { pulled_cycles: N - 1 }, Near, Contact { pulled_cycles: 0 }),
        (Contact { pulled_cycles: N - 1 }, NearPulled, Free),
        (Contact { pulled_cycles: N - 1 }, Outside, Free),
        // A count beyond the bound (e.g. after a configuration change) still releases, never overflows.
        (Contact { pulled_cycles: u32::MAX }, NearPulled, Free),
    ];
    for (state, event, expected) in table {
        assert_eq!(transition(state, event, &config()), expected, "{state:?} × {event:?}");
    }
    // One pulling cycle releases when release_cycles = 1.
    let one = ContactConfig { release_cycles: 1, ..config() };
    assert_eq!(transition(Contact { pulled_cycles: 0 }, NearPulled, &one), Free);
}

#[test]
fn classification_thresholds() {
    use WallEvent::{Inside, Near, NearPulled, Outside};
    let c = config();
    let (enter, escape, pull) = (c.enter_threshold_m, c.escape_distance_m, c.release_threshold_n);
    let table = [
        // (penetration m, normal force N, event)
        (enter * 1.01, 0.0, Inside),
        (enter * 1.01, -100.0, Inside), // pulled while deep: still pushing into the surface, does not count
        (enter, 0.0, Near),             // exactly at the threshold: not entered
        (0.0, 10.0, Near),
        (0.0, -pull, Near), // exactly at the release threshold: not pulled
        (0.0, -pull * 1.01, NearPulled),
        (c.release_depth_m, -pull * 1.01, NearPulled), // at the release depth: counts
        (c.release_depth_m * 1.01, -pull * 1.01, Near), // deeper: the controller stopping a rebound, not a leave
        (enter, -pull * 1.01, Near),
        (-escape, -pull * 1.01, NearPulled),
        (-escape * 1.01, 0.0, Outside),
        (-escape * 1.01, -100.0, Outside),
        (f64::NAN, -100.0, NearPulled),
        (f64::NAN, 0.0, Near),
        (0.0, f64::NAN, Near),
    ];
    for (depth, force, expected) in table {
        assert_eq!(classify(depth, force, &c), expected, "penetration {depth} m, force {force} N");
    }
}

/// Runs one wall's state machine over a signal; returns the number of state changes Free ↔ Contact.
fn switches(config: &ContactConfig, start: ContactState, samples: impl Iterator<Item = (f64, f64)>) -> usize {
    let mut state = start;
    let mut count = 0;
    for (depth, force) in samples {
        let next = transition(state, classify(depth, force, config), config);
        if next.is_contact() != state.is_contact() {
            count += 1;
        }
        state = next;
    }
    count
}

#[test]
fn no_chatter_on_small_oscillations() {
    let c = config();
    let cycles = 10_000;
    // Penetration oscillating around the surface with 80 % of the entry threshold (noise or tremor), with the
    // force a stiff controller would produce: never enters.
    let wobble = |k: usize| 0.8 * c.enter_threshold_m * (k as f64 * 0.37).sin();
    let stiff = |d: f64| 2e4 * d;
    assert_eq!(switches(&c, ContactState::Free, (0..cycles).map(|k| (wobble(k), stiff(wobble(k))))), 0);
    // In contact, the same wobble with a force whose sign flips every N − 1 cycles (beyond the threshold both
    // ways): never releases.
    let flicker = |k: usize| if (k / (N as usize - 1)).is_multiple_of(2) { -2.0 } else { 2.0 };
    let held = ContactState::Contact { pulled_cycles: 0 };
    assert_eq!(switches(&c, held, (0..cycles).map(|k| (wobble(k), flicker(k)))), 0);
    // A pull that stays for N cycles releases exactly once, at the N-th.
    let mut state = held;
    for k in 1..=N {
        state = transition(state, classify(0.0, -2.0, &c), &c);
        assert_eq!(state.is_contact(), k < N, "cycle {k}");
    }
    // An oscillation larger than the threshold, slower than the release: one entry and one release per period,
    // not one per sample.
    let period = 100;
    let tap = |k: usize| 5.0 * c.enter_threshold_m * (std::f64::consts::TAU * k as f64 / period as f64).sin();
    let n = switches(&c, ContactState::Free, (0..cycles).map(|k| (tap(k), stiff(tap(k)))));
    assert_eq!(n, 2 * cycles / period, "switches for a {period}-cycle tapping");
}

#[test]
fn rejected_configurations() {
    let ok = ContactConfig::default();
    assert_eq!(ok.validate(), Ok(()));
    let cases = [
        (ContactConfig { enter_threshold_m: 0.0, ..ok }, ContactConfigError::EnterThreshold(0.0), "enter_threshold_m"),
        (ContactConfig { enter_threshold_m: f64::NAN, ..ok }, ContactConfigError::EnterThreshold(f64::NAN), "positive"),
        (
            ContactConfig { release_threshold_n: -0.1, ..ok },
            ContactConfigError::ReleaseThreshold(-0.1),
            "release_threshold_n",
        ),
        (
            ContactConfig { release_cycles: 0, ..ok },
            ContactConfigError::ReleaseCycles,
            "release_cycles must be at least 1",
        ),
        (
            ContactConfig { escape_distance_m: f64::INFINITY, ..ok },
            ContactConfigError::EscapeDistance(f64::INFINITY),
            "escape_distance_m",
        ),
        (
            ContactConfig { release_depth_m: 2e-4, ..ok },
            ContactConfigError::ReleaseDepth { value: 2e-4, enter_threshold_m: 3e-5 },
            "release_depth_m must be a depth in metres from 0 to enter_threshold_m (0.00003), got 0.0002",
        ),
        (
            ContactConfig { release_depth_m: f64::NAN, ..ok },
            ContactConfigError::ReleaseDepth { value: f64::NAN, enter_threshold_m: 3e-5 },
            "release_depth_m",
        ),
    ];
    for (config, expected, message) in cases {
        let e = config.validate().unwrap_err();
        // NaN ≠ NaN: compare the variant through its message.
        assert_eq!(e.to_string(), expected.to_string());
        assert!(e.to_string().contains(message), "{e}");
    }
}
