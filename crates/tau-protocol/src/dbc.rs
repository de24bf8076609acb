//! The plan as a DBC file, so that standard CAN tools (cantools, SavvyCAN, Vector tools) decode the traffic in SI
//! units: joint angles in rad, torques in N·m, and every rolling counter. Generated from the same [`Plan`] the
//! daemon runs; `docs/tau.dbc` is checked current by a test.
//!
//! Not here: writing the file (the test does, under `TAU_BLESS=1`).

use std::fmt::Write;

use crate::plan::{BusKind, FrameLayout, Plan};

/// The DBC text of a plan. Deterministic: the same plan gives the same bytes.
pub fn dbc(plan: &Plan, title: &str) -> String {
    let mut s = String::new();
    let spec = plan.spec();
    let _ = writeln!(s, "VERSION \"{title}\"\n");
    s.push_str("NS_ :\n\tCM_\n\tBA_DEF_\n\tBA_\n\tBA_DEF_DEF_\n\nBS_:\n\nBU_: TAUD DRIVES\n\n");
    let _ = writeln!(s, "BO_ {} SYNC: 1 TAUD", spec.sync_id);
    s.push_str(" SG_ counter : 0|8@1+ (1,0) [0|255] \"\" DRIVES\n\n");
    for (i, l) in plan.torque_frames().iter().enumerate() {
        message(&mut s, plan, l, &format!("TORQUE_{}", i + 1), "TAUD", "DRIVES", false);
    }
    for (i, l) in plan.encoder_frames().iter().enumerate() {
        message(&mut s, plan, l, &format!("ENCODER_{}", i + 1), "DRIVES", "TAUD", true);
    }
    let _ = writeln!(
        s,
        "CM_ BO_ {} \"SYNC from the daemon, one per {} s cycle, sent right after the cycle's torque frames (which the \
         drives apply on receipt, not at the SYNC); the drives answer with their encoder frames carrying this \
         counter.\";",
        spec.sync_id, spec.period_s
    );
    for l in plan.torque_frames() {
        let _ = writeln!(
            s,
            "CM_ SG_ {} counter \"The SYNC counter of the cycle these torques belong to (low {} bits).\";",
            l.id, l.counter_bits
        );
    }
    for l in plan.encoder_frames() {
        let _ = writeln!(
            s,
            "CM_ SG_ {} counter \"The counter of the SYNC this sample answers (low {} bits).\";",
            l.id, l.counter_bits
        );
    }
    s.push_str(
        "BA_DEF_ \"BusType\" STRING ;\n\
         BA_DEF_ BO_ \"VFrameFormat\" ENUM \"StandardCAN\",\"ExtendedCAN\",\"reserved\",\"J1939PG\",\"reserved\",\
         \"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\
         \"reserved\",\"StandardCAN_FD\",\"ExtendedCAN_FD\";\n\
         BA_DEF_DEF_ \"BusType\" \"CAN\";\n\
         BA_DEF_DEF_ \"VFrameFormat\" \"StandardCAN\";\n",
    );
    if plan.bus() == BusKind::Fd {
        s.push_str("BA_ \"BusType\" \"CAN FD\";\n");
        for l in plan.torque_frames().iter().chain(plan.encoder_frames()) {
            let _ = writeln!(s, "BA_ \"VFrameFormat\" BO_ {} 14;", l.id);
        }
    }
    s
}

fn message(s: &mut String, plan: &Plan, l: &FrameLayout, name: &str, sender: &str, receiver: &str, encoder: bool) {
    let _ = writeln!(s, "BO_ {} {name}: {} {sender}", l.id, l.len);
    let (min_raw, max_raw) = (-(1i64 << (l.field_bits - 1)), (1i64 << (l.field_bits - 1)) - 1);
    for (k, j) in l.axis_range().enumerate() {
        let a = &plan.axes()[j];
        // physical = raw·factor + offset, the inverse of the plan's scaling.
        let (factor, offset, signal, unit) = if encoder {
            let factor = a.direction.sign() * std::f64::consts::TAU / a.counts_per_rev;
            (factor, -(a.offset_counts as f64) * factor, format!("q{}_rad", j + 1), "rad")
        } else {
            (a.direction.sign() / a.torque_units_per_nm, 0.0, format!("torque{}_nm", j + 1), "N.m")
        };
        let (p0, p1) = (min_raw as f64 * factor + offset, max_raw as f64 * factor + offset);
        let _ = writeln!(
            s,
            " SG_ {signal} : {}|{}@1- ({},{}) [{}|{}] \"{unit}\" {receiver}",
            k * usize::from(l.field_bits),
            l.field_bits,
            num(factor),
            num(offset),
            num(p0.min(p1)),
            num(p0.max(p1)),
        );
    }
    let _ = writeln!(
        s,
        " SG_ counter : {}|{}@1+ (1,0) [0|{}] \"\" {receiver}\n",
        l.counter_start(),
        l.counter_bits,
        (1u32 << l.counter_bits) - 1
    );
}

/// A number as DBC tools read it: shortest round-trip decimal, `-0` as `0`.
fn num(x: f64) -> String {
    if x == 0.0 { "0".to_string() } else { format!("{x}") }
}
