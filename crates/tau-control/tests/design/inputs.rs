//! Bad inputs: every one is an error value whose message says what is wrong.
//!
//! Not here: numerical failures of well-formed problems (see `dare`).

use nalgebra::DMatrix;
use tau_control::{
    ControlError, DareOptions, check_stabilizable, dare_residual_rel, design_lqi, dlqr, solve_dare,
    to_output_coordinates, zoh,
};

use crate::support::{check_err, diag, mat};

fn eye(n: usize) -> DMatrix<f64> {
    DMatrix::identity(n, n)
}

#[test]
fn zoh_rejects_bad_periods_and_shapes() {
    let a = eye(2);
    let b = mat(2, 1, &[0.0, 1.0]);
    for period_s in [0.0, -1e-3, f64::NAN, f64::INFINITY, -0.0] {
        check_err(
            zoh(&a, &b, period_s),
            |e| matches!(e, ControlError::InvalidPeriod { .. }),
            &["sampling period must be a positive, finite number of seconds"],
        );
    }
    check_err(
        zoh(&DMatrix::zeros(2, 3), &b, 1e-3),
        |e| matches!(e, ControlError::NotSquare { matrix: "A", rows: 2, cols: 3 }),
        &["matrix A is 2×3 but must be square"],
    );
    check_err(
        zoh(&a, &mat(3, 1, &[0.0, 1.0, 2.0]), 1e-3),
        |e| matches!(e, ControlError::ShapeMismatch { matrix: "B", found_rows: 3, expected_rows: 2, .. }),
        &["matrix B is 3×1 but must be 2×1 (one row per state of A)"],
    );
    check_err(
        zoh(&DMatrix::zeros(0, 0), &DMatrix::zeros(0, 1), 1e-3),
        |e| matches!(e, ControlError::Empty { matrix: "A", .. }),
        &["matrix A is empty"],
    );
    check_err(
        zoh(&a, &DMatrix::zeros(2, 0), 1e-3),
        |e| matches!(e, ControlError::Empty { matrix: "B", .. }),
        &["matrix B is empty"],
    );
    check_err(
        zoh(&mat(2, 2, &[1.0, 0.0, f64::NAN, 1.0]), &b, 1e-3),
        |e| matches!(e, ControlError::NonFinite { matrix: "A", row: 1, col: 0 }),
        &["NaN or infinite entry at row 1, column 0"],
    );
    check_err(
        zoh(&mat(1, 1, &[1e6]), &mat(1, 1, &[1.0]), 1.0),
        |e| matches!(e, ControlError::NumericalBreakdown { .. }),
        &["overflowed"],
    );
}

#[test]
fn output_coordinates_reject_bad_shapes() {
    let a = eye(3);
    let b = DMatrix::zeros(3, 2);
    check_err(
        to_output_coordinates(&a, &b, &DMatrix::identity(2, 3)),
        |e| matches!(e, ControlError::ShapeMismatch { matrix: "C", .. }),
        &["matrix C is 2×3 but must be 3×3", "change of basis"],
    );
    check_err(
        to_output_coordinates(&a, &DMatrix::zeros(2, 2), &eye(3)),
        |e| matches!(e, ControlError::ShapeMismatch { matrix: "B", .. }),
        &["matrix B is 2×2 but must be 3×2"],
    );
}

#[test]
fn dare_rejects_bad_weights() {
    let a = mat(2, 2, &[1.0, 1e-3, 0.0, 1.0]);
    let b = mat(2, 1, &[0.0, 1e-3]);
    let q = eye(2);
    let opts = DareOptions::default();

    // R not positive definite: indefinite, zero, negative.
    for (r, min) in [(diag(&[1.0, -1.0]), -1.0), (DMatrix::zeros(2, 2), 0.0)] {
        let b2 = mat(2, 2, &[0.0, 1.0, 1e-3, 0.0]);
        check_err(
            solve_dare(&a, &b2, &q, &r, &opts),
            |e| matches!(e, ControlError::NotPositiveDefinite { matrix: "R", min_eigenvalue } if *min_eigenvalue == min),
            &["matrix R must be positive definite", "every input must carry a strictly positive cost"],
        );
    }
    check_err(
        dlqr(&a, &b, &q, &mat(1, 1, &[-2.0])),
        |e| matches!(e, ControlError::NotPositiveDefinite { matrix: "R", .. }),
        &["matrix R must be positive definite but its smallest eigenvalue is -2.0"],
    );
    check_err(
        dlqr(&a, &b, &q, &mat(1, 1, &[f64::NAN])),
        |e| matches!(e, ControlError::NonFinite { matrix: "R", .. }),
        &["matrix R has a NaN"],
    );
    // R positive definite but numerically singular.
    let b2 = mat(2, 2, &[0.0, 1.0, 1e-3, 0.0]);
    check_err(
        dlqr(&a, &b2, &q, &diag(&[1.0, 1e-14])),
        |e| matches!(e, ControlError::IllConditioned { matrix: "R", .. }),
        &["matrix R is ill-conditioned"],
    );
    // Q indefinite or asymmetric.
    check_err(
        dlqr(&a, &b, &diag(&[1.0, -0.5]), &eye(1)),
        |e| matches!(e, ControlError::NotPositiveSemidefinite { matrix: "Q", .. }),
        &["matrix Q must be positive semidefinite but has eigenvalue -5.000000e-1"],
    );
    check_err(
        dlqr(&a, &b, &mat(2, 2, &[1.0, 0.1, 0.0, 1.0]), &eye(1)),
        |e| matches!(e, ControlError::NotSymmetric { matrix: "Q", .. }),
        &["matrix Q is not symmetric", "must equal their transpose"],
    );
    // Wrong shapes.
    check_err(
        dlqr(&a, &b, &eye(3), &eye(1)),
        |e| matches!(e, ControlError::ShapeMismatch { matrix: "Q", .. }),
        &["matrix Q is 3×3 but must be 2×2"],
    );
    check_err(
        dlqr(&a, &b, &q, &eye(2)),
        |e| matches!(e, ControlError::ShapeMismatch { matrix: "R", .. }),
        &["matrix R is 2×2 but must be 1×1 (one row and column per input"],
    );
    check_err(
        dare_residual_rel(&a, &b, &q, &eye(1), &eye(3)),
        |e| matches!(e, ControlError::ShapeMismatch { matrix: "P", .. }),
        &["matrix P is 3×3 but must be 2×2"],
    );
}

#[test]
fn dare_rejects_bad_options() {
    let a = eye(1);
    let b = eye(1);
    let cases: [(DareOptions, &str); 5] = [
        (DareOptions { max_iterations: 0, ..DareOptions::default() }, "max_iterations"),
        (DareOptions { tolerance: 0.0, ..DareOptions::default() }, "tolerance"),
        (DareOptions { tolerance: f64::NAN, ..DareOptions::default() }, "tolerance"),
        (DareOptions { residual_rel_max: -1.0, ..DareOptions::default() }, "residual_rel_max"),
        (DareOptions { unit_circle_margin: 1.0, ..DareOptions::default() }, "unit_circle_margin"),
    ];
    for (opts, name) in cases {
        check_err(
            solve_dare(&a, &b, &eye(1), &eye(1), &opts),
            |e| matches!(e, ControlError::InvalidOption { option, .. } if *option == name),
            &[&format!("option {name} = "), "is invalid"],
        );
    }
    check_err(
        check_stabilizable(&a, &b, -0.1),
        |e| matches!(e, ControlError::InvalidOption { option: "margin", .. }),
        &["0 ≤ margin < 1"],
    );
}

#[test]
fn design_lqi_rejects_bad_periods_and_shapes() {
    let phi = mat(2, 2, &[1.0, 0.0, 1e-3, 1.0]);
    let gamma = mat(2, 1, &[1e-3, 5e-7]);
    let c_q = mat(1, 2, &[0.0, 1.0]);
    let q = eye(3);
    let r = eye(1);
    for period_s in [0.0, -1e-3, f64::NAN] {
        check_err(
            design_lqi(&phi, &gamma, &c_q, period_s, &q, &r),
            |e| matches!(e, ControlError::InvalidPeriod { .. }),
            &["sampling period"],
        );
    }
    check_err(
        design_lqi(&phi, &gamma, &mat(1, 3, &[0.0, 1.0, 0.0]), 1e-3, &q, &r),
        |e| matches!(e, ControlError::ShapeMismatch { matrix: "C_q", .. }),
        &["matrix C_q is 1×3 but must be 1×2 (one column per state of Φ)"],
    );
    check_err(
        design_lqi(&phi, &gamma, &c_q, 1e-3, &eye(2), &r),
        |e| matches!(e, ControlError::ShapeMismatch { matrix: "Q", expected_rows: 3, .. }),
        &["matrix Q is 2×2 but must be 3×3 (one row and column per augmented state [x; i] (n + p))"],
    );
    check_err(
        design_lqi(&phi, &mat(3, 1, &[1.0, 0.0, 0.0]), &c_q, 1e-3, &q, &r),
        |e| matches!(e, ControlError::ShapeMismatch { matrix: "Γ", .. }),
        &["matrix Γ is 3×1 but must be 2×1"],
    );
    check_err(
        design_lqi(&phi, &gamma, &c_q, 1e-3, &q, &mat(1, 1, &[0.0])),
        |e| matches!(e, ControlError::NotPositiveDefinite { matrix: "R", .. }),
        &["matrix R must be positive definite"],
    );
    // Sanity: the same data with valid inputs designs.
    assert!(design_lqi(&phi, &gamma, &c_q, 1e-3, &q, &r).is_ok());
}
