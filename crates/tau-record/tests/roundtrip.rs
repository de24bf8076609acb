//! The recording format round-trips bit for bit (NaN payloads, −0, subnormals included), refuses damaged
//! files with errors that say where, and a recorded run replayed through the same loop code gives
//! bit-identical torques — while a changed law is caught at its first differing cycle and joint.

use tau_device::{EncoderSample, JOINTS, LoopbackDevice, LoopbackParams};
use tau_loop::{CycleInput, LoopCore, LoopSettings, ManualClock, SafetyLimits, Telemetry, WorkspaceBox};
use tau_record::{
    FOOTER_BYTES, FORMAT_VERSION, FRAME_BYTES, Frame, HEADER_BYTES, Header, ReadOutcome, RecordError, RecordReader,
    RecordWriter, RecordedCommand, RecordingDevice, ReplayDevice, commands_bits, commands_of, first_difference,
};

const HEADER: Header = Header {
    period_ns: 1_000_000,
    config_hash: 0x1234_5678_9abc_def0,
    auto_arm: true,
    auto_arm_waits_still: true,
    time_dilation: 7,
};

fn odd_frame(i: u64) -> Frame {
    let mut f = Frame {
        cycle: i,
        deadline_ns: i * 1_000_000,
        sample_t_ns: u64::MAX - i,
        encoder_counter: u32::MAX - i as u32,
        read: [ReadOutcome::Fresh, ReadOutcome::Stale, ReadOutcome::Error(7)][(i % 3) as usize],
        loop_commands: (i % 16) as u8,
        overran: i.is_multiple_of(2),
        overruns: i / 3,
        wakeup_ns: 12_345 + i,
        n_commands: (i % 5) as u8,
        mode: (i % 6) as u8,
        fault: (i % 12) as u8,
        fault_detail: 5,
        ..Frame::default()
    };
    f.q_rad = [f64::from_bits(0x7ff8_0000_0000_1234), -0.0, f64::MIN_POSITIVE / 4.0, 1e300, -1.5, i as f64];
    f.torque_nm = [0.1 * i as f64, -0.0, f64::INFINITY, 2.0, -2.0, 1.0 / 3.0];
    f.torque_request_nm = f.torque_nm.map(|t| t * 1.5);
    f.commands[0] =
        RecordedCommand { kind: 1, index: 3, point_m: [0.1, 0.2, 0.3], normal: [0.0, 0.0, 1.0], value: 0.5 };
    f.commands[3].value = f64::NEG_INFINITY;
    f
}

fn bits(f: &Frame) -> Vec<u8> {
    f.encode().to_vec()
}

#[test]
fn frames_round_trip_bit_for_bit() {
    let frames: Vec<Frame> = (1..=1000).map(odd_frame).collect();
    let mut w = RecordWriter::new(Vec::new(), HEADER).unwrap();
    for f in &frames {
        w.write(f).unwrap();
    }
    assert_eq!(w.frames(), 1000);
    let file = w.finish().unwrap();
    assert_eq!(file.len(), HEADER_BYTES + 1000 * FRAME_BYTES + FOOTER_BYTES);
    let mut r = RecordReader::new(file.as_slice()).unwrap();
    assert_eq!(r.header(), HEADER);
    let mut back = Vec::new();
    while let Some(f) = r.next_frame().unwrap() {
        back.push(f);
    }
    assert_eq!(back.len(), frames.len());
    for (a, b) in frames.iter().zip(&back) {
        assert_eq!(bits(a), bits(b), "cycle {}", a.cycle);
        assert_eq!(a.q_rad[0].to_bits(), b.q_rad[0].to_bits(), "NaN payload kept");
        assert!(b.q_rad[1].is_sign_negative(), "−0 kept");
    }
    assert_eq!((back[5].read, back[6].read), (ReadOutcome::Fresh, ReadOutcome::Stale));
    assert_eq!(back[7].read, ReadOutcome::Error(7));
}

#[test]
fn loop_requests_round_trip_as_bits() {
    for bits in 0..32u8 {
        assert_eq!(commands_bits(&commands_of(bits)), bits);
    }
    let c = commands_of(0b10010);
    assert!(c.clear && c.disarm && !c.arm && !c.shutdown && !c.force);
}

#[test]
fn damaged_files_are_refused_saying_where() {
    let mut w = RecordWriter::new(Vec::new(), HEADER).unwrap();
    for i in 1..=3 {
        w.write(&odd_frame(i)).unwrap();
    }
    let good = w.finish().unwrap();
    let msg = |file: &[u8]| -> String {
        match RecordReader::new(file) {
            Err(e) => e.to_string(),
            Ok(mut r) => loop {
                match r.next_frame() {
                    Ok(Some(_)) => {}
                    Ok(None) => return "no error".into(),
                    Err(e) => return e.to_string(),
                }
            },
        }
    };
    let mut cut = good.clone();
    cut.truncate(HEADER_BYTES + 2 * FRAME_BYTES + 100);
    assert_eq!(
        msg(&cut),
        format!(
            "recording: frame 2 is cut off after 100 of {FRAME_BYTES} bytes (byte offset {})",
            HEADER_BYTES + 2 * FRAME_BYTES
        )
    );
    let mut flipped = good.clone();
    flipped[HEADER_BYTES + FRAME_BYTES + 50] ^= 1;
    assert_eq!(
        msg(&flipped),
        format!("recording: frame 1 (byte offset {}) is corrupt: checksum mismatch", HEADER_BYTES + FRAME_BYTES)
    );
    let mut magic = good.clone();
    magic[0] = b'X';
    assert!(msg(&magic).starts_with("recording: not a taud recording"));
    let mut version = good.clone();
    version[8] = 9;
    assert_eq!(msg(&version), "recording: format version 9 is not supported (allowed: 2 ..= 3)");
    assert_eq!(msg(&good), "no error");
    assert!(matches!(RecordReader::new(&good[..10]), Err(RecordError::Io(_))));
}

/// The file closes with a footer (format 3): a complete file reads to its end; one cut at a frame boundary, or
/// holding only its header, is reported as cut, saying after how many frames; a damaged footer or one that counts
/// other frames is named. A version-2 file (no footer) reads to its end as before: a cut cannot be seen there.
#[test]
fn a_cut_at_a_frame_boundary_and_a_header_only_file_are_reported() {
    let read_all = |file: &[u8]| -> Result<u64, String> {
        let mut r = RecordReader::new(file).map_err(|e| e.to_string())?;
        let mut n = 0;
        loop {
            match r.next_frame() {
                Ok(Some(_)) => n += 1,
                Ok(None) => return Ok(n),
                Err(e) => return Err(e.to_string()),
            }
        }
    };
    let mut w = RecordWriter::new(Vec::new(), HEADER).unwrap();
    for i in 1..=3 {
        w.write(&odd_frame(i)).unwrap();
    }
    let good = w.finish().unwrap();
    assert_eq!(good.len(), HEADER_BYTES + 3 * FRAME_BYTES + FOOTER_BYTES);
    assert_eq!(&good[8..12], &FORMAT_VERSION.to_le_bytes());
    assert_eq!(read_all(&good), Ok(3), "complete");
    let empty = RecordWriter::new(Vec::new(), HEADER).unwrap().finish().unwrap();
    assert_eq!(read_all(&empty), Ok(0), "a complete recording of no frame");

    let boundary = HEADER_BYTES + 2 * FRAME_BYTES;
    assert_eq!(
        read_all(&good[..boundary]),
        Err(format!(
            "recording: ends after 2 frames (byte offset {boundary}) without its footer: the recording was cut there (the daemon was killed or a write failed), so the rest of the run is missing"
        ))
    );
    assert_eq!(
        read_all(&good[..HEADER_BYTES]),
        Err(format!(
            "recording: ends after 0 frames (byte offset {HEADER_BYTES}) without its footer: the recording was cut there (the daemon was killed or a write failed), so the rest of the run is missing"
        ))
    );
    let end = HEADER_BYTES + 3 * FRAME_BYTES;
    assert_eq!(
        read_all(&good[..end + 10]),
        Err(format!("recording: the footer at byte offset {end} is cut off after 10 of {FOOTER_BYTES} bytes"))
    );
    let mut counted = good.clone();
    counted[end + 8] = 4; // says 4 frames, checksum fixed up below
    let sum = tau_record::fnv1a_from(tau_record::FNV_OFFSET, &counted[end..end + FOOTER_BYTES - 8]);
    counted[end + FOOTER_BYTES - 8..].copy_from_slice(&sum.to_le_bytes());
    assert_eq!(
        read_all(&counted),
        Err(format!("recording: the footer at byte offset {end} says 4 frames, the file holds 3"))
    );
    let mut flipped = good.clone();
    flipped[end + 20] ^= 1;
    assert_eq!(
        read_all(&flipped),
        Err(format!("recording: the footer at byte offset {end} is corrupt: checksum mismatch"))
    );

    // Version 2: the same header and frames, no footer; its end of file is taken as the end of the run.
    let mut old = good[..end].to_vec();
    old[8..12].copy_from_slice(&2u32.to_le_bytes());
    let reader = RecordReader::new(old.as_slice()).unwrap();
    assert!(!reader.detects_cuts());
    assert_eq!(read_all(&old), Ok(3));
    assert_eq!(read_all(&old[..boundary]), Ok(2), "version 2 cannot tell a cut at a frame boundary");
}

const PERIOD_NS: u64 = 1_000_000;

fn settings() -> LoopSettings {
    LoopSettings {
        period_ns: PERIOD_NS,
        torque_nm_max: [1.0; JOINTS],
        soft_start_ns: 100 * PERIOD_NS,
        rearm_soft_start_ns_min: 0,
        auto_arm: true,
        auto_arm_without_stillness: false,
        safety: SafetyLimits {
            period_s: 1e-3,
            stale_cycles_max: 3,
            encoder_jump_rad_max: 0.05,
            joint_rad_min: [-1.0; JOINTS],
            joint_rad_max: [1.0; JOINTS],
            joint_velocity_rad_per_s_max: [10.0; JOINTS],
            tcp_velocity_m_per_s_max: 0.5,
            workspace: WorkspaceBox { center_m: [0.14, 0.0, 0.0], half_extent_m: [0.025; 3] },
            workspace_margin_m: 0.005,
            overruns_max: 3,
            overrun_window_cycles: 1000,
            still_rad_per_s_max: 0.05,
            still_cycles: 20,
        },
    }
}

/// A PD law toward a moving target with a bias, so the torques are non-trivial and depend on the samples.
fn law(gain: f64) -> impl FnMut(&EncoderSample, &mut Telemetry) -> [f64; JOINTS] {
    move |s, r| {
        let t = r.cycle as f64 * 1e-3;
        std::array::from_fn(|j| {
            gain * ((0.1 * (t + j as f64)).sin() * 0.2 - s.q_rad[j]) - 0.3 * r.qd_rad_per_s[j] + 0.05
        })
    }
}

fn input(f: &Frame) -> CycleInput {
    CycleInput {
        deadline_ns: f.deadline_ns,
        wakeup_ns: f.wakeup_ns,
        overran: f.overran,
        overruns: f.overruns,
        commands: commands_of(f.loop_commands),
    }
}

/// Records a live run (loopback plant) and returns the file.
fn record_run(cycles: u64) -> Vec<u8> {
    let mut core = LoopCore::new(settings());
    let mut dev = RecordingDevice::new(LoopbackDevice::new(LoopbackParams::default()));
    let clock = ManualClock::new(0);
    let mut f = law(3.0);
    let mut w = RecordWriter::new(Vec::new(), HEADER).unwrap();
    for k in 0..cycles {
        // A jittery wake-up: the clock at the start of a cycle is not its deadline (the soft start must not care).
        clock.advance_ns(k * PERIOD_NS + (k * 7919) % 23_000 - tau_loop::Clock::now_ns(&clock));
        let inp = CycleInput { deadline_ns: k * PERIOD_NS, ..CycleInput::default() };
        let rec = *core.cycle(&mut dev, &mut f, &clock, &inp);
        let mut frame = Frame::from_telemetry(&rec);
        dev.fill(&mut frame);
        w.write(&frame).unwrap();
    }
    w.finish().unwrap()
}

/// Replays `file` with a law of `gain`; the first (cycle, joint, recorded, replayed) torque difference.
fn replay(file: &[u8], gain: f64) -> (u64, Option<(u64, usize, f64, f64)>) {
    let mut r = RecordReader::new(file).unwrap();
    let mut core = LoopCore::new(settings());
    let mut dev = ReplayDevice::new();
    let clock = ManualClock::new(0); // the replay's clock stands still: only the phase timings read it
    let mut f = law(gain);
    let mut n = 0;
    while let Some(frame) = r.next_frame().unwrap() {
        dev.play(&frame);
        let rec = core.cycle(&mut dev, &mut f, &clock, &input(&frame));
        n += 1;
        if let Some((j, a, b)) = first_difference(&frame.torque_nm, &rec.torque_nm) {
            return (n, Some((frame.cycle, j, a, b)));
        }
    }
    (n, None)
}

#[test]
fn a_replayed_run_gives_bit_identical_torques_and_a_changed_law_is_caught() {
    let file = record_run(2000);
    let (cycles, diff) = replay(&file, 3.0);
    assert_eq!((cycles, diff), (2000, None));
    let (_, diff) = replay(&file, 3.0 + 1e-12);
    let (cycle, joint, a, b) = diff.expect("a different law gives different torques");
    assert!(cycle >= 2, "torque is applied from the first Free cycle on, got {cycle}");
    assert_ne!(a.to_bits(), b.to_bits(), "joint {joint}");
}
