//! The daemon's loop in-process, without threads: the simulated device and the control cycle exactly as `taud`
//! builds them (`tau_setup::build`), behind [`Faulty`] — a wrapper device that injects each fault cause of the
//! safety chain — driven by `tau_loop::Driver` on a [`ManualClock`] (deterministic: no real time).
//!
//! Not here: the binary (`cli.rs`, `main_job.rs`), real time (`alloc.rs`).

use std::path::Path;
use std::rc::Rc;

use tau_device::{Device, DeviceError, EncoderSample, JOINTS, ReadStatus};
use tau_loop::ring::{Consumer, Producer, ring};
use tau_loop::{Driver, Link, LoopCore, ManualClock, Mode, StepEnd, Telemetry};
use tau_setup::{DaemonConfig, DevicePlan, HapticCycle, SimPlan};
use tau_sim::SimDevice;

/// The simulated device with faults to inject. With none set it is the plain `SimDevice`.
pub struct Faulty {
    /// The simulated device.
    pub sim: SimDevice,
    /// Encoders frozen: `read` reports `Stale`.
    pub freeze: bool,
    /// Added to every joint angle read (rad).
    pub offset_rad: [f64; JOINTS],
    /// Added to `offset_rad` at every fresh read (rad per read).
    pub ramp_rad: [f64; JOINTS],
    /// `read` fails with this.
    pub fail_read: Option<DeviceError>,
    /// `write_torques` fails with this.
    pub fail_write: Option<DeviceError>,
    /// `sync` takes this long on the manual clock (ns): deadline overruns.
    pub stall_ns: u64,
    /// The reported pose moves by this much more at every fresh read (m per read), consistently: the angles
    /// reported are the inverse kinematics of the shifted pose (needs `kinematics`).
    pub shift_ramp_m: [f64; 3],
    shift_m: [f64; 3],
    /// For the pose shift.
    pub kinematics: Option<tau_kinematics::Kinematics>,
    clock: Rc<ManualClock>,
}

impl Faulty {
    /// No fault injected.
    pub fn new(sim: SimDevice, clock: Rc<ManualClock>) -> Faulty {
        Faulty {
            sim,
            freeze: false,
            offset_rad: [0.0; JOINTS],
            ramp_rad: [0.0; JOINTS],
            fail_read: None,
            fail_write: None,
            stall_ns: 0,
            shift_ramp_m: [0.0; 3],
            shift_m: [0.0; 3],
            kinematics: None,
            clock,
        }
    }
}

impl Device for Faulty {
    fn enable(&mut self) -> Result<(), DeviceError> {
        self.sim.enable()
    }

    fn disable(&mut self) -> Result<(), DeviceError> {
        self.sim.disable()
    }

    fn is_enabled(&self) -> bool {
        self.sim.is_enabled()
    }

    fn read(&mut self, out: &mut EncoderSample) -> Result<ReadStatus, DeviceError> {
        if let Some(e) = self.fail_read {
            return Err(e);
        }
        if self.freeze {
            return Ok(ReadStatus::Stale);
        }
        let status = self.sim.read(out)?;
        if status == ReadStatus::Fresh {
            for j in 0..JOINTS {
                self.offset_rad[j] += self.ramp_rad[j];
                out.q_rad[j] += self.offset_rad[j];
            }
            if let Some(kin) = self.kinematics.as_ref().filter(|_| self.shift_ramp_m != [0.0; 3]) {
                for i in 0..3 {
                    self.shift_m[i] += self.shift_ramp_m[i];
                }
                let q = tau_kinematics::Joints::from_column_slice(&out.q_rad);
                let true_pose = kin.forward(&q, &kin.geometry().home).expect("the simulated pose has FK").tcp;
                let moved = tau_kinematics::Pose::new(
                    true_pose.position_m + nalgebra::Vector3::from(self.shift_m),
                    true_pose.orientation,
                );
                let reported = kin.inverse(&moved, &q).expect("the shifted pose is reachable");
                out.q_rad.copy_from_slice(reported.as_slice());
            }
        }
        Ok(status)
    }

    fn write_torques(&mut self, torques_nm: &[f64; JOINTS]) -> Result<(), DeviceError> {
        match self.fail_write {
            Some(e) => Err(e),
            None => self.sim.write_torques(torques_nm),
        }
    }

    fn sync(&mut self) -> Result<(), DeviceError> {
        self.clock.advance_ns(self.stall_ns);
        self.sim.sync()
    }

    fn commanded_torques_nm(&self) -> [f64; JOINTS] {
        self.sim.commanded_torques_nm()
    }
}

/// The simulated device, the cycle and its walls, built as the daemon builds them (`tau_setup::build`) from a
/// configuration with `[device] kind = "sim"`.
pub fn sim_rig(cfg: &DaemonConfig) -> (SimDevice, HapticCycle, Vec<tau_haptics::Wall>) {
    let tau_setup::Rig { cycle, walls, device } = tau_setup::build(cfg).expect("the simulated device and the cycle");
    let DevicePlan::Sim(SimPlan { device, .. }) = device else { panic!("the configuration's device is not simulated") };
    (device, cycle, walls)
}

/// The loop, the device and the cycle, stepped by hand.
pub struct Rig {
    pub core: LoopCore,
    pub dev: Faulty,
    pub cycle: HapticCycle,
    pub driver: Driver,
    pub clock: Rc<ManualClock>,
    pub link: Link,
    pub walls: Vec<tau_haptics::Wall>,
    tx: Producer<Telemetry>,
    rx: Consumer<Telemetry>,
    /// Every record, in order.
    pub log: Vec<Telemetry>,
}

impl Rig {
    /// The rig of the configuration `path`, armed by itself.
    pub fn new(path: &Path) -> Rig {
        let mut cfg = DaemonConfig::load(path).expect("config");
        cfg.tau.daemon.safety.auto_arm = true;
        let (device, cycle, walls) = sim_rig(&cfg);
        let clock = Rc::new(ManualClock::new(0));
        let (tx, rx) = ring(64);
        Rig {
            core: LoopCore::new(cfg.loop_settings()),
            dev: Faulty::new(device, Rc::clone(&clock)),
            cycle,
            driver: Driver::new(cfg.period_ns, 0),
            clock,
            link: Link::new(),
            walls,
            tx,
            rx,
            log: Vec::new(),
        }
    }

    /// One cycle; returns its record.
    pub fn step(&mut self) -> Telemetry {
        let end =
            self.driver.step(&mut self.core, &mut self.dev, &mut self.cycle, &*self.clock, &self.link, &mut self.tx);
        assert_ne!(end, StepEnd::Forced);
        while let Some(r) = self.rx.pop() {
            self.log.push(r);
        }
        *self.log.last().expect("a record")
    }

    /// Steps until the loop has taken the tool from the simulated user's hand (armed by itself after the
    /// stillness check, the first torque written; the scenario's clock starts then); returns the cycles run.
    pub fn take(&mut self) -> u64 {
        while self.dev.sim.held() {
            self.step();
            assert!(self.core.cycles() < 2000, "armed within 2000 cycles (mode {})", self.core.mode());
        }
        self.core.cycles()
    }

    /// `n` cycles.
    pub fn steps(&mut self, n: usize) {
        for _ in 0..n {
            self.step();
        }
    }

    /// Steps until a fault (at most `bound` cycles); returns the cycles it took, counted from the next one (1).
    pub fn cycles_until_fault(&mut self, bound: usize) -> usize {
        for n in 1..=bound {
            self.step();
            if matches!(self.core.mode(), Mode::Fault(_)) {
                return n;
            }
        }
        panic!("no fault within {bound} cycles; mode {}", self.core.mode());
    }

    /// For `n` more cycles: the mode stays `expected`, the torque written and commanded is zero, the device
    /// disabled.
    pub fn assert_zero_torque_for(&mut self, n: usize, expected: Mode) {
        for _ in 0..n {
            let r = self.step();
            assert_eq!(r.torque_nm, [0.0; JOINTS], "cycle {}", r.cycle);
            assert_eq!(self.dev.commanded_torques_nm(), [0.0; JOINTS], "cycle {}", r.cycle);
            assert_eq!(self.dev.sim.plant().applied_nm(), nalgebra::Vector6::zeros(), "cycle {}: applied", r.cycle);
            assert!(!self.dev.is_enabled(), "cycle {}: the device is disabled in a fault", r.cycle);
            assert_eq!(self.core.mode(), expected, "the first cause stays latched");
        }
    }
}
