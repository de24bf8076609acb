//! `CanDevice` at the frame level, without a kernel CAN: an in-memory drive answers each SYNC the way
//! `tau-simdev` does on vcan, and the device passes the same `Device` conformance suite as the in-process
//! simulator. Then every way a bus goes wrong: junk frames counted and ignored, stale and repeated encoder
//! frames, the per-read bound, kernel error frames, a full transmit queue, and zero allocations per cycle.
//!
//! Not here: a real socket (the HIL tests run this device against `tau-simdev` on vcan in the qemu guest).

use std::path::PathBuf;

use tau_can::{CanBus, CanDevice, MemoryBus, Received, RxData, RxError, TxError, error_frame};
use tau_device::{Device, DeviceError, EncoderSample, JOINTS, ReadStatus, conformance};
use tau_protocol::{AXES, CanSettings, Frame, Message, Plan};

#[global_allocator]
static GLOBAL: tau_testkit::CountingAllocator = tau_testkit::CountingAllocator;

fn settings(kind: &str) -> CanSettings {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../../config/can-{kind}.toml"));
    tau_config::can::load_can(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// An in-memory drive: answers every SYNC with encoder frames of its angles (unless told not to), and keeps the
/// torques it received.
struct Drive {
    bus: MemoryBus,
    plan: Plan,
    q_rad: [f64; AXES],
    answer: bool,
    torques_nm: [f64; AXES],
    torque_frames: u64,
    tx: [Frame; 6],
}

impl Drive {
    fn new(plan: &Plan) -> Drive {
        Drive {
            bus: MemoryBus::new(256),
            plan: plan.clone(),
            q_rad: [0.1, -0.2, 0.3, -0.4, 0.5, -0.6],
            answer: true,
            torques_nm: [0.0; AXES],
            torque_frames: 0,
            tx: [Frame::empty(0, 0, false); 6],
        }
    }

    fn reply(&mut self, counter: u8) {
        let n = self.plan.encode_encoders(&self.q_rad, counter, &mut self.tx);
        assert_eq!(n, 0);
        for i in 0..self.plan.encoder_frames().len() {
            let f = self.tx[i];
            self.bus.push_rx(Received::Data(RxData::from(&f)));
        }
    }
}

impl CanBus for Drive {
    fn send(&mut self, frame: &Frame) -> Result<(), TxError> {
        self.bus.send(frame)?;
        match self.plan.decode(u32::from(frame.id), false, frame.fd, frame.data()) {
            Ok(Message::Sync { counter }) if self.answer => self.reply(counter),
            Ok(Message::Torque(f)) => {
                self.torque_frames += 1;
                for j in 0..AXES {
                    if f.axis_mask & (1 << j) != 0 {
                        self.torques_nm[j] = self.plan.axes()[j].units_to_nm(f.raw[j]);
                    }
                }
            }
            _ => {}
        }
        Ok(())
    }

    fn try_recv(&mut self) -> Result<Option<Received>, RxError> {
        self.bus.try_recv()
    }
}

fn device(kind: &str) -> CanDevice<Drive> {
    let s = settings(kind);
    CanDevice::new(Drive::new(&s.plan), &s)
}

#[test]
fn can_device_conforms_classic_and_fd() {
    conformance::run_all(|| device("classic"), || {});
    conformance::run_all(|| device("fd"), || {});
}

fn cycle(dev: &mut CanDevice<Drive>, s: &mut EncoderSample) -> Result<ReadStatus, DeviceError> {
    dev.sync()?;
    dev.read(s)
}

#[test]
fn one_cycle_puts_torques_then_sync_on_the_bus_and_reads_the_angles_back() {
    let mut dev = device("classic");
    dev.bus_mut().bus.take_sent();
    dev.enable().unwrap();
    dev.write_torques(&[0.5, -0.25, 1.0, 0.0, 2.0, -3.0]).unwrap();
    let mut s = EncoderSample::default();
    assert_eq!(cycle(&mut dev, &mut s), Ok(ReadStatus::Fresh));
    let sent = dev.bus_mut().bus.take_sent();
    let ids: Vec<u16> = sent.iter().map(|f| f.id).collect();
    assert_eq!(ids, [0x201, 0x202, 0x080], "torque frames, then SYNC");
    assert_eq!(sent[2].data(), [1], "the first SYNC carries counter 1");
    assert_eq!(sent[0].data()[6], 1, "torque frames carry the SYNC's counter");
    assert_eq!(dev.bus_mut().torques_nm, [0.5, -0.25, 1.0, 0.0, 2.0, -3.0]);
    let q = dev.bus_mut().q_rad;
    for (j, (got, want)) in s.q_rad.iter().zip(q).enumerate() {
        assert!((got - want).abs() < 1e-4, "joint {j}: {got} vs {want}");
    }
    assert_eq!(s.counter, 1);
}

#[test]
fn junk_is_counted_and_ignored_and_the_sample_still_arrives() {
    let mut dev = device("classic");
    let mut s = EncoderSample::default();
    dev.sync().unwrap();
    let bus = &mut dev.bus_mut().bus;
    bus.push_rx(Received::Data(RxData::new(0x7FF, false, false, &[1, 2, 3])));
    bus.push_rx(Received::Data(RxData::new(0x181, true, false, &[0; 8])));
    bus.push_rx(Received::Data(RxData::new(0x181, false, false, &[0; 5])));
    bus.push_rx(Received::Data(RxData::new(0x182, false, true, &[0; 8])));
    bus.push_rx(Received::Remote { id: 0x181 });
    bus.push_rx(Received::Data(RxData::new(0x080, false, false, &[9])));
    assert_eq!(dev.read(&mut s), Ok(ReadStatus::Fresh));
    let st = dev.stats();
    assert_eq!((st.unknown_id, st.wrong_length, st.foreign_frames, st.samples), (3, 2, 1, 1), "{st:?}");
}

#[test]
fn stale_and_repeated_encoder_frames_do_not_make_a_sample() {
    let mut dev = device("classic");
    let mut s = EncoderSample::default();
    assert_eq!(cycle(&mut dev, &mut s), Ok(ReadStatus::Fresh));
    let before = s;
    // The drive repeats its last answer (counter 1) after SYNC 2, and goes quiet.
    dev.bus_mut().answer = false;
    dev.sync().unwrap();
    dev.bus_mut().reply(1);
    assert_eq!(dev.read(&mut s), Ok(ReadStatus::Stale));
    assert_eq!(s, before, "a stale read leaves the sample alone");
    assert_eq!(dev.stats().stale_frames, 2);
    // Now the answer to SYNC 2 arrives twice.
    dev.bus_mut().reply(2);
    dev.bus_mut().reply(2);
    assert_eq!(dev.read(&mut s), Ok(ReadStatus::Fresh));
    assert_eq!(dev.stats().repeated_frames, 2);
    assert_eq!(s.counter, before.counter + 1);
    // A frame from the future (no SYNC asked for it yet).
    dev.bus_mut().reply(9);
    assert_eq!(dev.read(&mut s), Ok(ReadStatus::Stale));
    assert_eq!(dev.stats().ahead_frames, 2);
}

#[test]
fn a_lost_sample_advances_the_counter_by_two() {
    let mut dev = device("fd");
    let mut s = EncoderSample::default();
    assert_eq!(cycle(&mut dev, &mut s), Ok(ReadStatus::Fresh));
    dev.bus_mut().answer = false;
    assert_eq!(cycle(&mut dev, &mut s), Ok(ReadStatus::Stale));
    dev.bus_mut().answer = true;
    assert_eq!(cycle(&mut dev, &mut s), Ok(ReadStatus::Fresh));
    assert_eq!(s.counter, 3, "the loop sees that one sample is missing");
    assert_eq!(dev.stats().skipped_samples, 1);
}

#[test]
fn a_read_takes_at_most_the_bound_and_the_rest_waits() {
    let mut dev = device("classic");
    let bound = settings("classic").frames_per_read_max as usize;
    let mut s = EncoderSample::default();
    dev.bus_mut().answer = false;
    dev.sync().unwrap();
    for _ in 0..bound {
        dev.bus_mut().bus.push_rx(Received::Data(RxData::new(0x7F0, false, false, &[0; 8])));
    }
    dev.bus_mut().reply(1);
    assert_eq!(dev.read(&mut s), Ok(ReadStatus::Stale), "the encoder frames are behind the bound");
    assert_eq!(dev.bus_mut().bus.rx_len(), 2);
    assert_eq!(dev.stats().read_bound_hits, 1);
    assert_eq!(dev.read(&mut s), Ok(ReadStatus::Fresh));
}

#[test]
fn fatal_error_frames_are_device_errors_and_warnings_are_counted() {
    use error_frame::*;
    let cases = [
        (CAN_ERR_BUSOFF, 0, Err(DeviceError::BusOff)),
        (CAN_ERR_CRTL, CAN_ERR_CRTL_TX_PASSIVE, Err(DeviceError::ErrorPassive)),
        (CAN_ERR_CRTL, CAN_ERR_CRTL_RX_OVERFLOW, Err(DeviceError::Protocol)),
        (CAN_ERR_CRTL, CAN_ERR_CRTL_RX_WARNING, Ok(ReadStatus::Fresh)),
    ];
    for (class, byte1, want) in cases {
        let mut dev = device("classic");
        let mut s = EncoderSample::default();
        dev.sync().unwrap();
        let mut data = [0u8; 8];
        data[1] = byte1;
        let bus = &mut dev.bus_mut().bus;
        // The error frame arrives before the encoder frames.
        let queued: Vec<Received> = std::iter::from_fn(|| bus.try_recv().unwrap()).collect();
        bus.push_rx(Received::Error { class, data });
        for r in queued {
            bus.push_rx(r);
        }
        assert_eq!(dev.read(&mut s), want, "class 0x{class:X} byte1 0x{byte1:02X}");
        assert_eq!(dev.stats().error_frames, 1);
    }
    let mut dev = device("classic");
    dev.bus_mut().bus.fail_recv = Some(RxError::Down);
    assert_eq!(dev.read(&mut EncoderSample::default()), Err(DeviceError::Disconnected));
}

#[test]
fn a_full_transmit_queue_is_tolerated_for_the_bound_then_faults() {
    let mut dev = device("classic");
    let bound = settings("classic").write_failures_max;
    dev.enable().unwrap();
    dev.write_torques(&[0.1; JOINTS]).unwrap();
    // Every send of `bound` cycles fails (2 torque frames + SYNC each): tolerated.
    dev.bus_mut().bus.fail_sends = Some((TxError::BufferFull, 3 * bound));
    for i in 0..bound {
        assert_eq!(dev.sync(), Ok(()), "failed cycle {} of {bound} is tolerated", i + 1);
    }
    dev.bus_mut().bus.fail_sends = Some((TxError::BufferFull, 1));
    assert_eq!(dev.sync(), Err(DeviceError::WriteFailed), "one more is a fault");
    assert_eq!(dev.stats().write_failures, u64::from(3 * bound + 1));
    // A good cycle resets the count.
    assert_eq!(dev.sync(), Ok(()));
    dev.bus_mut().bus.fail_sends = Some((TxError::BufferFull, 1));
    assert_eq!(dev.sync(), Ok(()));
    dev.bus_mut().bus.fail_sends = Some((TxError::Down, 1));
    assert_eq!(dev.sync(), Err(DeviceError::Disconnected));
}

#[test]
fn disable_sends_zero_torques_once_then_only_syncs() {
    let mut dev = device("classic");
    dev.enable().unwrap();
    dev.write_torques(&[0.3; JOINTS]).unwrap();
    dev.sync().unwrap();
    assert_eq!(dev.bus_mut().torques_nm, [0.3; AXES]);
    dev.bus_mut().bus.take_sent();
    dev.disable().unwrap();
    assert_eq!(dev.bus_mut().torques_nm, [0.0; AXES], "zero torque reaches the drives at once");
    dev.disable().unwrap();
    dev.sync().unwrap();
    let ids: Vec<u16> = dev.bus_mut().bus.take_sent().iter().map(|f| f.id).collect();
    assert_eq!(ids, [0x201, 0x202, 0x080], "one zero-torque set (not two), then SYNC alone");
}

#[test]
fn steady_state_cycles_allocate_nothing() {
    for kind in ["classic", "fd"] {
        let mut dev = device(kind);
        let mut s = EncoderSample::default();
        dev.enable().unwrap();
        for _ in 0..300 {
            dev.write_torques(&[0.2; JOINTS]).unwrap();
            cycle(&mut dev, &mut s).unwrap();
        }
        let ((), allocations) = tau_testkit::count_allocations(|| {
            for i in 0..5000 {
                dev.write_torques(&[0.001 * f64::from(i % 100); JOINTS]).unwrap();
                assert_eq!(cycle(&mut dev, &mut s), Ok(ReadStatus::Fresh));
                let _ = dev.commanded_torques_nm();
            }
        });
        assert_eq!(allocations, 0, "{kind}: {allocations} allocations in 5000 cycles");
    }
}
