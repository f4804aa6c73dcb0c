//! Every saved model of the authors: lift (ψ), command u = −K_stored·ψ, eigenvalues of A and of
//! A − BK, a fresh DARE against Octave's `dlqr`, and the canonical regression case.

mod common;
use cck_lab::data::read_pairs_csv;
use cck_lab::fit::{fit_cck, FitOptions};
use cck_lab::lqr::{dare_residual, dlqr};
use cck_lab::metrics::eigenvalues;
use cck_lab::model::Model;
use cck_lab::observables::{Kernel, Observables};
use nalgebra::DMatrix;

fn load(name: &str) -> (Model, serde_json::Value) {
    let text = common::read(&format!("models/{name}"));
    (
        Model::from_json(&text).unwrap_or_else(|e| panic!("{name}: {e}")),
        serde_json::from_str(&text).unwrap(),
    )
}

#[test]
fn every_model_loads_with_its_t_and_nox() {
    let files = common::model_files();
    assert!(
        files.len() >= 30,
        "expected the authors' models, found {}",
        files.len()
    );
    for f in &files {
        let (m, v) = load(f);
        assert_eq!(m.m(), v["n_rbf"].as_u64().unwrap() as usize, "{f}");
        assert_eq!(
            m.lifted_dim(),
            v["lifted_dim"].as_u64().unwrap() as usize,
            "{f}"
        );
        if !v["nox_bool_field_present"].as_bool().unwrap() {
            assert!(m.nox, "{f}: a missing nox_bool means 1");
        }
    }
    // The canonical tau_2 file carries the T = 4 A but B(5) = Δt/2: it runs with T = 2 (docs/method.md §14.5).
    let (m, _) = load("cartpole__tau_2_obs_3_eps_6.json");
    assert!((m.tau - 2.0).abs() < 1e-12);
    assert!((m.a[4][4] - 0.9975).abs() < 1e-12);
}

#[test]
fn lift_and_command_of_every_model() {
    for f in common::model_files() {
        let (m, v) = load(&f);
        let obs = m.observables();
        let ctrl = cck_lab::closed_loop::Controller::from_model(&m);
        let mut buf = vec![0.0; m.lifted_dim()];
        let states = common::rows(&v["test_states"]);
        let lifted = common::rows(&v["test_lifted"]);
        let u_ref = common::f64s(&v["test_u_stored_K"]);
        for (i, z) in states.iter().enumerate() {
            let z: [f64; 5] = z.as_slice().try_into().unwrap();
            let psi = obs.lift(&z);
            for (j, (a, b)) in psi.iter().zip(&lifted[i]).enumerate() {
                assert!(
                    (a - b).abs() <= 1e-15,
                    "{f}: ψ_{j} of state {i}: {a} vs {b}"
                );
            }
            let u = ctrl.command(&z, &mut buf);
            // Relative to the size of the terms of K·ψ (u itself may be a small difference).
            let scale: f64 = m.k.iter().zip(&psi).map(|(k, p)| (k * p).abs()).sum();
            assert!(
                (u - u_ref[i]).abs() <= 1e-13 * scale,
                "{f}: u of state {i}: {u} vs {}",
                u_ref[i]
            );
        }
    }
}

fn check_eigs(f: &str, got: &[nalgebra::Complex<f64>], re: &[f64], im: &[f64], tol: f64) -> f64 {
    let mut worst = 0.0f64;
    assert_eq!(got.len(), re.len());
    // Match as multisets: each reference eigenvalue to its nearest unused computed one.
    let mut used = vec![false; got.len()];
    for (r, i) in re.iter().zip(im) {
        let (j, d) = got
            .iter()
            .enumerate()
            .filter(|(j, _)| !used[*j])
            .map(|(j, c)| (j, ((c.re - r).powi(2) + (c.im - i).powi(2)).sqrt()))
            .min_by(|a, b| a.1.partial_cmp(&b.1).unwrap())
            .unwrap();
        used[j] = true;
        worst = worst.max(d);
        assert!(
            d <= tol,
            "{f}: eigenvalue {r}+{i}i off by {d:e} (tolerance {tol:e})"
        );
    }
    worst
}

#[test]
fn eigenvalues_of_a_and_of_the_closed_loop() {
    for f in common::model_files() {
        let (m, v) = load(&f);
        // 1e-9 (the reference README); the ill-conditioned wall-aware model (|K| up to 5·10⁴,
        // where two backward-stable eigen-solvers differ by ‖A − BK‖·eps·cond(λ)) gets 1e-8.
        let stored_diff = v["K_octave_vs_stored_rel_diff"].as_f64().unwrap();
        let tol = if stored_diff > 1e-5 && m.m() > 20 {
            1e-8
        } else {
            1e-9
        };
        let a = m.a_matrix();
        let wa = check_eigs(
            &f,
            &eigenvalues(&a),
            &common::f64s(&v["eig_A_re"]),
            &common::f64s(&v["eig_A_im"]),
            tol,
        );
        let acl = &a - m.b_matrix() * m.k_row();
        let wc = check_eigs(
            &f,
            &eigenvalues(&acl),
            &common::f64s(&v["eig_A_minus_BK_stored_re"]),
            &common::f64s(&v["eig_A_minus_BK_stored_im"]),
            tol,
        );
        println!("{f}: eig(A) {wa:.1e}, eig(A-BK) {wc:.1e}");
    }
}

#[test]
fn fresh_dare_matches_octave_dlqr() {
    let mut report = Vec::new();
    for f in common::model_files() {
        let (m, v) = load(&f);
        let k_oct = common::f64s(&v["K_octave_dlqr"]);
        let stored_diff = v["K_octave_vs_stored_rel_diff"].as_f64().unwrap();
        let r = DMatrix::from_element(1, 1, m.r);
        let sol = dlqr(&m.a_matrix(), &m.b_matrix(), &m.q_matrix(), &r)
            .unwrap_or_else(|e| panic!("{f}: {e}"));
        let k: Vec<f64> = sol.k.iter().copied().collect();
        let num: f64 = k
            .iter()
            .zip(&k_oct)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
        let den: f64 = k_oct.iter().map(|b| b * b).sum::<f64>().sqrt();
        let rel = num / den;
        // 1e-8 for well-conditioned models; where Octave's own solution differs from the stored
        // one (ill-conditioned DARE), allow the same order as that disagreement.
        let tol = if stored_diff < 1e-8 {
            1e-8
        } else {
            (10.0 * stored_diff).max(1e-8)
        };
        report.push(format!(
            "{f}: rel {rel:.2e} (tol {tol:.0e}, residual {:.1e}, iters {})",
            sol.residual, sol.iterations
        ));
        assert!(rel <= tol, "{}", report.last().unwrap());
        let res_tol = if stored_diff < 1e-8 { 1e-10 } else { 1e-6 };
        assert!(sol.residual < res_tol, "{}", report.last().unwrap());
        let res_oct = dare_residual(&m.a_matrix(), &m.b_matrix(), &m.q_matrix(), &r, &sol.s);
        assert!(res_oct.is_finite());
    }
    println!("{}", report.join("\n"));
}

#[test]
fn canonical_regression_case() {
    let data = read_pairs_csv(&common::read("data/regression_canonical_data.csv")).unwrap();
    assert_eq!(data.len(), 2000);
    let want = common::json("data/regression_canonical_result.json");
    let centers = common::rows(&want["centers"]);
    let obs = Observables::new(Kernel::Authors, 6.0, true, &centers).unwrap();
    let fit = fit_cck(&obs, &data, 2.0, 0.01, &FitOptions::default()).unwrap();
    let a_ref = common::rows(&want["A"]);
    for i in 0..8 {
        for j in 0..8 {
            assert!(
                (fit.a[(i, j)] - a_ref[i][j]).abs() <= 1e-12,
                "A[{i}][{j}] {} vs {}",
                fit.a[(i, j)],
                a_ref[i][j]
            );
        }
    }
    let b_ref = common::f64s(&want["B"]);
    for i in 0..8 {
        assert!((fit.b[(i, 0)] - b_ref[i]).abs() <= 1e-12);
    }
    let cond = want["cond_Y0Y0T"].as_f64().unwrap();
    assert!(
        (fit.solve.condition - cond).abs() / cond < 1e-6,
        "cond {} vs {cond}",
        fit.solve.condition
    );
    let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(cck_lab::lqr::paper_q_diag(8)));
    let sol = dlqr(&fit.a, &fit.b, &q, &DMatrix::from_element(1, 1, 1.0)).unwrap();
    let k_ref = common::f64s(&want["K_dlqr"]);
    for (j, (a, b)) in sol.k.iter().zip(&k_ref).enumerate() {
        assert!(
            (a - b).abs() <= 1e-5 * b.abs().max(1.0),
            "K[{j}] {a} vs {b}"
        );
    }
}
