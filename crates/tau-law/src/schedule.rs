//! Gain scheduling over the workspace: designs (law and observer) at the nodes of a grid of TCP positions,
//! blended trilinearly at the measured position once per cycle.
//!
//! The blend is continuous in the position (on a cell's face the two cells agree), so the gains change by as
//! little as the tool moves; with the integral kept as the torque it adds (`z`, see [`ControlLaw`]) a change of
//! `l_i` changes only how fast `z` moves, never `z` itself, and the previous-command term keeps its value: the
//! transfer is bumpless by construction. Outside the grid the position is clamped to it (the nearest face's
//! gains). Allocation-free and bounded: a lookup is at most [`crate::SCHEDULE_AXIS_MAX`] comparisons per axis and
//! the blend eight fixed-size multiply-adds per matrix.
//!
//! Not here: designing the nodes (`tau-design`), files (`tau-config`), choosing the position (the cycle).

use nalgebra::{Matrix6, SMatrix, Vector3};

use crate::{ControlLaw, Gains, GainsError, JOINTS, OBSERVER_STATES, Observer, ObserverGains, STATES};

/// The most grid positions per axis a [`Schedule`] takes.
pub const SCHEDULE_AXIS_MAX: usize = 16;

/// The runtime matrices of one design.
#[derive(Clone, Debug, PartialEq)]
pub struct NodeGains {
    /// `L` (6 × 12).
    pub l: SMatrix<f64, JOINTS, STATES>,
    /// `l_i` (6 × 6).
    pub l_i: Matrix6<f64>,
    /// `l_u` (6 × 6).
    pub l_u: Matrix6<f64>,
    /// Observer `Φ` (18 × 18).
    pub observer_phi: SMatrix<f64, OBSERVER_STATES, OBSERVER_STATES>,
    /// Observer `Γ` (18 × 6).
    pub observer_gamma: SMatrix<f64, OBSERVER_STATES, JOINTS>,
    /// Observer `K` (18 × 6).
    pub observer_k: SMatrix<f64, OBSERVER_STATES, JOINTS>,
}

impl NodeGains {
    /// The matrices of validated law and observer gains.
    pub fn of(law: &Gains, observer: &ObserverGains) -> NodeGains {
        NodeGains {
            l: SMatrix::from_fn(|r, c| law.l[r][c]),
            l_i: Matrix6::from_fn(|r, c| law.l_i[r][c]),
            l_u: Matrix6::from_fn(|r, c| law.l_u[r][c]),
            observer_phi: SMatrix::from_fn(|r, c| observer.phi[r][c]),
            observer_gamma: SMatrix::from_fn(|r, c| observer.gamma[r][c]),
            observer_k: SMatrix::from_fn(|r, c| observer.k[r][c]),
        }
    }

    fn zeros() -> NodeGains {
        NodeGains {
            l: SMatrix::zeros(),
            l_i: Matrix6::zeros(),
            l_u: Matrix6::zeros(),
            observer_phi: SMatrix::zeros(),
            observer_gamma: SMatrix::zeros(),
            observer_k: SMatrix::zeros(),
        }
    }

    fn add_scaled(&mut self, other: &NodeGains, weight: f64) {
        self.l += other.l * weight;
        self.l_i += other.l_i * weight;
        self.l_u += other.l_u * weight;
        self.observer_phi += other.observer_phi * weight;
        self.observer_gamma += other.observer_gamma * weight;
        self.observer_k += other.observer_k * weight;
    }
}

/// Why a [`Schedule`] was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ScheduleError {
    /// An axis has fewer than 2 or more than [`SCHEDULE_AXIS_MAX`] positions, or they do not increase.
    #[error(
        "schedule axis {axis} must have 2..={SCHEDULE_AXIS_MAX} finite, strictly increasing positions, got {values:?}"
    )]
    Axis {
        /// 0, 1, 2 for x, y, z.
        axis: usize,
        /// The positions given (m).
        values: Vec<f64>,
    },
    /// The number of nodes is not the grid's.
    #[error("the schedule has {got} designs, its grid needs {expected}")]
    NodeCount {
        /// Designs given.
        got: usize,
        /// The product of the axes' lengths.
        expected: usize,
    },
    /// A node's gains were refused.
    #[error("schedule node {node}: {source}")]
    Node {
        /// Index of the node.
        node: usize,
        /// Why.
        source: GainsError,
    },
    /// A node was designed for another period, delay or torque limits than the first.
    #[error("schedule node {node} differs from node 0 in {what}: every node must share them")]
    Mismatch {
        /// Index of the node.
        node: usize,
        /// `period`, `delay` or `torque limits`.
        what: &'static str,
    },
}

/// Designs at a grid of TCP positions and the trilinear blend between them.
#[derive(Clone, Debug, PartialEq)]
pub struct Schedule {
    axes_m: [Vec<f64>; 3],
    nodes: Vec<NodeGains>,
}

/// Where a position falls in a [`Schedule`]'s grid: the cell's eight corner nodes and their weights (sum 1). Corner
/// `c` lies on the cell's upper side along axis `k` when bit `k` of `c` is set (x = bit 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Blend {
    /// Node indices of the cell's corners.
    pub nodes: [usize; 8],
    /// Trilinear weights, each in `[0, 1]`.
    pub weights: [f64; 8],
}

impl Schedule {
    /// A schedule over the grid `axes_m` (x, y, z positions, m) with the designs `nodes`, node `(i, j, k)` at
    /// `nodes[i + nx (j + ny k)]`: the law's gains and the observer's of each, validated, sharing period, delay
    /// and torque limits.
    ///
    /// # Errors
    /// [`ScheduleError`] naming the axis or node.
    pub fn new(axes_m: [Vec<f64>; 3], nodes: &[(Gains, ObserverGains)]) -> Result<Schedule, ScheduleError> {
        for (axis, values) in axes_m.iter().enumerate() {
            let increasing = values.windows(2).all(|w| w[0] < w[1]);
            if !(2..=SCHEDULE_AXIS_MAX).contains(&values.len()) || !increasing || !values.iter().all(|v| v.is_finite())
            {
                return Err(ScheduleError::Axis { axis, values: values.clone() });
            }
        }
        let expected = axes_m.iter().map(Vec::len).product();
        if nodes.len() != expected {
            return Err(ScheduleError::NodeCount { got: nodes.len(), expected });
        }
        let (first_law, first_observer) = &nodes[0];
        for (node, (law, observer)) in nodes.iter().enumerate() {
            law.validate().map_err(|source| ScheduleError::Node { node, source })?;
            observer.validate().map_err(|source| ScheduleError::Node { node, source })?;
            let what = if law.period_s != first_law.period_s {
                Some("period")
            } else if observer.delay_periods != first_observer.delay_periods {
                Some("delay")
            } else if law.torque_nm_max != first_law.torque_nm_max {
                Some("torque limits")
            } else {
                None
            };
            if let Some(what) = what {
                return Err(ScheduleError::Mismatch { node, what });
            }
        }
        Ok(Schedule { axes_m, nodes: nodes.iter().map(|(l, o)| NodeGains::of(l, o)).collect() })
    }

    /// The grid's positions along x, y, z (m).
    pub fn axes_m(&self) -> &[Vec<f64>; 3] {
        &self.axes_m
    }

    /// The designs, x fastest.
    pub fn nodes(&self) -> &[NodeGains] {
        &self.nodes
    }

    /// The cell of `position_m` (clamped into the grid) and the trilinear weights of its corners; `None` for a
    /// non-finite position.
    pub fn locate(&self, position_m: &Vector3<f64>) -> Option<Blend> {
        if !position_m.iter().all(|v| v.is_finite()) {
            return None;
        }
        let mut cell = [0_usize; 3];
        let mut t = [0.0_f64; 3];
        for axis in 0..3 {
            let values = &self.axes_m[axis];
            let n = values.len();
            let p = position_m[axis].max(values[0]).min(values[n - 1]);
            // The last cell whose lower edge is at or below p: at most SCHEDULE_AXIS_MAX − 1 turns.
            let mut i = 0;
            while i + 2 < n && values[i + 1] <= p {
                i += 1;
            }
            cell[axis] = i;
            t[axis] = ((p - values[i]) / (values[i + 1] - values[i])).clamp(0.0, 1.0);
        }
        let (nx, ny) = (self.axes_m[0].len(), self.axes_m[1].len());
        let mut blend = Blend { nodes: [0; 8], weights: [0.0; 8] };
        for corner in 0..8 {
            // Bit k of the corner's index: the upper side along axis k (corner 0 the lowest, 7 the highest).
            let (dx, dy, dz) = (corner & 1, (corner >> 1) & 1, corner >> 2);
            blend.nodes[corner] = (cell[0] + dx) + nx * ((cell[1] + dy) + ny * (cell[2] + dz));
            let w = |d: usize, t: f64| if d == 1 { t } else { 1.0 - t };
            blend.weights[corner] = w(dx, t[0]) * w(dy, t[1]) * w(dz, t[2]);
        }
        Some(blend)
    }

    /// The blended matrices at `position_m` (clamped into the grid); `None` for a non-finite position.
    pub fn blend(&self, position_m: &Vector3<f64>) -> Option<NodeGains> {
        let blend = self.locate(position_m)?;
        let mut out = NodeGains::zeros();
        for (node, weight) in blend.nodes.iter().zip(blend.weights) {
            if weight != 0.0 {
                out.add_scaled(&self.nodes[*node], weight);
            }
        }
        Some(out)
    }

    /// Gives `law` (at its stiffness scale) and `observer` the blend at `position_m`; a non-finite position
    /// changes nothing (the cycle's fault path handles it). No allocation.
    pub fn apply(&self, position_m: &Vector3<f64>, law: &mut ControlLaw, observer: Option<&mut Observer>) {
        let Some(blended) = self.blend(position_m) else {
            return;
        };
        law.set_matrices(&blended.l, &blended.l_i, &blended.l_u);
        if let Some(observer) = observer {
            observer.set_matrices(&blended.observer_phi, &blended.observer_gamma, &blended.observer_k);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(scale: f64) -> (Gains, ObserverGains) {
        let mut law = Gains {
            l: [[0.0; STATES]; JOINTS],
            l_i: [[0.0; JOINTS]; JOINTS],
            l_u: [[0.0; JOINTS]; JOINTS],
            period_s: 1e-3,
            torque_nm_max: [1.5; JOINTS],
        };
        let mut observer = ObserverGains {
            phi: [[0.0; OBSERVER_STATES]; OBSERVER_STATES],
            gamma: [[0.0; JOINTS]; OBSERVER_STATES],
            k: [[0.0; JOINTS]; OBSERVER_STATES],
            delay_periods: 1,
        };
        for j in 0..JOINTS {
            (law.l[j][j + JOINTS], law.l_i[j][j], law.l_u[j][j]) = (100.0 * scale, -1e4 * scale, 0.1 * scale);
        }
        for i in 0..OBSERVER_STATES {
            observer.phi[i][i] = scale;
            observer.gamma[i][i % JOINTS] = 2.0 * scale;
            observer.k[i][i % JOINTS] = 3.0 * scale;
        }
        (law, observer)
    }

    /// A 3 × 2 × 2 grid whose node value is 1 + x + 10 y + 100 z in grid units: trilinear blends reproduce it.
    fn schedule() -> Schedule {
        let axes = [vec![-0.02, 0.0, 0.02], vec![0.1, 0.2], vec![-0.3, -0.1]];
        let mut nodes = Vec::new();
        for k in 0..2 {
            for j in 0..2 {
                for i in 0..3 {
                    nodes.push(node(1.0 + i as f64 + 10.0 * j as f64 + 100.0 * k as f64));
                }
            }
        }
        Schedule::new(axes, &nodes).expect("valid")
    }

    fn value(s: &Schedule, p: Vector3<f64>) -> f64 {
        s.blend(&p).expect("finite").l[(0, JOINTS)] / 100.0
    }

    #[test]
    fn at_a_node_the_blend_is_that_nodes_design_exactly() {
        let s = schedule();
        let b = s.blend(&Vector3::new(0.0, 0.2, -0.3)).expect("finite");
        assert_eq!(b, s.nodes()[1 + 3]);
    }

    #[test]
    fn between_nodes_the_blend_is_trilinear_and_weights_sum_to_one() {
        let s = schedule();
        // x 0.01 → grid 1.5, y 0.125 → 0.25, z −0.25 → 0.25.
        let v = value(&s, Vector3::new(0.01, 0.125, -0.25));
        assert!((v - (1.0 + 1.5 + 2.5 + 25.0)).abs() < 1e-9, "{v}");
        // Every matrix is blended with the same weights.
        let b = s.blend(&Vector3::new(0.01, 0.125, -0.25)).expect("finite");
        let expected = NodeGains::of(&node(v).0, &node(v).1);
        for (got, want, what) in [
            (b.l.as_slice(), expected.l.as_slice(), "L"),
            (b.l_i.as_slice(), expected.l_i.as_slice(), "l_i"),
            (b.l_u.as_slice(), expected.l_u.as_slice(), "l_u"),
            (b.observer_phi.as_slice(), expected.observer_phi.as_slice(), "Φ"),
            (b.observer_gamma.as_slice(), expected.observer_gamma.as_slice(), "Γ"),
            (b.observer_k.as_slice(), expected.observer_k.as_slice(), "K"),
        ] {
            let error = got.iter().zip(want).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(error < 1e-9 * want.iter().fold(1.0, |m: f64, x| m.max(x.abs())), "{what}: off by {error}");
        }
        let blend = s.locate(&Vector3::new(0.013, 0.17, -0.11)).expect("finite");
        assert!((blend.weights.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        // The upper x cell (i = 1), the only y and z cells: corner bits select the upper side per axis.
        assert_eq!(blend.nodes, [1, 2, 4, 5, 7, 8, 10, 11]);
        let (tx, ty, tz) = (0.65, 0.7, 0.95);
        assert!((blend.weights[0] - (1.0 - tx) * (1.0 - ty) * (1.0 - tz)).abs() < 1e-12);
        assert!((blend.weights[6] - (1.0 - tx) * ty * tz).abs() < 1e-12, "{:?}", blend.weights);
        assert!(blend.weights.iter().all(|w| (0.0..=1.0).contains(w)));
    }

    #[test]
    fn the_blend_is_continuous_across_a_cell_face() {
        let s = schedule();
        let below = value(&s, Vector3::new(-1e-12, 0.15, -0.2));
        let above = value(&s, Vector3::new(1e-12, 0.15, -0.2));
        assert!((below - above).abs() < 1e-9, "{below} vs {above}");
    }

    #[test]
    fn outside_the_grid_the_nearest_face_holds_and_nan_changes_nothing() {
        let s = schedule();
        assert_eq!(value(&s, Vector3::new(5.0, 0.15, -0.2)), value(&s, Vector3::new(0.02, 0.15, -0.2)));
        assert_eq!(value(&s, Vector3::new(-5.0, -9.0, 9.0)), 1.0 + 0.0 + 0.0 + 100.0);
        assert!(s.locate(&Vector3::new(f64::NAN, 0.0, 0.0)).is_none());
        let (law_gains, observer_gains) = node(1.0);
        let mut law = ControlLaw::new(&law_gains).expect("valid");
        let before = law.angle_gain_nm_per_rad();
        s.apply(&Vector3::new(0.0, f64::INFINITY, 0.0), &mut law, None);
        assert_eq!(law.angle_gain_nm_per_rad(), before);
        let mut observer = Observer::new(&observer_gains).expect("valid");
        s.apply(&Vector3::new(0.02, 0.2, -0.1), &mut law, Some(&mut observer));
        assert_eq!(law.angle_gain_nm_per_rad()[(0, 0)], 100.0 * (1.0 + 2.0 + 10.0 + 100.0));
    }

    /// New matrices change neither the integral torque nor the previous command (bumpless): with the error at
    /// zero the torque moves only by the change of `l_u` times the previous command; a non-finite matrix is not
    /// taken.
    #[test]
    fn new_matrices_keep_the_integral_and_refuse_non_finite_entries() {
        let (gains, _) = node(1.0);
        let mut law = ControlLaw::new(&gains).expect("valid");
        let measured =
            crate::JointState { q_rad: nalgebra::Vector6::zeros(), qd_rad_per_s: nalgebra::Vector6::zeros() };
        let off =
            crate::JointReference { q_rad: nalgebra::Vector6::repeat(1e-4), qd_rad_per_s: nalgebra::Vector6::zeros() };
        for _ in 0..20 {
            law.update(&measured, Some(&off), &nalgebra::Vector6::zeros(), 1.0);
        }
        let z = law.integral_nm();
        assert!(z.amax() > 0.0, "an integral built up");
        let other = NodeGains::of(&node(2.0).0, &node(2.0).1);
        law.set_matrices(&other.l, &other.l_i, &other.l_u);
        assert_eq!(law.integral_nm(), z, "the integral torque is kept");
        assert_eq!(law.designed_angle_gain_nm_per_rad()[(0, 0)], 200.0);
        let mut bad = other.l;
        bad[(3, 4)] = f64::INFINITY;
        law.set_matrices(&(bad * 2.0), &(other.l_i * 2.0), &(other.l_u * 2.0));
        assert_eq!(law.designed_angle_gain_nm_per_rad()[(0, 0)], 200.0, "a non-finite L is not taken, nor the rest");
    }

    #[test]
    fn applying_keeps_the_stiffness_scale() {
        let s = schedule();
        let (law_gains, _) = node(1.0);
        let mut law = ControlLaw::new(&law_gains).expect("valid");
        law.set_stiffness_scale(0.5).expect("in range");
        s.apply(&Vector3::new(0.02, 0.2, -0.1), &mut law, None);
        assert_eq!(law.angle_gain_nm_per_rad()[(0, 0)], 0.5 * 100.0 * 113.0);
        assert_eq!(law.designed_angle_gain_nm_per_rad()[(0, 0)], 100.0 * 113.0);
    }

    #[test]
    fn bad_grids_and_nodes_are_refused_by_name() {
        let axes = || [vec![0.0, 1.0], vec![0.0, 1.0], vec![0.0, 1.0]];
        let eight: Vec<_> = (0..8).map(|_| node(1.0)).collect();
        assert!(Schedule::new(axes(), &eight).is_ok());
        let mut flat = axes();
        flat[1] = vec![0.0, 0.0];
        assert!(matches!(Schedule::new(flat, &eight), Err(ScheduleError::Axis { axis: 1, .. })));
        assert!(matches!(Schedule::new(axes(), &eight[..7]), Err(ScheduleError::NodeCount { got: 7, expected: 8 })));
        let mut other = eight.clone();
        other[5].0.period_s = 5e-4;
        assert!(matches!(Schedule::new(axes(), &other), Err(ScheduleError::Mismatch { node: 5, what: "period" })));
        let mut broken = eight;
        broken[3].0.l_i[2][2] = f64::NAN;
        assert!(matches!(Schedule::new(axes(), &broken), Err(ScheduleError::Node { node: 3, .. })));
    }
}
