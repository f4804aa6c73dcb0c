//! The DARE solver on systems we make: random ones (residual, closed-loop stability, agreement
//! with plain Riccati value iteration), the scalar closed form, nearly unstabilizable systems,
//! and the failures (an unreachable unstable mode, unit-circle modes the cost does not see).

use cck_lab::lqr::{dare_residual, dlqr, LqrError};
use cck_lab::metrics::spectral_radius;
use cck_lab::rng::MatlabRng;
use nalgebra::DMatrix;

fn random(r: &mut MatlabRng, n: usize, m: usize, scale: f64) -> DMatrix<f64> {
    DMatrix::from_fn(n, m, |_, _| scale * r.uniform(-1.0, 1.0))
}

/// Riccati value iteration S ← AᵀSA − AᵀSB(R + BᵀSB)⁻¹BᵀSA + Q from S = Q: slow, simple, and
/// independent of the doubling algorithm; converges to the stabilizing solution.
fn value_iteration(a: &DMatrix<f64>, b: &DMatrix<f64>, q: &DMatrix<f64>, r: &DMatrix<f64>) -> DMatrix<f64> {
    let mut s = q.clone();
    for _ in 0..200_000 {
        let bsa = b.transpose() * &s * a;
        let inv = (r + b.transpose() * &s * b).try_inverse().unwrap();
        let next = a.transpose() * &s * a - bsa.transpose() * inv * &bsa + q;
        // Keep S symmetric: the antisymmetric part of rounding is not damped by the iteration.
        let next = (&next + next.transpose()) * 0.5;
        let done = (&next - &s).norm() <= 1e-15 * next.norm();
        s = next;
        if done {
            break;
        }
    }
    s
}

#[test]
fn random_systems_have_small_residuals_and_stable_closed_loops() {
    let mut r = MatlabRng::new(42);
    for trial in 0..200 {
        let n = 2 + trial % 19;
        let m = 1 + trial % 3;
        // Spectral radius around 1.2: several unstable modes.
        let a = random(&mut r, n, n, 1.2 * (3.0 / n as f64).sqrt());
        let b = random(&mut r, n, m, 1.0);
        let c = random(&mut r, n, n, 1.0);
        let q = c.transpose() * &c + DMatrix::identity(n, n) * 1e-3;
        let rr = DMatrix::identity(m, m);
        let sol = dlqr(&a, &b, &q, &rr).unwrap_or_else(|e| panic!("trial {trial}: {e}"));
        assert!(sol.residual < 1e-10, "trial {trial} (n = {n}): residual {:e}", sol.residual);
        assert!(sol.closed_loop_radius < 1.0);
        assert!((spectral_radius(&(&a - &b * &sol.k)) - sol.closed_loop_radius).abs() < 1e-12);
        assert!((&sol.s - sol.s.transpose()).norm() <= 1e-10 * sol.s.norm());
        assert!(sol.s.clone().symmetric_eigen().eigenvalues.iter().all(|&l| l > -1e-8 * sol.s.norm()));
        // K = (R + BᵀSB)⁻¹BᵀSA
        let k = (&rr + b.transpose() * &sol.s * &b).try_inverse().unwrap() * b.transpose() * &sol.s * &a;
        assert!((&k - &sol.k).norm() <= 1e-9 * k.norm().max(1.0));
        if n <= 6 {
            let s_vi = value_iteration(&a, &b, &q, &rr);
            let d = (&s_vi - &sol.s).norm() / sol.s.norm();
            assert!(d <= 1e-8, "trial {trial}: differs from value iteration by {d:e}");
        }
    }
}

#[test]
fn scalar_case_matches_the_closed_form() {
    for &(a, b, q, r) in &[(1.05f64, 0.005, 100.0, 1.0), (0.5, 1.0, 1.0, 1.0), (2.0, 0.1, 3.0, 0.5), (1.0, 0.01, 100.0, 1.0)] {
        // b²S² + (r − a²r − qb²)S − qr = 0, positive root.
        let (qa, qb, qc) = (b * b, r - a * a * r - q * b * b, -q * r);
        let s = (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
        let m = |v: f64| DMatrix::from_element(1, 1, v);
        let sol = dlqr(&m(a), &m(b), &m(q), &m(r)).unwrap();
        assert!((sol.s[(0, 0)] - s).abs() <= 1e-10 * s, "a = {a}: {} vs {s}", sol.s[(0, 0)]);
        assert!((sol.k[(0, 0)] - b * s * a / (r + b * b * s)).abs() <= 1e-10 * sol.k[(0, 0)].abs());
    }
}

#[test]
fn nearly_unstabilizable_systems_still_solve_accurately() {
    for &delta in &[1e-2, 1e-4, 1e-6] {
        // The unstable mode 1.3 is reached only through δ.
        let a = DMatrix::from_row_slice(3, 3, &[1.3, 0.0, 0.0, 0.0, 0.5, 0.1, 0.0, 0.0, 0.9]);
        let b = DMatrix::from_column_slice(3, 1, &[delta, 1.0, 1.0]);
        let q = DMatrix::identity(3, 3);
        let r = DMatrix::identity(1, 1);
        let sol = dlqr(&a, &b, &q, &r).unwrap_or_else(|e| panic!("δ = {delta}: {e}"));
        assert!(sol.closed_loop_radius < 1.0);
        assert!(dare_residual(&a, &b, &q, &r, &sol.s) < 1e-9, "δ = {delta}: residual {:e}", sol.residual);
    }
}

#[test]
fn an_unreachable_unstable_mode_is_named() {
    let a = DMatrix::from_row_slice(2, 2, &[1.5, 0.0, 0.0, 0.5]);
    let b = DMatrix::from_column_slice(2, 1, &[0.0, 1.0]);
    let e = dlqr(&a, &b, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1)).unwrap_err();
    match &e {
        LqrError::NotStabilizable { eigenvalue } => assert!((eigenvalue.re - 1.5).abs() < 1e-12),
        other => panic!("expected NotStabilizable, got {other:?}"),
    }
    let msg = e.to_string();
    assert!(msg.contains("1.500000") && msg.contains("cannot reach"), "{msg}");
}

#[test]
fn an_unreachable_mode_on_the_unit_circle_is_named() {
    // The integrator mode λ = 1 that B cannot move.
    let a = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.5]);
    let b = DMatrix::from_column_slice(2, 1, &[0.0, 1.0]);
    let e = dlqr(&a, &b, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1)).unwrap_err();
    assert!(matches!(e, LqrError::NotStabilizable { .. }), "{e:?}");
}

#[test]
fn unit_circle_modes_the_cost_does_not_see_are_named() {
    // A rotation (eigenvalues e^{±iθ}) that B reaches but Q = 0 does not weigh.
    let th: f64 = 0.3;
    let a = DMatrix::from_row_slice(2, 2, &[th.cos(), -th.sin(), th.sin(), th.cos()]);
    let b = DMatrix::from_column_slice(2, 1, &[1.0, 0.0]);
    let e = dlqr(&a, &b, &DMatrix::zeros(2, 2), &DMatrix::identity(1, 1)).unwrap_err();
    match &e {
        LqrError::UnitCircleUnobservable { eigenvalue } => assert!((eigenvalue.norm() - 1.0).abs() < 1e-12),
        other => panic!("expected UnitCircleUnobservable, got {other:?}"),
    }
    assert!(e.to_string().contains("unit circle"));
}

#[test]
fn bad_shapes_and_values_are_rejected() {
    let a = DMatrix::identity(2, 2);
    let b = DMatrix::from_column_slice(2, 1, &[0.0, 1.0]);
    assert!(matches!(dlqr(&a, &b, &DMatrix::identity(3, 3), &DMatrix::identity(1, 1)), Err(LqrError::BadInput(_))));
    let mut an = a.clone();
    an[(0, 1)] = f64::NAN;
    assert!(matches!(dlqr(&an, &b, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1)), Err(LqrError::BadInput(_))));
    assert!(matches!(dlqr(&a, &b, &DMatrix::identity(2, 2), &DMatrix::from_element(1, 1, -1.0)), Err(LqrError::BadInput(_))));
}

/// Every LQR failure is named and says what to do about it (the CLI and the page print these).
#[test]
fn every_lqr_failure_names_the_fault_and_the_remedy() {
    use nalgebra::Complex;
    let lam = Complex::new(1.5, 0.0);
    let cases = [
        (LqrError::BadInput("B has 3 rows, A has 4".into()), "B has 3 rows", ""),
        (LqrError::NotStabilizable { eigenvalue: lam }, "cannot reach", "fewer observables"),
        (LqrError::UnitCircleUnobservable { eigenvalue: Complex::new(1.0, 0.0) }, "unit circle", "fewer observables"),
        (LqrError::NoConvergence { iterations: 100 }, "did not converge in 100", "fewer observables"),
        (LqrError::NonFinite, "overflowed", "fewer observables"),
        (LqrError::ClosedLoopUnstable { radius: 1.01 }, "1.010000", "another seed"),
    ];
    for (e, what, remedy) in cases {
        let s = e.to_string();
        assert!(s.starts_with("LQR gain not obtainable: "), "{s}");
        assert!(s.contains(what) && s.contains(remedy), "{s}");
    }
}

#[test]
fn the_gains_product_sums_each_entry_in_order_without_fusing() {
    // lqr::mul against the definition, entry by entry (k in order from 0.0, one product and one
    // sum at a time), bit for bit, and against nalgebra's product to rounding; shapes below,
    // at and above nalgebra's 5 × 5 threshold for matrixmultiply, vectors included.
    use cck_lab::lqr::mul;
    let mut rng = cck_lab::rng::MatlabRng::new(11);
    for (n, k, m) in [(1, 1, 1), (3, 7, 2), (14, 14, 14), (55, 55, 55), (55, 1, 55), (1, 55, 55), (6, 9, 13)] {
        let a = DMatrix::from_fn(n, k, |_, _| rng.uniform(-3.0, 3.0));
        let b = DMatrix::from_fn(k, m, |_, _| rng.uniform(-3.0, 3.0));
        let c = mul(&a, &b);
        let expect = DMatrix::from_fn(n, m, |i, j| (0..k).fold(0.0, |s, l| s + a[(i, l)] * b[(l, j)]));
        let bits = |x: &DMatrix<f64>| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&c), bits(&expect), "{n}×{k} · {k}×{m}");
        let scale = (k as f64) * 9.0;
        assert!((&c - &a * &b).amax() <= 1e-13 * scale, "{n}×{k} · {k}×{m}");
    }
}
