//! The per-cycle control law: state feedback about the reference, integral action kept as a torque,
//! conditional-integration anti-windup, bumpless entry, and the law's torque saturation (which the anti-windup
//! reads). The loop clamps again before every device write (`tau_loop::torque`).
//!
//! Not here: validation of the gains (`gains.rs`), anything geometric (the reference comes from `tau-haptics`).

use nalgebra::{Matrix6, SMatrix, SVector, Vector6};

use crate::{Gains, GainsError, JOINTS, STATES};

/// Measured joint state (encoders): angles and angular velocities.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointState {
    /// Joint angles `q` (rad), thesis order `[θc1, θa1, θc2, θa2, θc3, θa3]`.
    pub q_rad: Vector6<f64>,
    /// Joint velocities `q̇` (rad/s).
    pub qd_rad_per_s: Vector6<f64>,
}

/// Joint reference while in contact: the contact point's inverse kinematics and the sliding velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointReference {
    /// Reference joint angles `q_ref` (rad).
    pub q_rad: Vector6<f64>,
    /// Reference joint velocities `q̇_ref` (rad/s).
    pub qd_rad_per_s: Vector6<f64>,
}

/// Which input of [`ControlLaw`] was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Signal {
    /// The measured joint state.
    Measured,
    /// The joint reference.
    Reference,
    /// The feed-forward torque.
    Feedforward,
    /// The soft-start limit scale.
    LimitScale,
    /// The matrix given to [`ControlLaw::remap_integral`].
    IntegralMap,
    /// The torque projector given to [`ControlLaw::update_projected`].
    TorqueProjector,
}

/// Why a cycle produced zero torque (or, for [`ControlLaw::remap_integral`], reset the integrator).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LawFault {
    /// An input contained NaN or an infinity; the state of the law was left unchanged.
    NonFiniteInput(Signal),
    /// The computed torque overflowed (inputs finite but absurdly large); the state was left unchanged.
    NonFiniteTorque,
}

impl std::fmt::Display for LawFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LawFault::NonFiniteInput(signal) => {
                let what = match signal {
                    Signal::Measured => "the measured joint state",
                    Signal::Reference => "the joint reference",
                    Signal::Feedforward => "the feed-forward torque",
                    Signal::LimitScale => "the torque limit scale",
                    Signal::IntegralMap => "the integral remapping matrix",
                    Signal::TorqueProjector => "the contact torque projector",
                };
                write!(f, "control law: {what} is not finite; zero torque commanded")
            }
            LawFault::NonFiniteTorque => {
                f.write_str("control law: the computed torque overflowed; zero torque commanded")
            }
        }
    }
}

impl std::error::Error for LawFault {}

/// Whether a joint's torque was cut by the clamp this cycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Saturation {
    /// Within the limit.
    Within,
    /// Cut to `+limit`.
    Upper,
    /// Cut to `−limit`.
    Lower,
}

/// One cycle's output. `command_nm` is the only torque to write to the drives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Torques {
    /// Clamped motor torques (N·m): `|command_nm[j]| ≤ limit_scale · torque_nm_max[j]` always.
    pub command_nm: Vector6<f64>,
    /// `command_nm − feedforward_nm` (N·m): what the controller adds to gravity compensation, i.e. the rendered
    /// contact torque (zero in free space unless the feed-forward itself saturates; zero on a fault).
    /// `tau-haptics` turns it into the TCP force for its release decision.
    pub interaction_nm: Vector6<f64>,
    /// Per joint, whether and where the clamp cut.
    pub saturation: [Saturation; JOINTS],
    /// Set when the cycle was refused: then `command_nm` is zero.
    pub fault: Option<LawFault>,
}

/// The runtime LQR-with-integral-action law. Built once from [`Gains`]; [`ControlLaw::update`] once per cycle.
#[derive(Clone, Debug)]
pub struct ControlLaw {
    l: SMatrix<f64, JOINTS, STATES>,
    /// The designed gain; `l` is this with its angle columns scaled by `stiffness_scale`.
    l_designed: SMatrix<f64, JOINTS, STATES>,
    stiffness_scale: f64,
    l_i: Matrix6<f64>,
    l_u: Matrix6<f64>,
    period_s: f64,
    torque_nm_max: Vector6<f64>,
    /// Integral torque `z = −l_i i` (N·m).
    integral_nm: Vector6<f64>,
    /// The last accepted cycle's `command − feedforward` (N·m): the torque the delayed plant is still receiving,
    /// as a deviation from the equilibrium.
    previous_nm: Vector6<f64>,
    in_contact: bool,
}

impl ControlLaw {
    /// Builds the law from validated gains; the integrator starts at zero, in free space.
    ///
    /// # Errors
    /// As [`Gains::validate`].
    pub fn new(gains: &Gains) -> Result<ControlLaw, GainsError> {
        gains.validate()?;
        let l = SMatrix::from_fn(|r, c| gains.l[r][c]);
        Ok(ControlLaw {
            l,
            l_designed: l,
            stiffness_scale: 1.0,
            l_i: Matrix6::from_fn(|r, c| gains.l_i[r][c]),
            l_u: Matrix6::from_fn(|r, c| gains.l_u[r][c]),
            period_s: gains.period_s,
            torque_nm_max: Vector6::from_fn(|j, _| gains.torque_nm_max[j]),
            integral_nm: Vector6::zeros(),
            previous_nm: Vector6::zeros(),
            in_contact: false,
        })
    }

    /// One control cycle.
    ///
    /// - `reference = None` (free space): `u = u_ff`, integrator reset.
    /// - `reference = Some(r)`: on the first such cycle after free space the integrator starts at zero
    ///   (bumpless entry); then `u = u_ff − L (x̃ − x̃_ref) − l_u w + z` with `z = −l_i i` and `w` the previous
    ///   accepted cycle's `command − feedforward` (what a one-period transport delay still applies; `l_u = 0`
    ///   without delay), and after the clamp
    ///   `z ← z − l_i h (q_ref − q)` for every joint whose torque is not saturated in the direction of that
    ///   step, then `z_j` is bounded to `[−limit_j − u_ff,j, limit_j − u_ff,j]`.
    ///
    /// `limit_scale` multiplies the torque limits (soft start); it is clamped into `[0, 1]`. A non-finite input
    /// returns zero torque with [`Torques::fault`] set and leaves the law's state unchanged.
    pub fn update(
        &mut self,
        measured: &JointState,
        reference: Option<&JointReference>,
        feedforward_nm: &Vector6<f64>,
        limit_scale: f64,
    ) -> Torques {
        self.update_projected(measured, reference, feedforward_nm, limit_scale, None)
    }

    /// [`ControlLaw::update`] with the torque the law adds to the feed-forward, and each integral step, mapped
    /// through `projector` (joint torque → joint torque) before the clamp: `u = u_ff + P (−L (x̃ − x̃_ref) − l_u w
    /// + z)`, `z ← z + P Δz`. In contact the renderer's `torque_projector` keeps only the force along the walls'
    /// normals and the moments, so the device does not push the tool sideways. `None`: as `update`.
    pub fn update_projected(
        &mut self,
        measured: &JointState,
        reference: Option<&JointReference>,
        feedforward_nm: &Vector6<f64>,
        limit_scale: f64,
        projector: Option<&Matrix6<f64>>,
    ) -> Torques {
        if let Some(fault) = input_fault(measured, reference, feedforward_nm, limit_scale).or_else(|| {
            projector
                .filter(|p| !p.iter().all(|v| v.is_finite()))
                .map(|_| LawFault::NonFiniteInput(Signal::TorqueProjector))
        }) {
            return self.refuse(fault);
        }
        let limit_nm = self.torque_nm_max * limit_scale.clamp(0.0, 1.0);
        let Some(r) = reference else {
            let Some(out) = emit(feedforward_nm, feedforward_nm, &limit_nm) else {
                return self.refuse(LawFault::NonFiniteTorque);
            };
            self.reset();
            self.previous_nm = out.interaction_nm;
            return out;
        };
        let entering = !self.in_contact;
        let integral_nm = if entering { Vector6::zeros() } else { self.integral_nm };
        let error_x: SVector<f64, STATES> = SVector::from_fn(|k, _| {
            if k < JOINTS {
                measured.qd_rad_per_s[k] - r.qd_rad_per_s[k]
            } else {
                measured.q_rad[k - JOINTS] - r.q_rad[k - JOINTS]
            }
        });
        let deviation_nm = -(self.l * error_x) - self.l_u * self.previous_nm + integral_nm;
        // Projected (a force along the walls' normals): saturate by scaling the whole deviation, so that a torque
        // limit shortens the force without turning it (a per-joint clamp would push the tool sideways).
        let (deviation_nm, scaled) = match projector {
            Some(p) => direction_preserving(&(p * deviation_nm), feedforward_nm, &limit_nm),
            None => (deviation_nm, 1.0),
        };
        let raw_nm = feedforward_nm + deviation_nm;
        let Some(mut out) = emit(&raw_nm, feedforward_nm, &limit_nm) else {
            return self.refuse(LawFault::NonFiniteTorque);
        };
        if scaled < 1.0 {
            mark_scaled_saturation(&mut out, &deviation_nm);
        }
        let step_nm = -(self.l_i * (r.q_rad - measured.q_rad)) * self.period_s;
        let step_nm = projector.map_or(step_nm, |p| p * step_nm);
        if !step_nm.iter().all(|v| v.is_finite()) {
            return self.refuse(LawFault::NonFiniteTorque);
        }
        self.in_contact = true;
        self.integral_nm = integral_nm;
        self.previous_nm = out.interaction_nm;
        self.integrate(&step_nm, &out.saturation, &limit_nm, feedforward_nm);
        out
    }

    /// Conditional integration: joint `j` takes its step unless its torque is saturated and the step pushes
    /// further into that saturation; then `u_ff,j + z_j` is kept within `±limit_j`.
    fn integrate(
        &mut self,
        step_nm: &Vector6<f64>,
        saturation: &[Saturation; JOINTS],
        limit_nm: &Vector6<f64>,
        feedforward_nm: &Vector6<f64>,
    ) {
        for j in 0..JOINTS {
            let winds_up = match saturation[j] {
                Saturation::Within => false,
                Saturation::Upper => step_nm[j] > 0.0,
                Saturation::Lower => step_nm[j] < 0.0,
            };
            let z = if winds_up { self.integral_nm[j] } else { self.integral_nm[j] + step_nm[j] };
            // max/min instead of clamp: no panic path even for degenerate bounds.
            self.integral_nm[j] = z.max(-limit_nm[j] - feedforward_nm[j]).min(limit_nm[j] - feedforward_nm[j]);
        }
    }

    /// Zero torque for a refused cycle, through the same clamp as every other torque.
    fn refuse(&self, fault: LawFault) -> Torques {
        let zero = Vector6::zeros();
        let mut out = emit(&zero, &zero, &self.torque_nm_max).unwrap_or(Torques {
            command_nm: zero,
            interaction_nm: zero,
            saturation: [Saturation::Within; JOINTS],
            fault: None,
        });
        out.fault = Some(fault);
        out
    }

    /// Scales the position stiffness: the gain's joint-angle columns become `scale` × the designed ones (the
    /// velocity, integral and delay gains stay). Call it between cycles; no allocation.
    ///
    /// # Errors
    /// `scale` must be finite and in `(0, 1]` (a scale above the design is not offered); otherwise nothing
    /// changes and the scale in force is returned.
    pub fn set_stiffness_scale(&mut self, scale: f64) -> Result<(), f64> {
        if !(scale.is_finite() && scale > 0.0 && scale <= 1.0) {
            return Err(self.stiffness_scale);
        }
        self.stiffness_scale = scale;
        self.scale_angle_columns();
        Ok(())
    }

    /// Replaces the designed gains (a gain schedule's blend, `crate::Schedule::apply`): `L` at the present
    /// stiffness scale, `l_i`, `l_u`. The integral torque `z` and the previous command are kept, so the torque
    /// moves only by `ΔL` times the present error: bumpless. Call it between cycles; no allocation. A non-finite
    /// matrix is not taken (the gains in force stay).
    pub fn set_matrices(&mut self, l: &SMatrix<f64, JOINTS, STATES>, l_i: &Matrix6<f64>, l_u: &Matrix6<f64>) {
        let finite = l.iter().chain(l_i.iter()).chain(l_u.iter()).all(|v| v.is_finite());
        if !finite {
            return;
        }
        self.l_designed = *l;
        self.l_i = *l_i;
        self.l_u = *l_u;
        self.scale_angle_columns();
    }

    /// `l` from `l_designed` at the stiffness scale: the angle columns scaled.
    fn scale_angle_columns(&mut self) {
        self.l = self.l_designed;
        for c in JOINTS..STATES {
            for r in 0..JOINTS {
                self.l[(r, c)] *= self.stiffness_scale;
            }
        }
    }

    /// The joint-angle gain in force, `∂u/∂q_ref` (N·m/rad): the angle columns of `L` at the present stiffness
    /// scale. A reference moved by `Δq` moves the torque by `L_q Δq` at once (before the plant responds): what
    /// bounds a commanded wall's speed (`tau-setup`'s command slew).
    pub fn angle_gain_nm_per_rad(&self) -> Matrix6<f64> {
        self.l.fixed_view::<JOINTS, JOINTS>(0, JOINTS).into_owned()
    }

    /// The designed joint-angle gain (N·m/rad, stiffness scale 1): a scale changed by `Δs` at an angle error `e`
    /// moves the torque by `−Δs L_q e` at once.
    pub fn designed_angle_gain_nm_per_rad(&self) -> Matrix6<f64> {
        self.l_designed.fixed_view::<JOINTS, JOINTS>(0, JOINTS).into_owned()
    }

    /// The position stiffness scale in force (1: as designed).
    pub fn stiffness_scale(&self) -> f64 {
        self.stiffness_scale
    }

    /// Back to free space: integrator zero, next reference is an entry.
    pub fn reset(&mut self) {
        self.integral_nm = Vector6::zeros();
        self.previous_nm = Vector6::zeros();
        self.in_contact = false;
    }

    /// Replaces the integral torque by `map · z` (e.g. `tau-haptics`' projector when a wall leaves the contact set
    /// while others stay, so that the integrator keeps only what the remaining walls constrain). Call it
    /// between cycles. A non-finite result resets the integral to zero and is reported.
    ///
    /// # Errors
    /// [`LawFault::NonFiniteInput`] with [`Signal::IntegralMap`] when `map · z` is not finite.
    pub fn remap_integral(&mut self, map: &Matrix6<f64>) -> Result<(), LawFault> {
        let mapped = map * self.integral_nm;
        if mapped.iter().all(|v| v.is_finite()) {
            self.integral_nm = mapped;
            Ok(())
        } else {
            self.integral_nm = Vector6::zeros();
            Err(LawFault::NonFiniteInput(Signal::IntegralMap))
        }
    }

    /// The integral torque `z = −l_i i` (N·m) the next contact cycle will add (telemetry; torques to the
    /// drives leave only through [`ControlLaw::update`]).
    pub fn integral_nm(&self) -> Vector6<f64> {
        self.integral_nm
    }

    /// Whether the last accepted cycle had a reference.
    pub fn in_contact(&self) -> bool {
        self.in_contact
    }

    /// The sampling period `h` (s).
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// The unscaled torque limits (N·m).
    pub fn torque_nm_max(&self) -> Vector6<f64> {
        self.torque_nm_max
    }
}

/// The first non-finite input, if any.
fn input_fault(
    measured: &JointState,
    reference: Option<&JointReference>,
    feedforward_nm: &Vector6<f64>,
    limit_scale: f64,
) -> Option<LawFault> {
    let finite = |v: &Vector6<f64>| v.iter().all(|x| x.is_finite());
    let signal = if !(finite(&measured.q_rad) && finite(&measured.qd_rad_per_s)) {
        Signal::Measured
    } else if reference.is_some_and(|r| !(finite(&r.q_rad) && finite(&r.qd_rad_per_s))) {
        Signal::Reference
    } else if !finite(feedforward_nm) {
        Signal::Feedforward
    } else if limit_scale.is_nan() {
        Signal::LimitScale
    } else {
        return None;
    };
    Some(LawFault::NonFiniteInput(signal))
}

/// THE torque clamp: every torque that leaves [`ControlLaw`] is built here. Cuts each joint to
/// `±limit_nm[j]`; `None` if any raw torque is not finite (the caller then commands zero).
/// The deviation scaled by the largest `s ∈ [0, 1]` that keeps `u_ff + s d` within the limits on every joint
/// whose feed-forward alone is within its limit (a joint whose feed-forward exceeds it is cut by the clamp as
/// before), and `s`.
fn direction_preserving(
    deviation_nm: &Vector6<f64>,
    feedforward_nm: &Vector6<f64>,
    limit_nm: &Vector6<f64>,
) -> (Vector6<f64>, f64) {
    let mut scale: f64 = 1.0;
    for j in 0..JOINTS {
        let (d, ff, limit) = (deviation_nm[j], feedforward_nm[j], limit_nm[j]);
        if ff.abs() > limit || d == 0.0 || !d.is_finite() {
            continue;
        }
        // The limit on the side the deviation pushes towards (d is neither zero nor NaN here).
        let room = limit.copysign(d) - ff;
        scale = scale.min((room / d).max(0.0));
    }
    (deviation_nm * scale, scale)
}

/// After a direction-preserving scaling the force is shortened as a whole: every joint that takes part is flagged
/// as saturated in the direction of its share, so the anti-windup stops each integral step that would push the
/// shortened force further (flagging only the joint that bounds the scale let the joints take turns at the bound,
/// cycle by cycle, and the others' small shares alternate: a period-2 torque of a few mN·m while pulling at the
/// limit).
fn mark_scaled_saturation(out: &mut Torques, deviation_nm: &Vector6<f64>) {
    for j in 0..JOINTS {
        if out.saturation[j] == Saturation::Within && deviation_nm[j] != 0.0 {
            // Not zero here: its sign is the side it pushes towards.
            out.saturation[j] = if deviation_nm[j].is_sign_positive() { Saturation::Upper } else { Saturation::Lower };
        }
    }
}

fn emit(raw_nm: &Vector6<f64>, feedforward_nm: &Vector6<f64>, limit_nm: &Vector6<f64>) -> Option<Torques> {
    let mut command_nm = Vector6::zeros();
    let mut saturation = [Saturation::Within; JOINTS];
    for j in 0..JOINTS {
        let (raw, limit) = (raw_nm[j], limit_nm[j]);
        if !raw.is_finite() {
            return None;
        }
        (command_nm[j], saturation[j]) = if raw > limit {
            (limit, Saturation::Upper)
        } else if raw < -limit {
            (-limit, Saturation::Lower)
        } else {
            (raw, Saturation::Within)
        };
    }
    Some(Torques { command_nm, interaction_nm: command_nm - feedforward_nm, saturation, fault: None })
}
