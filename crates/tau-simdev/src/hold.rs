//! The HIL driver's control law: hold the joints where the first sample found them, with the gravity-holding
//! torques of the operating point as feed-forward and a soft joint-space PD on top, clamped to the torque limits.
//! Soft on purpose: in the emulated guest the loop is not real time, and a soft law stays stable with several
//! periods of delay.
//!
//! Not here: the daemon's control law (`tau-law`, LQR with integral action).

use tau_device::JOINTS;

/// Stiffness of the hold (N·m/rad).
pub const KP_NM_PER_RAD: f64 = 10.0;
/// Damping of the hold (N·m·s/rad).
pub const KD_NM_S_PER_RAD: f64 = 0.05;

/// The hold law.
#[derive(Clone, Debug)]
pub struct Hold {
    gravity_nm: [f64; JOINTS],
    torque_nm_max: [f64; JOINTS],
    period_s: f64,
    q_ref_rad: Option<[f64; JOINTS]>,
    last_q_rad: [f64; JOINTS],
    qd_rad_per_s: [f64; JOINTS],
    cycles_since_fresh: u32,
    offset_rad: [f64; JOINTS],
}

impl Hold {
    /// A hold with these feed-forward torques and limits at this period.
    pub fn new(gravity_nm: [f64; JOINTS], torque_nm_max: [f64; JOINTS], period_s: f64) -> Hold {
        Hold {
            gravity_nm,
            torque_nm_max,
            period_s,
            q_ref_rad: None,
            last_q_rad: [0.0; JOINTS],
            qd_rad_per_s: [0.0; JOINTS],
            cycles_since_fresh: 0,
            offset_rad: [0.0; JOINTS],
        }
    }

    /// Moves the held position by `offset_rad` from where the first sample found it.
    pub fn set_offset(&mut self, offset_rad: [f64; JOINTS]) {
        self.offset_rad = offset_rad;
    }

    /// The torques for this cycle. `fresh` says whether `q_rad` is a new sample.
    pub fn update(&mut self, q_rad: &[f64; JOINTS], fresh: bool) -> [f64; JOINTS] {
        self.cycles_since_fresh += 1;
        if fresh {
            if self.q_ref_rad.is_some() {
                let dt = self.period_s * f64::from(self.cycles_since_fresh);
                self.qd_rad_per_s = std::array::from_fn(|j| (q_rad[j] - self.last_q_rad[j]) / dt);
            }
            self.last_q_rad = *q_rad;
            self.cycles_since_fresh = 0;
            self.q_ref_rad.get_or_insert(*q_rad);
        }
        let Some(q_ref) = self.q_ref_rad else { return self.gravity_nm };
        std::array::from_fn(|j| {
            let t = self.gravity_nm[j] + KP_NM_PER_RAD * (q_ref[j] + self.offset_rad[j] - self.last_q_rad[j])
                - KD_NM_S_PER_RAD * self.qd_rad_per_s[j];
            t.clamp(-self.torque_nm_max[j], self.torque_nm_max[j])
        })
    }
}
