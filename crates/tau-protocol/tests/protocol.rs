//! The protocol against its promises: the shipped plans fit their budget with the figures documented in
//! `docs/can-protocol.md`; values survive encode → decode within one count or torque unit; no byte pattern makes
//! the decoder panic (property tests); `docs/tau.dbc` and `docs/tau-fd.dbc` are current; bad settings are refused
//! with their key.
//!
//! Not here: sockets (`tau-can`), line numbers of config errors (`tau-config`).

use std::path::PathBuf;

use proptest::prelude::*;
use tau_protocol::config::RawCanFile;
use tau_protocol::{
    AXES, BusKind, CanSettings, DecodeError, Frame, Message, Plan, SampleAssembler, classic_frame_bits, dbc,
    fd_frame_bits, validate,
};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn settings_from(text: &str) -> Result<CanSettings, Vec<tau_protocol::KeyError>> {
    // The shipped files are complete daemon configurations: only their [device] table is the protocol's.
    let mut file: toml::Table = toml::from_str(text).expect("parses");
    let mut device = toml::Table::new();
    let mut table = file.remove("device").expect("a [device] table");
    if let Some(t) = table.as_table_mut() {
        t.remove("kind"); // the daemon's device selection, not part of the plan
    }
    device.insert("device".into(), table);
    let raw: RawCanFile = toml::Value::Table(device).try_into().expect("a [device] table of the CAN schema");
    validate(&raw.device.can)
}

fn shipped(kind: &str) -> CanSettings {
    let path = repo().join(format!("config/can-{kind}.toml"));
    settings_from(&std::fs::read_to_string(&path).unwrap()).unwrap_or_else(|e| panic!("{}: {e:?}", path.display()))
}

fn classic() -> Plan {
    shipped("classic").plan
}

fn fd() -> Plan {
    shipped("fd").plan
}

#[test]
fn shipped_classic_plan_is_58_5_percent_worst_case() {
    let plan = classic();
    let layouts: Vec<_> = plan.encoder_frames().iter().chain(plan.torque_frames()).map(|l| (l.id, l.len)).collect();
    assert_eq!(layouts, [(0x181, 8), (0x182, 8), (0x201, 7), (0x202, 7)]);
    let load = plan.bus_load();
    assert_eq!(load.frames_per_cycle(), 5);
    // SYNC 65 + 2 × 125 (7-byte torque frames) + 2 × 135 (8-byte encoder frames) = 585 bit times of 1 µs.
    assert!((load.cycle_time_s - 585e-6).abs() < 1e-12, "{}", load.cycle_time_s);
    assert!((load.fraction() - 0.585).abs() < 1e-9);
}

#[test]
fn shipped_fd_plan_is_21_percent_worst_case() {
    let plan = fd();
    assert_eq!(plan.bus(), BusKind::Fd);
    let e = plan.encoder_frames();
    let t = plan.torque_frames();
    assert_eq!((e.len(), e[0].len, t.len(), t[0].len), (1, 16, 1, 16));
    let load = plan.bus_load();
    // SYNC 65 µs + 2 × (34 bits at 1 Mbit/s + 193 bits at 5 Mbit/s) = 65 + 2 × 72.6 µs.
    assert!((load.cycle_time_s - 210.2e-6).abs() < 1e-12, "{}", load.cycle_time_s);
}

#[test]
fn the_per_axis_cia402_mapping_of_the_issue_does_not_fit() {
    // 6 × (RPDO + TPDO) of 5 bytes and an empty SYNC at 1 Mbit/s, 1 kHz: the issue's 109 % and 131 %.
    let nominal_bits = 12 * (47 + 40) + 47;
    assert_eq!(nominal_bits, 1091);
    let worst_bits = 12 * classic_frame_bits(5) + classic_frame_bits(0);
    assert_eq!(worst_bits, 1315);
    let (_, data_bits) = fd_frame_bits(64);
    assert!(data_bits > 8 * 64, "FD stuffing adds bits too");
}

fn with(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "fixture lacks {from}");
    text.replacen(from, to, 1)
}

fn classic_text() -> String {
    std::fs::read_to_string(repo().join("config/can-classic.toml")).unwrap()
}

#[test]
fn a_plan_above_the_budget_is_refused_with_load_and_budget() {
    // One joint per frame at 1 Mbit/s: 1 + 6 + 6 frames.
    let text = with(&classic_text(), "axes_per_frame = 3", "axes_per_frame = 1");
    let text = with(&text, "encoder_ids = [0x181, 0x182]", "encoder_ids = [0x181, 0x182, 0x183, 0x184, 0x185, 0x186]");
    let text = with(&text, "torque_ids = [0x201, 0x202]", "torque_ids = [0x201, 0x202, 0x203, 0x204, 0x205, 0x206]");
    let errors = settings_from(&text).unwrap_err();
    assert_eq!(errors.len(), 1);
    assert_eq!(errors[0].key, "device.can.bus_load_budget_pct");
    // 65 + 6 × (47 + 24 + ⌊57/4⌋ = 85) + 6 × (47 + 32 + ⌊65/4⌋ = 95) = 1145 bit times.
    assert!(errors[0].message.contains("114.5 %"), "{}", errors[0].message);
    assert!(errors[0].message.contains("budget of 70 %"), "{}", errors[0].message);
    // The same plan at 10 ms fits.
    let slow =
        with(&text, "period_s = 0.001             # cycle period", "period_s = 0.01              # cycle period");
    assert!(settings_from(&slow).is_ok());
}

#[test]
fn the_wire_range_is_the_largest_torque_that_does_not_saturate() {
    let plan = classic();
    let max = plan.torque_nm_wire_max();
    assert!(max.iter().all(|m| (m - 3.2767).abs() < 1e-12), "16 bits at 10000 units per N*m: {max:?}");
    let mut frames = [Frame::empty(0, 0, false); 6];
    assert_eq!(plan.encode_torques(&max, 0, &mut frames), 0, "+max fits");
    assert_eq!(plan.encode_torques(&max.map(|t| -t), 0, &mut frames), 0, "-max fits");
    assert_eq!(plan.encode_torques(&max.map(|t| t + 1e-4), 0, &mut frames), 0b11_1111, "one unit more saturates");
    // The field's most negative value (−32768 units) is on the wire too; one unit below saturates.
    assert_eq!(plan.encode_torques(&[-3.2768; 6], 0, &mut frames), 0, "−32768 units fit");
    assert_eq!(plan.encode_torques(&[-3.2769; 6], 0, &mut frames), 0b11_1111, "−32769 units saturate");
}

#[test]
fn bad_settings_name_their_key() {
    let base = classic_text();
    let cases = [
        ("encoder_ids = [0x181, 0x182]", "encoder_ids = [0x181]", "device.can.encoder_ids", "give 2"),
        (
            "torque_ids = [0x201, 0x202]",
            "torque_ids = [0x201, 0x181]",
            "device.can.torque_ids[2]",
            "already used by `encoder_ids[1]`",
        ),
        ("sync_id = 0x080", "sync_id = 0x900", "device.can.sync_id", "not a standard 11-bit id"),
        ("encoder_bits = 20", "encoder_bits = 24", "device.can.encoder_ids[1]", "rolling counter"),
        ("direction = 1", "direction = 2", "device.can.axis[1].direction", "neither 1 nor -1"),
        ("counts_per_rev = 81920.0", "counts_per_rev = 0.0", "device.can.axis[1].counts_per_rev", "not ≥ 1"),
        ("bitrate_bps = 1_000_000", "bitrate_bps = 2_000_000", "device.can.bitrate_bps", "outside"),
        (
            "bus = \"classic\"",
            "bus = \"classic\"\ndata_bitrate_bps = 5000000",
            "device.can.data_bitrate_bps",
            "FD only",
        ),
        (
            "drive_watchdog_s = 0.02",
            "drive_watchdog_s = 0.0005",
            "device.can.drive_watchdog_s",
            "longer than one period",
        ),
    ];
    for (from, to, key, fragment) in cases {
        let errors = settings_from(&with(&base, from, to)).expect_err(to);
        assert!(errors.iter().any(|e| e.key == key && e.message.contains(fragment)), "{to}: {errors:?}");
    }
}

#[test]
fn the_dbc_files_are_current() {
    for (kind, file) in [("classic", "docs/tau.dbc"), ("fd", "docs/tau-fd.dbc")] {
        let plan = shipped(kind).plan;
        let text = dbc::dbc(&plan, &format!("TAU {kind} plan, generated from config/can-{kind}.toml"));
        let path = repo().join(file);
        if std::env::var_os("TAU_BLESS").is_some() {
            std::fs::write(&path, &text).unwrap();
        }
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(committed == text, "{file} is out of date: regenerate with TAU_BLESS=1 cargo test -p tau-protocol");
    }
}

#[test]
fn the_dbc_describes_every_frame_with_si_scaling() {
    let text = dbc::dbc(&classic(), "t");
    assert!(text.contains("BO_ 385 ENCODER_1: 8 DRIVES"));
    assert!(text.contains(" SG_ q1_rad : 0|20@1- (0.00007669903939428206,0)"), "{text}");
    assert!(text.contains(" SG_ counter : 60|4@1+ (1,0) [0|15]"));
    assert!(text.contains(" SG_ torque4_nm : 0|16@1- (0.0001,0) [-3.2768|3.2767] \"N.m\" DRIVES"), "{text}");
    assert!(text.contains(" SG_ counter : 48|8@1+ (1,0) [0|255]"));
    let fd_text = dbc::dbc(&fd(), "t");
    assert!(fd_text.contains("BA_ \"VFrameFormat\" BO_ 400 14;"));
}

fn decode_frame(plan: &Plan, f: &Frame) -> Result<Message, DecodeError> {
    plan.decode(u32::from(f.id), false, f.fd, f.data())
}

/// Joint angles within the 20-bit field of the shipped plans (±6.4 revolutions).
fn angles() -> impl Strategy<Value = [f64; AXES]> {
    proptest::array::uniform6(-30.0f64..30.0)
}

proptest! {
    #[test]
    fn encoder_angles_survive_the_wire_within_one_count(q in angles(), counter in any::<u8>(), use_fd in any::<bool>()) {
        let plan = if use_fd { fd() } else { classic() };
        let mut frames = [Frame::empty(0, 0, false); 6];
        let saturated = plan.encode_encoders(&q, counter, &mut frames);
        prop_assert_eq!(saturated, 0);
        let mut assembler = SampleAssembler::new(0x3F);
        assembler.start(counter);
        let mut complete = false;
        for f in &frames[..plan.encoder_frames().len()] {
            let Ok(Message::Encoder(fields)) = decode_frame(&plan, f) else { panic!("{f:?} did not decode") };
            complete = assembler.accept(&fields) == tau_protocol::Assembly::Complete;
        }
        prop_assert!(complete);
        for (j, (axis, q)) in plan.axes().iter().zip(q).enumerate() {
            let back = axis.counts_to_rad(assembler.raw()[j]);
            let count_rad = std::f64::consts::TAU / axis.counts_per_rev;
            prop_assert!((back - q).abs() <= 0.5 * count_rad + 1e-12, "joint {}: {} → {}", j, q, back);
        }
    }

    #[test]
    fn torques_survive_the_wire_or_saturate(t in proptest::array::uniform6(-5.0f64..5.0), counter in any::<u8>()) {
        let plan = classic();
        let mut frames = [Frame::empty(0, 0, false); 6];
        let saturated = plan.encode_torques(&t, counter, &mut frames);
        let wire = plan.wire_torques_nm(&t);
        for (i, f) in frames[..2].iter().enumerate() {
            let Ok(Message::Torque(fields)) = decode_frame(&plan, f) else { panic!("{f:?}") };
            prop_assert_eq!(usize::from(fields.frame), i);
            prop_assert_eq!(fields.counter, counter);
            for j in fields.frame as usize * 3..fields.frame as usize * 3 + 3 {
                prop_assert_eq!(plan.axes()[j].units_to_nm(fields.raw[j]), wire[j]);
                if t[j].abs() < 3.2767 {
                    prop_assert!((wire[j] - t[j]).abs() <= 0.5e-4 + 1e-12);
                    prop_assert_eq!(saturated & (1 << j), 0);
                } else {
                    prop_assert!(wire[j].abs() >= 3.2767 && wire[j].abs() <= 3.2768);
                    prop_assert!(saturated & (1 << j) != 0);
                }
            }
        }
    }

    #[test]
    fn no_byte_pattern_panics_the_decoder(
        id in 0u32..0x2000_0000, extended in any::<bool>(), is_fd in any::<bool>(),
        data in proptest::collection::vec(any::<u8>(), 0..80), use_fd in any::<bool>(),
    ) {
        let plan = if use_fd { fd() } else { classic() };
        match plan.decode(id, extended, is_fd, &data) {
            Ok(Message::Sync { counter }) => prop_assert_eq!(counter, data[0]),
            Ok(Message::Encoder(f) | Message::Torque(f)) => prop_assert!(u16::from(f.counter) < (1u16 << f.counter_bits)),
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }

    /// Drawn mostly from the plan's own ids (SYNC, encoder and torque frames, classic and FD), with their length
    /// or a random one and their format or the other, so the encoder, torque and FD branches are reached in most
    /// cases (the draw above finds one of the plan's ids about once in 10⁸). Each outcome is the one the frame's
    /// id, format and length call for, and a decoded frame re-encodes to the same fields.
    #[test]
    fn the_plans_own_ids_decode_as_their_layout_says(
        use_fd in any::<bool>(), pick in 0usize..6, right_length in proptest::bool::weighted(0.6),
        right_format in proptest::bool::weighted(0.8), other_length in 0usize..=64, extended in proptest::bool::weighted(0.05),
        seed in proptest::collection::vec(any::<u8>(), 64),
    ) {
        let plan = if use_fd { fd() } else { classic() };
        let layouts: Vec<_> = plan.encoder_frames().iter().chain(plan.torque_frames()).copied().collect();
        // pick 0: SYNC; otherwise one of the plan's frames (wrapping).
        let (id, len, fd_format) = if pick == 0 {
            (plan.spec().sync_id, 1usize, false)
        } else {
            let l = layouts[(pick - 1) % layouts.len()];
            (l.id, usize::from(l.len), l.fd)
        };
        let len_used = if right_length { len } else { other_length };
        let fd_used = if right_format { fd_format } else { !fd_format };
        let data = &seed[..len_used];
        let got = plan.decode(u32::from(id), extended, fd_used, data);
        if extended {
            prop_assert_eq!(got, Err(DecodeError::UnknownId { id: u32::from(id), extended: true }));
            return Ok(());
        }
        if fd_used != fd_format {
            prop_assert_eq!(got, Err(DecodeError::WrongFormat { id, expected_fd: fd_format }));
            return Ok(());
        }
        if len_used != len {
            prop_assert_eq!(got, Err(DecodeError::WrongLength { id, expected: len as u8, got: len_used }));
            return Ok(());
        }
        match got {
            Ok(Message::Sync { counter }) => prop_assert!(pick == 0 && counter == data[0]),
            Ok(Message::Encoder(f)) => {
                let layout = plan.encoder_frames()[usize::from(f.frame)];
                prop_assert_eq!(layout.id, id);
                prop_assert!(u16::from(f.counter) < (1u16 << f.counter_bits));
                prop_assert_eq!(f.axis_mask, layout.axis_range().fold(0u8, |m, j| m | 1 << j));
                // Re-encoded from the decoded values: the same fields.
                let q: [f64; AXES] = std::array::from_fn(|j| plan.axes()[j].counts_to_rad(f.raw[j]));
                let mut frames = [Frame::empty(0, 0, false); 6];
                plan.encode_encoders(&q, f.counter, &mut frames);
                prop_assert_eq!(decode_frame(&plan, &frames[usize::from(f.frame)]), Ok(Message::Encoder(f)));
            }
            Ok(Message::Torque(f)) => {
                let layout = plan.torque_frames()[usize::from(f.frame)];
                prop_assert_eq!(layout.id, id);
                prop_assert!(u16::from(f.counter) < (1u16 << f.counter_bits));
                let t: [f64; AXES] = std::array::from_fn(|j| plan.axes()[j].units_to_nm(f.raw[j]));
                let mut frames = [Frame::empty(0, 0, false); 6];
                plan.encode_torques(&t, f.counter, &mut frames);
                prop_assert_eq!(decode_frame(&plan, &frames[usize::from(f.frame)]), Ok(Message::Torque(f)));
            }
            other => prop_assert!(false, "0x{:X} len {} fd {}: {:?}", id, len_used, fd_used, other),
        }
    }

    #[test]
    fn known_ids_with_any_data_of_the_right_length_decode(data in proptest::collection::vec(any::<u8>(), 8)) {
        let plan = classic();
        let decoded = plan.decode(0x181, false, false, &data);
        prop_assert!(matches!(decoded, Ok(Message::Encoder(_))));
        prop_assert_eq!(
            plan.decode(0x201, false, false, &data),
            Err(DecodeError::WrongLength { id: 0x201, expected: 7, got: 8 })
        );
    }
}

#[test]
fn decode_reports_what_is_wrong_as_values() {
    let plan = classic();
    type Case<'a> = (u32, bool, bool, &'a [u8], Result<Message, DecodeError>);
    let cases: [Case; 6] = [
        (0x080, false, false, &[7], Ok(Message::Sync { counter: 7 })),
        (0x080, false, false, &[], Err(DecodeError::WrongLength { id: 0x080, expected: 1, got: 0 })),
        (0x7FF, false, false, &[1, 2], Err(DecodeError::UnknownId { id: 0x7FF, extended: false })),
        (0x181, true, false, &[0; 8], Err(DecodeError::UnknownId { id: 0x181, extended: true })),
        (0x181, false, true, &[0; 8], Err(DecodeError::WrongFormat { id: 0x181, expected_fd: false })),
        (0x182, false, false, &[0; 7], Err(DecodeError::WrongLength { id: 0x182, expected: 8, got: 7 })),
    ];
    for (id, ext, is_fd, data, want) in cases {
        assert_eq!(plan.decode(id, ext, is_fd, data), want, "0x{id:X} {data:?}");
    }
    assert_eq!(
        DecodeError::WrongLength { id: 0x182, expected: 8, got: 7 }.to_string(),
        "frame 0x182 has 7 data bytes, the plan has 8"
    );
}

#[test]
fn reverse_direction_and_offset_apply_to_both_ways() {
    let text = classic_text().replacen("offset_counts = 0\ndirection = 1", "offset_counts = 1000\ndirection = -1", 1);
    let plan = settings_from(&text).unwrap().plan;
    let a = plan.axes()[0];
    assert_eq!(a.counts_to_rad(1000), 0.0);
    assert!((a.counts_to_rad(1000 - 81920 / 4) - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    let mut frames = [Frame::empty(0, 0, false); 6];
    plan.encode_torques(&[0.5, 0.0, 0.0, 0.0, 0.0, 0.0], 0, &mut frames);
    let Ok(Message::Torque(f)) = decode_frame(&plan, &frames[0]) else { panic!() };
    assert_eq!(f.raw[0], -5000, "reverse: the wire carries the opposite sign");
    assert_eq!(a.units_to_nm(f.raw[0]), 0.5);
}

#[test]
fn nan_torque_goes_on_the_wire_as_zero_and_is_flagged() {
    let plan = classic();
    let mut frames = [Frame::empty(0, 0, false); 6];
    let saturated = plan.encode_torques(&[f64::NAN, 1.0, 0.0, 0.0, 0.0, 0.0], 3, &mut frames);
    assert_eq!(saturated, 0b1);
    let Ok(Message::Torque(f)) = decode_frame(&plan, &frames[0]) else { panic!() };
    assert_eq!((f.raw[0], f.raw[1]), (0, 10000));
}

/// Every range check is closed where its message says: the limit itself is accepted, one step beyond is refused
/// with its key (and an FD-only check is not applied to classic CAN, nor skipped for FD).
#[test]
fn every_range_is_closed_where_its_message_says() {
    let classic = classic_text();
    let fd = std::fs::read_to_string(repo().join("config/can-fd.toml")).unwrap();
    // (base, from, the limit itself, one step beyond, key, the refusal's words)
    let cases: [(&str, &str, &str, &str, &str, &str); 9] = [
        (
            &classic,
            "interface = \"can0\"",
            "interface = \"abcdefghijklmno\"",
            "interface = \"abcdefghijklmnop\"",
            "interface",
            "1 to 15 characters",
        ),
        (&classic, "interface = \"can0\"", "interface = \"c\"", "interface = \"\"", "interface", "1 to 15 characters"),
        (
            &fd,
            "data_bitrate_bps = 5_000_000",
            "data_bitrate_bps = 12_000_000",
            "data_bitrate_bps = 12_000_001",
            "data_bitrate_bps",
            "above 12000000",
        ),
        (
            &classic,
            "bus_load_budget_pct = 70.0",
            "bus_load_budget_pct = 100.0",
            "bus_load_budget_pct = 100.000001",
            "bus_load_budget_pct",
            "outside (0, 100]",
        ),
        (
            &classic,
            "bus_load_budget_pct = 70.0",
            "bus_load_budget_pct = 60.0",
            "bus_load_budget_pct = 0.0",
            "bus_load_budget_pct",
            "outside (0, 100]",
        ),
        (
            &classic,
            "write_failures_max = 3",
            "write_failures_max = 1000",
            "write_failures_max = 1001",
            "write_failures_max",
            "above 1000",
        ),
        (
            &classic,
            "drive_watchdog_s = 0.02",
            "drive_watchdog_s = 0.0010001",
            "drive_watchdog_s = 0.001",
            "drive_watchdog_s",
            "longer than one period",
        ),
        (
            &classic,
            "drive_watchdog_s = 0.02",
            "drive_watchdog_s = 1.0",
            "drive_watchdog_s = 1.0001",
            "drive_watchdog_s",
            "at most 1 s",
        ),
        (
            &classic,
            "frames_per_read_max = 64",
            "frames_per_read_max = 4096",
            "frames_per_read_max = 4097",
            "frames_per_read_max",
            "outside 1..=4096",
        ),
    ];
    for (base, from, at_limit, beyond, key, words) in cases {
        let text = |to: &str| {
            assert!(base.contains(from), "fixture lacks {from}");
            base.replacen(from, to, 1)
        };
        settings_from(&text(at_limit)).unwrap_or_else(|e| panic!("{at_limit} must be accepted: {e:?}"));
        let errors = settings_from(&text(beyond)).expect_err(beyond);
        assert!(
            errors.iter().any(|e| e.key == format!("device.can.{key}") && e.message.contains(words)),
            "{beyond}: {errors:?}"
        );
    }
    // A budget exactly at the plan's load is enough.
    let load = classic_plan_load();
    let at = [load * 100.0, (load * 100.0).next_up(), (load * 100.0).next_down()]
        .into_iter()
        .find(|p| p / 100.0 == load)
        .expect("a percentage that is the load exactly");
    let text = with(&classic, "bus_load_budget_pct = 70.0", &format!("bus_load_budget_pct = {at:?}"));
    settings_from(&text).unwrap_or_else(|e| panic!("a budget of exactly the load ({at} %) must be enough: {e:?}"));
}

fn classic_plan_load() -> f64 {
    classic().bus_load().fraction()
}

/// An encoder offset and a reversed axis reach the DBC: physical = raw · factor + offset is the plan's own
/// `q = direction · (counts − offset) · 2π / counts_per_rev` at both ends of the raw range, and the range is
/// shifted with it (the shipped plans have no offsets, so their DBC files cannot show this).
#[test]
fn the_dbc_scaling_carries_the_offset_and_direction() {
    let text = with(&classic_text(), "offset_counts = 0", "offset_counts = 1000");
    let text = with(&text, "direction = 1", "direction = -1");
    let plan = settings_from(&text).expect("valid").plan;
    let dbc = dbc::dbc(&plan, "t");
    let line = dbc.lines().find(|l| l.starts_with(" SG_ q1_rad :")).expect("q1's signal");
    // " SG_ q1_rad : 0|20@1- (factor,offset) [min|max] ..."
    let inner = |open: char, close: char| {
        let from = line.find(open).unwrap() + 1;
        let to = from + line[from..].find(close).unwrap();
        line[from..to].to_string()
    };
    let parse = |pair: String, sep: char| {
        let (a, b) = pair.split_once(sep).unwrap();
        (a.parse::<f64>().unwrap(), b.parse::<f64>().unwrap())
    };
    let (factor, offset) = parse(inner('(', ')'), ',');
    let (min, max) = parse(inner('[', ']'), '|');
    let q = |counts: f64| -(counts - 1000.0) * std::f64::consts::TAU / 81920.0;
    let (raw_min, raw_max) = (-(1_i64 << 19) as f64, ((1_i64 << 19) - 1) as f64);
    for raw in [raw_min, 0.0, raw_max] {
        assert!((raw * factor + offset - q(raw)).abs() < 1e-12, "raw {raw}: {line}");
    }
    assert!((min - q(raw_max)).abs() < 1e-12 && (max - q(raw_min)).abs() < 1e-12, "{line}");
}
