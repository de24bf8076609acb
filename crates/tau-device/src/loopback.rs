//! [`LoopbackDevice`]: a physical stand-in for the TAU's drives, in process. Each joint is a rigid inertia with
//! viscous friction driven by its motor torque, integrated exactly over one period with the torque held
//! (zero-order hold), with quantised encoders and the one-period transport delay of a SYNC-driven bus.
//! Faults can be injected (frozen encoders, encoder jumps, read/write/enable errors, an external push).
//!
//! Not here: the coupled dynamics of the parallel mechanism (`tau-dynamics`, `tau-sim`); this model is
//! decoupled on purpose, enough to close a loop and exercise every fault path of the safety chain.

use crate::{Device, DeviceError, EncoderSample, JOINTS, ReadStatus};

/// Physical parameters of the loopback joints.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopbackParams {
    /// The bus period: time advanced by one [`Device::sync`] (s).
    pub period_s: f64,
    /// Inertia of each joint as seen by its motor (kg·m²), > 0.
    pub inertia_kg_m2: [f64; JOINTS],
    /// Viscous friction (N·m·s/rad), ≥ 0.
    pub damping_nm_s_per_rad: [f64; JOINTS],
    /// The drives' own torque saturation (N·m), > 0.
    pub torque_nm_max: [f64; JOINTS],
    /// Encoder resolution (counts per revolution), ≥ 1.
    pub encoder_counts_per_rev: u32,
    /// Joint angles at start (rad).
    pub q0_rad: [f64; JOINTS],
}

impl Default for LoopbackParams {
    /// 1 kHz, 5·10⁻³ kg·m², 0.02 N·m·s/rad, 3 N·m drives, 20-bit encoders, all joints at zero.
    fn default() -> Self {
        LoopbackParams {
            period_s: 1e-3,
            inertia_kg_m2: [5e-3; JOINTS],
            damping_nm_s_per_rad: [0.02; JOINTS],
            torque_nm_max: [3.0; JOINTS],
            encoder_counts_per_rev: 1 << 20,
            q0_rad: [0.0; JOINTS],
        }
    }
}

/// Six decoupled joints `J q̈ = τ + τ_ext − b q̇`, stepped once per [`Device::sync`].
///
/// Timing follows a SYNC-driven bus: at `sync` the joints are integrated over the period that just ended with
/// the torque latched at the previous `sync`, the encoders are sampled (the sample `read` returns next), and
/// the torque written during this cycle is latched for the coming period.
#[derive(Clone, Debug)]
pub struct LoopbackDevice {
    params: LoopbackParams,
    /// Per joint: e^(−b/J·dt).
    decay: [f64; JOINTS],
    q_rad: [f64; JOINTS],
    qd_rad_per_s: [f64; JOINTS],
    /// Torque the drives apply during the current period (N·m).
    applied_nm: [f64; JOINTS],
    /// The last accepted command (N·m), latched at the next sync.
    command_nm: [f64; JOINTS],
    enabled: bool,
    sample: EncoderSample,
    unread: bool,
    time_ns: u64,
    // Injected faults.
    frozen: bool,
    offset_rad: [f64; JOINTS],
    read_error: Option<DeviceError>,
    write_error: Option<DeviceError>,
    enable_error: Option<DeviceError>,
    external_nm: [f64; JOINTS],
}

impl LoopbackDevice {
    /// A disabled device at rest at `params.q0_rad`, with a first sample already taken.
    ///
    /// # Panics
    /// If a parameter is outside its documented range (a programming error, not data).
    pub fn new(params: LoopbackParams) -> LoopbackDevice {
        assert!(params.period_s > 0.0 && params.period_s.is_finite(), "period_s must be positive");
        assert!(params.inertia_kg_m2.iter().all(|&j| j > 0.0 && j.is_finite()), "inertia must be positive");
        assert!(params.damping_nm_s_per_rad.iter().all(|&b| b >= 0.0 && b.is_finite()), "damping must be >= 0");
        assert!(params.torque_nm_max.iter().all(|&t| t > 0.0 && t.is_finite()), "torque_nm_max must be positive");
        assert!(params.encoder_counts_per_rev >= 1, "encoder_counts_per_rev must be >= 1");
        let decay = std::array::from_fn(|j| {
            (-params.damping_nm_s_per_rad[j] / params.inertia_kg_m2[j] * params.period_s).exp()
        });
        let mut dev = LoopbackDevice {
            q_rad: params.q0_rad,
            params,
            decay,
            qd_rad_per_s: [0.0; JOINTS],
            applied_nm: [0.0; JOINTS],
            command_nm: [0.0; JOINTS],
            enabled: false,
            sample: EncoderSample::default(),
            unread: false,
            time_ns: 0,
            frozen: false,
            offset_rad: [0.0; JOINTS],
            read_error: None,
            write_error: None,
            enable_error: None,
            external_nm: [0.0; JOINTS],
        };
        dev.take_sample();
        dev
    }

    /// The parameters it was built with.
    pub fn params(&self) -> &LoopbackParams {
        &self.params
    }

    /// True joint state: angles (rad) and velocities (rad/s).
    pub fn state(&self) -> ([f64; JOINTS], [f64; JOINTS]) {
        (self.q_rad, self.qd_rad_per_s)
    }

    /// Moves the joints (rad) and sets their velocities (rad/s) at once, as a hand or a test would.
    pub fn set_state(&mut self, q_rad: [f64; JOINTS], qd_rad_per_s: [f64; JOINTS]) {
        self.q_rad = q_rad;
        self.qd_rad_per_s = qd_rad_per_s;
    }

    /// The motor torques applied during the current period (N·m): zero while disabled.
    pub fn applied_torques_nm(&self) -> [f64; JOINTS] {
        self.applied_nm
    }

    /// Injects frozen encoders: while `true`, `sync` produces no new sample (the counter stops).
    pub fn freeze_encoders(&mut self, frozen: bool) {
        self.frozen = frozen;
    }

    /// Injects an encoder jump: from the next sample on, joint `joint` (0-based) reads `rad` more than it is.
    pub fn offset_encoder(&mut self, joint: usize, rad: f64) {
        self.offset_rad[joint] += rad;
    }

    /// Injects read failures: while `Some`, every `read` returns that error.
    pub fn fail_reads(&mut self, error: Option<DeviceError>) {
        self.read_error = error;
    }

    /// Injects write failures: while `Some`, every `write_torques` returns that error (the command is not sent).
    pub fn fail_writes(&mut self, error: Option<DeviceError>) {
        self.write_error = error;
    }

    /// Injects enable failures: while `Some`, `enable` returns that error.
    pub fn fail_enable(&mut self, error: Option<DeviceError>) {
        self.enable_error = error;
    }

    /// An external torque on the joints (N·m), e.g. the user's hand; applies whether the drives are on or off.
    pub fn push_nm(&mut self, torques_nm: [f64; JOINTS]) {
        self.external_nm = torques_nm;
    }

    fn take_sample(&mut self) {
        if self.frozen {
            return;
        }
        let quantum_rad = std::f64::consts::TAU / f64::from(self.params.encoder_counts_per_rev);
        for j in 0..JOINTS {
            self.sample.q_rad[j] = ((self.q_rad[j] + self.offset_rad[j]) / quantum_rad).round() * quantum_rad;
        }
        self.sample.counter = self.sample.counter.wrapping_add(1);
        self.sample.t_ns = self.time_ns;
        self.unread = true;
    }

    /// Exact solution of `J q̈ = τ − b q̇` over one period with τ held.
    fn integrate(&mut self) {
        let dt = self.params.period_s;
        for j in 0..JOINTS {
            let tau = self.applied_nm[j] + self.external_nm[j];
            let (inertia, b, e) = (self.params.inertia_kg_m2[j], self.params.damping_nm_s_per_rad[j], self.decay[j]);
            let (q0, v0) = (self.q_rad[j], self.qd_rad_per_s[j]);
            if b > 0.0 {
                let v_inf = tau / b;
                let a = b / inertia;
                self.qd_rad_per_s[j] = v_inf + (v0 - v_inf) * e;
                self.q_rad[j] = q0 + v_inf * dt + (v0 - v_inf) * (1.0 - e) / a;
            } else {
                self.qd_rad_per_s[j] = v0 + tau / inertia * dt;
                self.q_rad[j] = q0 + v0 * dt + 0.5 * tau / inertia * dt * dt;
            }
        }
        self.time_ns += (dt * 1e9).round() as u64;
    }
}

impl Device for LoopbackDevice {
    fn enable(&mut self) -> Result<(), DeviceError> {
        if let Some(e) = self.enable_error {
            return Err(e);
        }
        self.enabled = true;
        Ok(())
    }

    fn disable(&mut self) -> Result<(), DeviceError> {
        self.enabled = false;
        self.command_nm = [0.0; JOINTS];
        self.applied_nm = [0.0; JOINTS];
        Ok(())
    }

    fn is_enabled(&self) -> bool {
        self.enabled
    }

    fn read(&mut self, out: &mut EncoderSample) -> Result<ReadStatus, DeviceError> {
        if let Some(e) = self.read_error {
            return Err(e);
        }
        if !self.unread {
            return Ok(ReadStatus::Stale);
        }
        self.unread = false;
        *out = self.sample;
        Ok(ReadStatus::Fresh)
    }

    fn write_torques(&mut self, torques_nm: &[f64; JOINTS]) -> Result<(), DeviceError> {
        if !crate::check_torque_write(self.enabled, torques_nm)? {
            return Ok(());
        }
        if let Some(e) = self.write_error {
            return Err(e);
        }
        for ((c, &t), &max) in self.command_nm.iter_mut().zip(torques_nm).zip(&self.params.torque_nm_max) {
            *c = t.clamp(-max, max);
        }
        Ok(())
    }

    fn sync(&mut self) -> Result<(), DeviceError> {
        self.integrate();
        self.take_sample();
        self.applied_nm = if self.enabled { self.command_nm } else { [0.0; JOINTS] };
        Ok(())
    }

    fn commanded_torques_nm(&self) -> [f64; JOINTS] {
        if self.enabled { self.command_nm } else { [0.0; JOINTS] }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn device(damping: f64) -> LoopbackDevice {
        LoopbackDevice::new(LoopbackParams {
            damping_nm_s_per_rad: [damping; JOINTS],
            encoder_counts_per_rev: u32::MAX,
            ..LoopbackParams::default()
        })
    }

    /// Constant torque from rest: q(t) = (τ/b)·(t − (1 − e^(−at))/a), checked against the closed form.
    #[test]
    fn constant_torque_matches_the_analytic_solution() {
        for damping in [0.0, 0.02, 0.5] {
            let mut dev = device(damping);
            dev.enable().unwrap();
            let tau = 0.01;
            dev.write_torques(&[tau; JOINTS]).unwrap();
            dev.sync().unwrap(); // latches τ; the period before had zero torque.
            let steps = 500;
            for _ in 0..steps {
                dev.sync().unwrap();
            }
            let t = steps as f64 * 1e-3;
            let inertia = 5e-3;
            let expected = if damping > 0.0 {
                let a = damping / inertia;
                tau / damping * (t - (1.0 - (-a * t).exp()) / a)
            } else {
                0.5 * tau / inertia * t * t
            };
            let (q, _) = dev.state();
            assert!((q[0] - expected).abs() < 1e-12 * expected.abs().max(1.0), "b={damping}: {} vs {expected}", q[0]);
        }
    }

    #[test]
    fn torque_is_delayed_by_one_period_and_saturated_by_the_drive() {
        let mut dev = device(0.02);
        dev.enable().unwrap();
        dev.write_torques(&[10.0, -10.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
        assert_eq!(dev.commanded_torques_nm()[..3], [3.0, -3.0, 1.0]);
        assert_eq!(dev.applied_torques_nm(), [0.0; JOINTS]);
        dev.sync().unwrap();
        assert_eq!(dev.applied_torques_nm()[..3], [3.0, -3.0, 1.0]);
        assert_eq!(dev.state().0, [0.0; JOINTS], "no motion during the period before the latch");
    }

    #[test]
    fn encoders_are_quantised() {
        let mut dev = LoopbackDevice::new(LoopbackParams { encoder_counts_per_rev: 4, ..LoopbackParams::default() });
        dev.set_state([1.0, 0.7, -0.7, 2.0, 0.0, 3.0], [0.0; JOINTS]);
        dev.sync().unwrap();
        let mut s = EncoderSample::default();
        dev.read(&mut s).unwrap();
        let h = std::f64::consts::FRAC_PI_2;
        assert_eq!(s.q_rad, [h, 0.0, 0.0, h, 0.0, 2.0 * h]);
    }

    #[test]
    fn injected_faults_show_up() {
        let mut dev = device(0.02);
        let mut s = EncoderSample::default();
        dev.read(&mut s).unwrap();
        let first = s.counter;
        dev.freeze_encoders(true);
        dev.sync().unwrap();
        assert_eq!(dev.read(&mut s), Ok(ReadStatus::Stale));
        assert_eq!(s.counter, first);
        dev.freeze_encoders(false);
        dev.offset_encoder(2, 0.5);
        dev.sync().unwrap();
        assert_eq!(dev.read(&mut s), Ok(ReadStatus::Fresh));
        assert!((s.q_rad[2] - 0.5).abs() < 1e-6);
        dev.fail_reads(Some(DeviceError::BusOff));
        assert_eq!(dev.read(&mut s), Err(DeviceError::BusOff));
        dev.fail_enable(Some(DeviceError::Timeout));
        assert_eq!(dev.enable(), Err(DeviceError::Timeout));
        dev.fail_enable(None);
        dev.enable().unwrap();
        dev.fail_writes(Some(DeviceError::WriteFailed));
        assert_eq!(dev.write_torques(&[0.1; JOINTS]), Err(DeviceError::WriteFailed));
        assert_eq!(dev.commanded_torques_nm(), [0.0; JOINTS]);
    }

    #[test]
    fn an_external_push_moves_a_disabled_device() {
        let mut dev = device(0.02);
        dev.push_nm([0.1; JOINTS]);
        for _ in 0..10 {
            dev.sync().unwrap();
        }
        assert!(dev.state().1[0] > 0.0);
        assert_eq!(dev.applied_torques_nm(), [0.0; JOINTS]);
    }
}
