//! The true plant against the authors' functions: open-loop trajectories, their vector-field
//! columns, wall forces and tip position (docs/method.md §2–§3; tolerances of the reference README).

mod common;
use cck_lab::closed_loop::{open_loop, SimConfig};
use cck_lab::plant::{contact, tip_x, vector_field, Integrator, Params, Scenario, DT};

fn check(file: &str, scenario: Scenario, z0: [f64; 5], amp: f64, freq: f64) {
    let (h, rows) = common::csv_with_header(&format!("data/{file}"));
    assert_eq!(h[0], "k");
    assert_eq!(h[15], "tip_x");
    let p = Params::scenario(scenario, 2.0);
    let cfg = SimConfig {
        params: p,
        integrator: Integrator::Euler,
        dt: DT,
        steps: rows.len(),
    };
    let traj = open_loop(&cfg, z0, |_, t| {
        amp * (2.0 * std::f64::consts::PI * freq * t).sin()
    });
    let mut worst_traj = 0.0f64;
    let mut worst_der = 0.0f64;
    for (k, row) in rows.iter().enumerate() {
        let z = traj.z[k];
        for i in 0..5 {
            worst_traj = worst_traj.max((z[i] - row[2 + i]).abs());
        }
        assert!(
            (traj.u[k] - row[7]).abs() <= 1e-13 * row[7].abs().max(1.0),
            "{file} u at k = {k}"
        );
        // The derivative columns are each a test of the vector field at the reference state.
        let zr = [row[2], row[3], row[4], row[5], row[6]];
        let d = vector_field(&p, &zr, row[7]);
        for i in 0..5 {
            worst_der = worst_der.max((d[i] - row[8 + i]).abs());
        }
        let c = contact(&p, &zr);
        assert!(
            (c.right - row[13]).abs() <= 1e-13,
            "{file} lambda_right at k = {k}"
        );
        assert!(
            (c.left - row[14]).abs() <= 1e-13,
            "{file} lambda_left at k = {k}"
        );
        assert!(
            (tip_x(&p, &zr) - row[15]).abs() <= 1e-13,
            "{file} tip_x at k = {k}"
        );
    }
    assert!(worst_der <= 1e-13, "{file}: derivative error {worst_der:e}");
    assert!(
        worst_traj <= 1e-10,
        "{file}: trajectory error {worst_traj:e}"
    );
}

#[test]
fn open_loop_canonical() {
    check(
        "openloop_canonical_sine.csv",
        Scenario::Canonical,
        [0.05, -0.1, 0.2, -0.3, 2.0],
        5.0,
        0.5,
    );
}

#[test]
fn open_loop_walls() {
    check(
        "openloop_walls_sine.csv",
        Scenario::Walls,
        [0.0, 0.05, 0.0, 0.0, 0.0],
        8.0,
        0.4,
    );
}

#[test]
fn open_loop_walls_spring() {
    check(
        "openloop_torswalls_sine.csv",
        Scenario::WallsSpring,
        [0.0; 5],
        10.0,
        0.5,
    );
}

#[test]
fn the_walls_scenario_really_makes_contact() {
    let (_, rows) = common::csv_with_header("data/openloop_walls_sine.csv");
    assert!(rows.iter().any(|r| r[13] > 0.0) && rows.iter().any(|r| r[14] > 0.0));
}
