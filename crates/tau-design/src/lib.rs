//! The thesis's design chain (sections 3.3–3.4) as one function, replacing ADAMS/Linear and MATLAB:
//! the nonlinear model of `tau-dynamics` is linearized at the operating point (inputs: the six motor torques in
//! N·m; outputs y = [q̇, q]), changed to the state x̃ = y (Ã = C A C⁻¹, B̃ = C B), discretized by zero-order hold at
//! the control period, and a discrete LQR with integral action is designed on it (`tau-control`). The result
//! converts to the gain file the co-simulator and the daemon load.
//!
//! Not here: file I/O (the `tau` tool writes the files), the runtime control law.

use nalgebra::{DMatrix, SMatrix};
use tau_config::{Config, GainFile, GainSchedule, OperatingPoint, ScheduleNode, gains::GAIN_FILE_VERSION, model_hash};
use tau_control::{ControlError, DareOptions, Discrete, InputCost, LqiDesign};
use tau_dynamics::{Dynamics, DynamicsError, LinearModel, LinearizeOptions};
use tau_kinematics::Pose;

/// Why the design failed.
#[derive(Debug, thiserror::Error)]
pub enum DesignError {
    /// The model could not be built or linearized.
    #[error("model: {0}")]
    Model(#[from] DynamicsError),
    /// The parameters were rejected.
    #[error("dynamics parameters: {0}")]
    Params(#[from] tau_dynamics::ParamsError),
    /// Discretization or LQR design failed.
    #[error("controller design: {0}")]
    Control(#[from] ControlError),
}

/// LQR weights and period, overriding the configuration's (for sweeps).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Weights {
    /// Control period (s).
    pub period_s: f64,
    /// Weight per joint velocity.
    pub q_velocity: f64,
    /// Weight per joint angle.
    pub q_angle: f64,
    /// Weight per integral state.
    pub q_integral: f64,
    /// Weight per torque.
    pub r_torque: f64,
    /// Control periods of transport delay designed for (0 or 1).
    pub transport_delay_periods: u32,
    /// Weight per torque change per period (with delay; 0: weigh the torque by `r_torque` as R).
    pub r_torque_rate: f64,
    /// Observer process noise (rad/s², 1σ).
    pub observer_process_noise_rad_per_s2: f64,
    /// Observer measurement noise (rad, 1σ).
    pub observer_measurement_noise_rad: f64,
}

impl Weights {
    /// The configuration's weights.
    pub fn of(config: &Config) -> Weights {
        let c = &config.control;
        Weights {
            period_s: c.period_s,
            q_velocity: c.q_velocity,
            q_angle: c.q_angle,
            q_integral: c.q_integral,
            r_torque: c.r_torque,
            transport_delay_periods: c.transport_delay_periods,
            r_torque_rate: c.r_torque_rate,
            observer_process_noise_rad_per_s2: c.observer_process_noise_rad_per_s2,
            observer_measurement_noise_rad: c.observer_measurement_noise_rad,
        }
    }

    /// The same weights designed for `transport_delay_periods` periods of delay.
    pub fn with_delay(self, transport_delay_periods: u32) -> Weights {
        Weights { transport_delay_periods, ..self }
    }

    /// Q = blockdiag(q_velocity·I₆, q_angle·I₆, q_integral·I₆) over `[q̇, q, i]`; with a transport delay
    /// blockdiag(q_velocity·I₆, q_angle·I₆, 0₆, q_integral·I₆) over `[q̇, q, u_prev, i]`.
    pub fn q(&self) -> DMatrix<f64> {
        let delay = 6 * self.transport_delay_periods.min(1) as usize;
        let n = 18 + delay;
        DMatrix::from_fn(n, n, |i, j| {
            if i != j {
                0.0
            } else if i < 6 {
                self.q_velocity
            } else if i < 12 {
                self.q_angle
            } else if i < 12 + delay {
                if self.weighs_rate() { self.r_torque } else { 0.0 }
            } else {
                self.q_integral
            }
        })
    }

    /// R = r_torque·I₆, or r_torque_rate·I₆ on the torque's change when [`Weights::weighs_rate`].
    pub fn r(&self) -> DMatrix<f64> {
        DMatrix::identity(6, 6) * if self.weighs_rate() { self.r_torque_rate } else { self.r_torque }
    }

    /// Whether the design weighs the torque's change per period (delay and `r_torque_rate > 0`); then Q's
    /// `u_prev` block is `r_torque·I₆`.
    pub fn weighs_rate(&self) -> bool {
        self.transport_delay_periods > 0 && self.r_torque_rate > 0.0
    }
}

/// Everything the chain produced.
#[derive(Clone, Debug)]
pub struct Design {
    /// The continuous linear model (A, B, C, D and Ã, B̃).
    pub linear: LinearModel,
    /// Φ, Γ.
    pub discrete: Discrete,
    /// The LQR-with-integral-action design.
    pub lqi: LqiDesign,
    /// The joint-state observer.
    pub observer: ObserverDesign,
    /// Weights used.
    pub weights: Weights,
}

/// The joint-state observer: the gravity-compensated joint model (Ã with its position stiffness removed, because
/// the cycle compensates gravity at the measured pose) sampled by ZOH, and its steady-state Kalman gain for
/// process noise on the joint accelerations and measurement noise on the angles.
#[derive(Clone, Debug)]
pub struct ObserverDesign {
    /// Φ (18 × 18) over [q̇, q, d].
    pub phi: DMatrix<f64>,
    /// Γ (18 × 6).
    pub gamma: DMatrix<f64>,
    /// K (18 × 6).
    pub k: DMatrix<f64>,
}

/// Designs the observer for `linear` at `weights`' period and noise levels.
///
/// # Errors
/// [`DesignError::Control`] when the ZOH or the Kalman DARE fails.
pub fn design_observer(linear: &LinearModel, weights: &Weights) -> Result<ObserverDesign, DesignError> {
    let mut a = dyn_matrix(&linear.a_tilde);
    a.view_mut((0, 6), (6, 6)).fill(0.0);
    let plant = tau_control::zoh(&a, &dyn_matrix(&linear.b_tilde), weights.period_s)?;
    // The disturbance d acts as the torque does and is constant between samples: Φ_a = [[Φ, Γ], [0, I]].
    let mut phi = DMatrix::<f64>::identity(18, 18);
    phi.view_mut((0, 0), (12, 12)).copy_from(&plant.phi);
    phi.view_mut((0, 12), (12, 6)).copy_from(&plant.gamma);
    let mut gamma = DMatrix::<f64>::zeros(18, 6);
    gamma.view_mut((0, 0), (12, 6)).copy_from(&plant.gamma);
    let c = DMatrix::from_fn(6, 18, |i, j| if j == i + 6 { 1.0 } else { 0.0 });
    // Acceleration noise σ_a enters the velocities as σ_a h per period; the disturbance walks by the torque that
    // σ_a represents through the joint inertia (B̃'s velocity rows are M⁻¹).
    let h = weights.period_s;
    let sigma_v = weights.observer_process_noise_rad_per_s2 * h;
    let inertia = dyn_matrix(&linear.b_tilde).view((0, 0), (6, 6)).diagonal().map(|m_inv| 1.0 / m_inv.abs());
    let w = DMatrix::from_fn(18, 18, |i, j| {
        if i != j {
            0.0
        } else if i < 6 {
            (0.1 * sigma_v).powi(2)
        } else if i < 12 {
            0.0
        } else {
            (weights.observer_process_noise_rad_per_s2 * inertia[i - 12] * h.sqrt()).powi(2)
        }
    });
    let v = DMatrix::identity(6, 6) * weights.observer_measurement_noise_rad.powi(2);
    let k = tau_control::kalman_gain(&phi, &c, &w, &v, &DareOptions::default())?;
    Ok(ObserverDesign { phi, gamma, k })
}

/// Converts a fixed-size matrix to a dynamic one.
pub fn dyn_matrix<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_column_slice(R, C, m.as_slice())
}

/// Rows of a dynamic matrix, for JSON.
pub fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows()).map(|i| m.row(i).iter().copied().collect()).collect()
}

/// The nonlinear model of a configuration.
pub fn model(config: &Config) -> Result<Dynamics, DesignError> {
    Ok(Dynamics::new(config.kinematics.clone(), config.dynamics.clone())?)
}

/// Runs the chain at a platform pose with the given weights.
pub fn design_at(model: &Dynamics, platform: &Pose, weights: &Weights) -> Result<Design, DesignError> {
    let linear = tau_dynamics::linearize(model, platform, &LinearizeOptions::default())?;
    design_from_linear(linear, weights)
}

/// ZOH and LQR-I on an existing linear model (the sweep reuses one linearization for many weights and periods).
pub fn design_from_linear(linear: LinearModel, weights: &Weights) -> Result<Design, DesignError> {
    let discrete = tau_control::zoh(&dyn_matrix(&linear.a_tilde), &dyn_matrix(&linear.b_tilde), weights.period_s)?;
    // The controlled outputs are the joint angles: the second half of x̃ = [q̇, q].
    let c_q = DMatrix::from_fn(6, 12, |i, j| if j == i + 6 { 1.0 } else { 0.0 });
    let (phi, gamma, h) = (&discrete.phi, &discrete.gamma, weights.period_s);
    let lqi = if weights.transport_delay_periods == 0 {
        tau_control::design_lqi(phi, gamma, &c_q, h, &weights.q(), &weights.r())?
    } else {
        let cost = if weights.weighs_rate() { InputCost::TorqueRate } else { InputCost::Torque };
        tau_control::design_lqi_delayed(phi, gamma, &c_q, h, &weights.q(), &weights.r(), cost, &DareOptions::default())?
    };
    let observer = design_observer(&linear, weights)?;
    Ok(Design { linear, discrete, lqi, observer, weights: *weights })
}

/// The slowest decay a loaded gain set's closed loop may have (s): its spectral radius ρ at period h must satisfy
/// `ρ ≤ exp(−h / CLOSED_LOOP_DECAY_S_MAX)` ([`spectral_radius_max`]), i.e. every mode of the linearized loop
/// decays by a factor e within 1 s. A radius at 1 − 1e-9 is "stable" on paper but a disturbance then takes hours
/// to die out, and the linearization's error at the edge of the workspace is larger than such a margin. The
/// shipped design's slowest mode decays in 0.1 s (ρ = 0.99005 at 1 kHz).
pub const CLOSED_LOOP_DECAY_S_MAX: f64 = 1.0;

/// The largest spectral radius accepted for a loaded gain set at `period_s`: `1 − margin` with
/// `margin = 1 − exp(−period_s / CLOSED_LOOP_DECAY_S_MAX)` (≈ 1e-3 at 1 kHz: 0.9990005).
pub fn spectral_radius_max(period_s: f64) -> f64 {
    (-period_s / CLOSED_LOOP_DECAY_S_MAX).exp()
}

/// The spectral radius of the loop a gain file's `L`, `l_i`, `l_u` close on `linear` (the model's own
/// linearization at the operating point, not the file's `Phi`/`Gamma`, which the file could get wrong too),
/// sampled by ZOH at the file's period, with the file's transport delay: what the design reported as
/// `spectral_radius`, recomputed from the gains as loaded.
///
/// # Errors
/// [`DesignError::Control`]: the ZOH fails, a matrix has the wrong shape, or the eigenvalues do not converge.
pub fn gain_file_spectral_radius(linear: &LinearModel, file: &GainFile) -> Result<f64, DesignError> {
    let matrix = |rows: &[Vec<f64>]| {
        let cols = rows.first().map_or(0, Vec::len);
        DMatrix::from_fn(rows.len(), cols, |i, j| rows[i].get(j).copied().unwrap_or(f64::NAN))
    };
    gains_spectral_radius(
        linear,
        file.period_s,
        &matrix(&file.l),
        &matrix(&file.l_i),
        &matrix(&file.l_u),
        file.transport_delay_periods,
    )
}

/// The spectral radius of the loop `L` (6 × 12), `l_i`, `l_u` (6 × 6) close on `linear` sampled by ZOH at
/// `period_s` with `transport_delay_periods` of delay (what [`gain_file_spectral_radius`] computes for a file;
/// also for a schedule's node or its blend between nodes).
///
/// # Errors
/// As [`gain_file_spectral_radius`].
pub fn gains_spectral_radius(
    linear: &LinearModel,
    period_s: f64,
    l: &DMatrix<f64>,
    l_i: &DMatrix<f64>,
    l_u: &DMatrix<f64>,
    transport_delay_periods: u32,
) -> Result<f64, DesignError> {
    let discrete = tau_control::zoh(&dyn_matrix(&linear.a_tilde), &dyn_matrix(&linear.b_tilde), period_s)?;
    let c_q = DMatrix::from_fn(6, 12, |i, j| if j == i + 6 { 1.0 } else { 0.0 });
    Ok(tau_control::lqi_spectral_radius(
        &discrete.phi,
        &discrete.gamma,
        &c_q,
        period_s,
        l,
        l_i,
        l_u,
        transport_delay_periods > 0,
    )?)
}

/// Runs the chain at the configuration's operating point with its weights.
pub fn design(config: &Config) -> Result<Design, DesignError> {
    let model = model(config)?;
    let home = model.platform_pose(&config.kinematics.geometry().home);
    design_at(&model, &home, &Weights::of(config))
}

/// The grid of a gain schedule with `points` per axis: x, y, z positions across the configuration's workspace box
/// (`tau_config::schedule_axis`).
pub fn schedule_axes(config: &Config, points: usize) -> [Vec<f64>; 3] {
    let w = &config.kinematics.geometry().workspace;
    std::array::from_fn(|a| tau_config::schedule_axis(w.center_m[a], w.half_extent_m[a], points))
}

/// The TCP pose of schedule node `index` (x fastest): the grid position at the operating point's orientation.
pub fn schedule_node_pose(config: &Config, axes: &[Vec<f64>; 3], index: usize) -> Pose {
    let (nx, ny) = (axes[0].len(), axes[1].len());
    let at = [index % nx, (index / nx) % ny, index / (nx * ny)];
    let home = config.kinematics.geometry().home;
    Pose::new(nalgebra::Vector3::new(axes[0][at[0]], axes[1][at[1]], axes[2][at[2]]), home.orientation)
}

/// One design per node of a schedule grid of `points` per axis over the configuration's workspace box (none for
/// 0), x fastest, with `weights` (period included); the nodes are designed on `threads` threads.
///
/// # Errors
/// The first node whose linearization or design fails, with its index.
pub fn design_schedule(
    config: &Config,
    model: &Dynamics,
    weights: &Weights,
    points: usize,
    threads: usize,
) -> Result<Vec<Design>, (usize, DesignError)> {
    if points == 0 {
        return Ok(Vec::new());
    }
    let axes = schedule_axes(config, points);
    let nodes: Vec<usize> = (0..points * points * points).collect();
    parallel_map(&nodes, threads, |&i| {
        let pose = schedule_node_pose(config, &axes, i);
        design_at(model, &model.platform_pose(&pose), weights).map_err(|e| (i, e))
    })
    .into_iter()
    .collect()
}

/// `f` over `items` on up to `threads` scoped threads (contiguous chunks), the results in the items' order; a
/// panic in `f` is resumed on the caller. For the schedule's designs and checks (each a few milliseconds).
pub fn parallel_map<T: Sync, R: Send>(items: &[T], threads: usize, f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    if items.is_empty() {
        return Vec::new();
    }
    let chunk = items.len().div_ceil(threads.clamp(1, items.len()));
    let f = &f;
    std::thread::scope(|scope| {
        let parts: Vec<_> =
            items.chunks(chunk).map(|part| scope.spawn(move || part.iter().map(f).collect::<Vec<R>>())).collect();
        parts.into_iter().flat_map(|h| h.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))).collect()
    })
}

impl Design {
    /// The gain file of this design for `config` with the schedule `nodes` (from [`design_schedule`] at the
    /// configuration's `schedule_points_per_axis`; empty for 0).
    ///
    /// # Errors
    /// The node count is not the configuration's grid's: the file would carry the scheduled hash without its
    /// schedule (or the other way round).
    pub fn scheduled_gain_file(&self, config: &Config, nodes: &[Design]) -> Result<GainFile, String> {
        let mut file = self.gain_file(config);
        let points = config.control.schedule_points_per_axis as usize;
        if nodes.len() != points * points * points {
            return Err(format!(
                "{} schedule designs for control.schedule_points_per_axis = {points} ({} expected)",
                nodes.len(),
                points * points * points
            ));
        }
        if points > 0 {
            let axes = schedule_axes(config, points);
            let [x_m, y_m, z_m] = axes.clone();
            file.schedule = Some(GainSchedule {
                x_m,
                y_m,
                z_m,
                nodes: nodes
                    .iter()
                    .enumerate()
                    .map(|(i, d)| ScheduleNode {
                        operating_point: d.operating_point(&schedule_node_pose(config, &axes, i)),
                        l: rows(&d.lqi.l),
                        l_i: rows(&d.lqi.l_i),
                        l_u: rows(&d.lqi.l_u),
                        observer_phi: rows(&d.observer.phi),
                        observer_gamma: rows(&d.observer.gamma),
                        observer_k: rows(&d.observer.k),
                        spectral_radius: d.lqi.spectral_radius,
                    })
                    .collect(),
            });
        }
        Ok(file)
    }

    /// Where this design was made: the TCP pose `tcp` and the linearization's joint angles.
    fn operating_point(&self, tcp: &Pose) -> OperatingPoint {
        let rpy = tcp.rpy_rad();
        let q = self.linear.joints_rad;
        OperatingPoint {
            tcp_position_m: [tcp.position_m.x, tcp.position_m.y, tcp.position_m.z],
            rpy_rad: [rpy.x, rpy.y, rpy.z],
            joints_rad: std::array::from_fn(|i| q[i]),
        }
    }

    /// The gain file of this design for `config` (one operating point, no schedule).
    pub fn gain_file(&self, config: &Config) -> GainFile {
        let tcp = config.kinematics.geometry().home;
        GainFile {
            version: GAIN_FILE_VERSION,
            model_hash: model_hash(config),
            l: rows(&self.lqi.l),
            l_i: rows(&self.lqi.l_i),
            l_u: rows(&self.lqi.l_u),
            transport_delay_periods: self.weights.transport_delay_periods,
            observer_phi: rows(&self.observer.phi),
            observer_gamma: rows(&self.observer.gamma),
            observer_k: rows(&self.observer.k),
            u_eq_nm: std::array::from_fn(|i| self.linear.equilibrium_torques_nm[i]),
            period_s: self.weights.period_s,
            q: rows(&self.weights.q()),
            r: rows(&self.weights.r()),
            phi: rows(&self.discrete.phi),
            gamma: rows(&self.discrete.gamma),
            p: rows(&self.lqi.p_riccati),
            spectral_radius: self.lqi.spectral_radius,
            closed_loop_eigenvalues: self.lqi.closed_loop_eigenvalues.iter().map(|z| [z.re, z.im]).collect(),
            riccati_residual_rel: self.lqi.residual_rel,
            operating_point: self.operating_point(&tcp),
            schedule: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Weights;

    /// Distinct values, so that a weight in the wrong place shows.
    fn weights(transport_delay_periods: u32, r_torque_rate: f64) -> Weights {
        Weights {
            period_s: 1e-3,
            q_velocity: 2.0,
            q_angle: 3.0,
            q_integral: 5.0,
            r_torque: 7.0,
            transport_delay_periods,
            r_torque_rate,
            observer_process_noise_rad_per_s2: 11.0,
            observer_measurement_noise_rad: 13.0,
        }
    }

    #[test]
    fn the_torque_change_is_weighed_only_with_a_delay_and_a_positive_rate_weight() {
        assert!(weights(1, 17.0).weighs_rate());
        assert!(weights(1, 1e-300).weighs_rate(), "any positive rate weight");
        assert!(!weights(0, 17.0).weighs_rate(), "no delay: no previous torque in the state");
        assert!(!weights(1, 0.0).weighs_rate(), "a rate weight of 0 means: weigh the torque itself");
        assert!(!weights(0, 0.0).weighs_rate());
        assert_eq!(weights(0, 17.0).with_delay(1), weights(1, 17.0));
        assert_eq!(weights(1, 17.0).with_delay(0), weights(0, 17.0));
    }

    /// Q's diagonal block by block and R, without a delay, with one (the previous torque's block 0), and with
    /// the torque's change weighed (that block `r_torque`, R `r_torque_rate`).
    #[test]
    fn q_and_r_put_each_weight_on_its_block() {
        let diagonal = |w: &Weights| -> Vec<f64> {
            let q = w.q();
            assert_eq!(q.nrows(), q.ncols());
            assert_eq!(q.sum() - q.diagonal().sum(), 0.0, "Q is diagonal");
            q.diagonal().iter().copied().collect()
        };
        let blocks = |values: &[f64]| -> Vec<f64> { values.iter().flat_map(|v| [*v; 6]).collect() };
        assert_eq!(diagonal(&weights(0, 17.0)), blocks(&[2.0, 3.0, 5.0]));
        assert_eq!(diagonal(&weights(1, 0.0)), blocks(&[2.0, 3.0, 0.0, 5.0]));
        assert_eq!(diagonal(&weights(1, 17.0)), blocks(&[2.0, 3.0, 7.0, 5.0]));
        assert_eq!(diagonal(&weights(2, 17.0)).len(), 24, "one period of delay in the state at most");
        for (w, r) in [(weights(0, 17.0), 7.0), (weights(1, 0.0), 7.0), (weights(1, 17.0), 17.0)] {
            assert_eq!(w.r(), nalgebra::DMatrix::identity(6, 6) * r, "{w:?}");
        }
    }

    #[test]
    fn parallel_map_keeps_the_order_for_any_thread_count() {
        let items: Vec<u32> = (0..27).collect();
        let squares: Vec<u32> = items.iter().map(|i| i * i).collect();
        for threads in [0, 1, 2, 4, 27, 100] {
            assert_eq!(super::parallel_map(&items, threads, |i| i * i), squares, "{threads} threads");
        }
        assert!(super::parallel_map(&[] as &[u32], 2, |i| *i).is_empty());
    }
}
