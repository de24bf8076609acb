//! The simulated drives frame by frame, time passed in by hand: SYNC answers, torques applied on receipt,
//! the watchdog, and every fault's effect on what goes on the bus.
//!
//! Not here: real time and sockets (the HIL tests run `tau-simdev` on vcan).

use std::path::Path;

use tau_can::RxData;
use tau_protocol::{Frame, Message, Plan};
use tau_simdev::fault::Fault;
use tau_simdev::{DriveEvent, FLOOD_ID, SimDrive};

fn repo(p: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(p)
}

fn drive(faults: &[&str]) -> (SimDrive, Plan, f64) {
    let settings = tau_config::can::load_can(&repo("config/can-classic.toml")).unwrap();
    let setup = tau_setup::Setup::load(&repo("config/tau.toml")).unwrap();
    let plant = tau_simdev::plant(&setup, None, &settings.plan).unwrap();
    let faults = faults.iter().map(|f| f.parse::<Fault>().unwrap()).collect();
    (
        SimDrive::new(settings.plan.clone(), plant, settings.drive_watchdog_s, faults),
        settings.plan,
        settings.drive_watchdog_s,
    )
}

fn sync(d: &mut SimDrive, plan: &Plan, t_s: f64, counter: u8) -> Vec<Frame> {
    let mut out = Vec::new();
    d.on_frame(t_s, &RxData::from(&plan.sync_frame(counter)), &mut out);
    out
}

fn torque(d: &mut SimDrive, plan: &Plan, t_s: f64, counter: u8, nm: f64) -> Option<DriveEvent> {
    let mut frames = [Frame::empty(0, 0, false); 6];
    plan.encode_torques(&[nm; 6], counter, &mut frames);
    let mut out = Vec::new();
    let mut event = None;
    for f in &frames[..2] {
        event = event.or(d.on_frame(t_s, &RxData::from(f), &mut out));
    }
    assert!(out.is_empty());
    event
}

/// (counter, raw joint-1 count) of an encoder answer.
fn joint1(plan: &Plan, frames: &[Frame]) -> Vec<(u8, i64)> {
    frames
        .iter()
        .filter_map(|f| match plan.decode(u32::from(f.id), false, f.fd, f.data()) {
            Ok(Message::Encoder(e)) if e.frame == 0 => Some((e.counter, e.raw[0])),
            _ => None,
        })
        .collect()
}

#[test]
fn a_sync_is_answered_with_the_plants_angles_and_its_counter() {
    let (mut d, plan, _) = drive(&[]);
    let out = sync(&mut d, &plan, 0.0, 7);
    assert_eq!(out.iter().map(|f| f.id).collect::<Vec<_>>(), [0x181, 0x182]);
    let q = d.plant().encoders().unwrap();
    let (counter, count) = joint1(&plan, &out)[0];
    assert_eq!(counter, 7);
    assert!((plan.axes()[0].counts_to_rad(count) - q[0]).abs() < 1e-9);
}

#[test]
fn torques_apply_on_receipt_and_stale_ones_are_ignored() {
    let (mut d, plan, _) = drive(&[]);
    sync(&mut d, &plan, 0.0, 1);
    torque(&mut d, &plan, 0.0005, 2, 0.25);
    assert_eq!(d.held_nm(), [0.25; 6]);
    torque(&mut d, &plan, 0.0006, 200, 1.0);
    assert_eq!(d.held_nm(), [0.25; 6], "counter 200 after SYNC 1 is not this cycle's");
    assert_eq!(d.stats().stale_torque_frames, 2);
}

#[test]
fn the_watchdog_zeroes_the_torque_after_its_time_and_a_new_frame_releases_it() {
    let (mut d, plan, watchdog_s) = drive(&[]);
    sync(&mut d, &plan, 0.0, 1);
    torque(&mut d, &plan, 0.0, 1, 0.5);
    assert_eq!(d.tick(watchdog_s - 1e-4), None);
    assert_eq!(d.held_nm(), [0.5; 6]);
    match d.tick(watchdog_s + 1e-3) {
        Some(DriveEvent::WatchdogTripped { since_torque_s, held_nm }) => {
            assert!((since_torque_s - watchdog_s - 1e-3).abs() < 1e-12);
            assert_eq!(held_nm, [0.5; 6]);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(d.held_nm(), [0.0; 6]);
    assert_eq!(d.tick(watchdog_s + 2e-3), None, "trips once");
    assert_eq!(torque(&mut d, &plan, 0.03, 1, 0.1), Some(DriveEvent::WatchdogReleased));
    assert_eq!(d.held_nm(), [0.1; 6]);
}

#[test]
fn drop_silent_repeat_and_flood_change_what_is_sent() {
    let (mut d, plan, _) = drive(&["drop@2+1", "repeat@3+1", "flood=5@4+1", "silent@5"]);
    assert_eq!(sync(&mut d, &plan, 0.0, 1).len(), 2);
    assert!(sync(&mut d, &plan, 0.001, 2).is_empty(), "dropped");
    let repeated = sync(&mut d, &plan, 0.002, 3);
    assert_eq!(joint1(&plan, &repeated)[0].0, 1, "the previous answer again, counter 1");
    let flooded = sync(&mut d, &plan, 0.003, 4);
    assert_eq!(flooded.len(), 7);
    assert_eq!(flooded.iter().filter(|f| f.id == FLOOD_ID).count(), 5);
    assert!(sync(&mut d, &plan, 0.004, 5).is_empty(), "silent");
    assert!(sync(&mut d, &plan, 0.005, 6).is_empty(), "silent to the end");
}

#[test]
fn stuck_jump_and_delay_change_the_answers() {
    let (mut d, plan, _) = drive(&["stuck@2+2", "jump=1000@5+1", "delay=5@6+1"]);
    let first = joint1(&plan, &sync(&mut d, &plan, 0.0, 1))[0].1;
    // Let the plant move (no torque: it falls).
    for i in 0..30 {
        d.tick(f64::from(i) * 1e-3);
    }
    let stuck = joint1(&plan, &sync(&mut d, &plan, 0.03, 2));
    for i in 30..60 {
        d.tick(f64::from(i) * 1e-3);
    }
    let still_stuck = joint1(&plan, &sync(&mut d, &plan, 0.06, 3));
    assert_eq!((stuck[0].0, still_stuck[0].0), (2, 3), "the counter advances");
    assert_eq!(stuck[0].1, still_stuck[0].1, "the count does not");
    let moving = joint1(&plan, &sync(&mut d, &plan, 0.061, 4))[0].1;
    assert_ne!(moving, still_stuck[0].1, "released: the fall shows ({first} → {moving})");
    let jumped = joint1(&plan, &sync(&mut d, &plan, 0.062, 5))[0].1;
    assert!((jumped - moving - 1000).abs() <= 2, "{moving} → {jumped}");
    assert!(sync(&mut d, &plan, 0.063, 6).is_empty(), "delayed");
    let mut out = Vec::new();
    d.release_delayed(0.067, &mut out);
    assert!(out.is_empty(), "not yet");
    d.release_delayed(0.068, &mut out);
    assert_eq!(joint1(&plan, &out)[0].0, 6, "the late answer carries its own counter");
}

#[test]
fn lockstep_puts_each_answer_on_the_bus_before_its_period_and_takes_one_period_per_sync() {
    use tau_can::MemoryBus;
    use tau_simdev::lockstep::{SendCounts, lockstep_frame};
    let (mut d, plan, _) = drive(&[]);
    let period_s = plan.spec().period_s;
    let (mut bus, mut out, mut counts) = (MemoryBus::new(64), Vec::new(), SendCounts::default());
    let mut torques = [Frame::empty(0, 0, false); 6];
    // A burst as a daemon that ran ahead leaves it: SYNC 1, the torques of cycle 2, SYNC 2, …, SYNC 4.
    let q_start = d.plant().encoders().unwrap();
    for k in 1..=4u8 {
        let q_before = d.plant().encoders().unwrap();
        let (_, step_s) =
            lockstep_frame(&mut d, &mut bus, &RxData::from(&plan.sync_frame(k)), &mut out, 0.0, &mut counts);
        assert!(step_s.is_some_and(|s| s >= 0.0), "a SYNC takes a period");
        assert!(out.is_empty(), "nothing left waiting behind the period");
        let sent = bus.take_sent();
        let (counter, count) = joint1(&plan, &sent)[0];
        assert_eq!(counter, k);
        assert!((plan.axes()[0].counts_to_rad(count) - q_before[0]).abs() < 1e-5, "the angles before the period");
        assert_eq!(d.stats().ticks, u64::from(k), "exactly one period per SYNC");
        assert!((d.plant().time_s() - f64::from(k) * period_s).abs() < 1e-12);
        plan.encode_torques(&[0.05 * f64::from(k); 6], k.wrapping_add(1), &mut torques);
        for f in &torques[..2] {
            let (_, step_s) = lockstep_frame(&mut d, &mut bus, &RxData::from(f), &mut out, 0.0, &mut counts);
            assert_eq!(step_s, None, "a torque frame takes no period");
        }
        let held = d.held_nm();
        assert!(
            held.iter().all(|t| (t - 0.05 * f64::from(k)).abs() < 1e-3),
            "applied before the next period: {held:?}"
        );
    }
    assert_eq!(counts, SendCounts { sent: 8, failures: 0 }, "two encoder frames per SYNC");
    assert_ne!(d.plant().encoders().unwrap(), q_start, "the plant moved under the torques");
}

#[test]
fn held_until_torque_the_plant_stands_then_runs() {
    let (d, plan, _) = drive(&[]);
    let mut d = d.held_until_torque();
    let first = joint1(&plan, &sync(&mut d, &plan, 0.0, 1))[0].1;
    for i in 0..50 {
        d.tick(f64::from(i) * 1e-3);
    }
    assert_eq!(joint1(&plan, &sync(&mut d, &plan, 0.05, 2))[0].1, first, "held: no fall without torque");
    assert_eq!((d.stats().ticks, d.plant().time_s()), (0, 0.0), "its clock stands");
    torque(&mut d, &plan, 0.051, 3, 0.01);
    for i in 51..80 {
        d.tick(f64::from(i) * 1e-3);
    }
    assert!(d.stats().ticks > 0 && d.plant().time_s() > 0.0, "taken by the first torque: the plant runs");
}
