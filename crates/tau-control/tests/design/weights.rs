//! Bryson's rule weights (thesis §3.4.3).
//!
//! Not here: the tuned TAU weights (configuration).

use tau_control::{ControlError, bryson_weights};

use crate::support::{check_err, diag, ok};

#[test]
fn bryson_weights_are_inverse_squares() {
    // 0.1 rad/s, 1 mrad, 10 µrad·s → 1e2, 1e6, 1e10.
    let w = ok(bryson_weights(&[0.1, 1e-3, 1e-5]));
    let expected = diag(&[1e2, 1e6, 1e10]);
    for i in 0..3 {
        assert!((w[(i, i)] - expected[(i, i)]).abs() <= 1e-12 * expected[(i, i)]);
    }
    assert_eq!(w.nrows(), 3);
    assert_eq!(w.iter().filter(|x| **x != 0.0).count(), 3, "off-diagonal entries must be zero");
}

#[test]
fn bryson_weights_reject_non_positive_and_non_finite_bounds() {
    for (bounds, index) in [
        (vec![1.0, 0.0], 1),
        (vec![-0.5], 0),
        (vec![1.0, 2.0, f64::NAN], 2),
        (vec![f64::INFINITY], 0),
        (vec![1e-200], 0),
    ] {
        check_err(
            bryson_weights(&bounds),
            |e| matches!(e, ControlError::InvalidWeight { index: i, .. } if *i == index),
            &[&format!("Bryson bound #{index}"), "must be positive and finite"],
        );
    }
    check_err(bryson_weights(&[]), |e| matches!(e, ControlError::Empty { .. }), &["is empty"]);
}
