//! The accelerated k-means (Hamerly's bounds) gives exactly the clustering of the
//! straightforward assignment: same centres bit for bit, same iteration count.

use cck_lab::kmeans::{kmeans, Assignment, KMeansConfig};
use cck_lab::rng::MatlabRng;

fn data(n: usize, d: usize, seed: u32, clustered: bool) -> Vec<f64> {
    let mut r = MatlabRng::new(seed);
    let mut v = Vec::with_capacity(n * d);
    for i in 0..n {
        let blob = (i % 4) as f64;
        for j in 0..d {
            let x = r.uniform(-1.0, 1.0);
            v.push(if clustered { 5.0 * blob * (j as f64 + 1.0) + 0.3 * x } else { x * (j as f64 + 1.0) });
        }
    }
    v
}

fn both(data: &[f64], d: usize, k: usize, seed: u32) {
    let run = |assignment| {
        kmeans(data, d, &KMeansConfig { k, max_iter: 100, assignment }, &mut MatlabRng::new(seed)).unwrap()
    };
    let (a, b) = (run(Assignment::Naive), run(Assignment::Hamerly));
    assert_eq!(a.iterations, b.iterations, "k = {k}, seed {seed}");
    assert_eq!(a.centers, b.centers, "k = {k}, seed {seed}");
    assert_eq!(a.reseeds, b.reseeds);
}

#[test]
fn hamerly_equals_naive_on_uniform_data() {
    for (k, seed) in [(3, 1), (9, 2), (25, 3)] {
        both(&data(20_000, 5, seed, false), 5, k, seed);
        both(&data(20_000, 4, seed + 10, false), 4, k, seed);
    }
}

#[test]
fn hamerly_equals_naive_on_clustered_data_and_converges() {
    let d = data(8_000, 5, 7, true);
    both(&d, 5, 4, 11);
    let r = kmeans(&d, 5, &KMeansConfig { k: 4, max_iter: 100, assignment: Assignment::Hamerly }, &mut MatlabRng::new(11)).unwrap();
    assert!(r.converged);
    // The four blobs are found: every centre is near a blob mean 5·b·(j+1).
    for c in r.rows() {
        let b = (c[0] / 5.0).round();
        assert!((c[0] - 5.0 * b).abs() < 0.1, "{c:?}");
    }
}

#[test]
fn duplicate_points_force_empty_cluster_reseeding() {
    // 3 distinct points repeated, 5 clusters: k-means++ must pick duplicates and reseed.
    let mut v = Vec::new();
    for i in 0..300 {
        let p = (i % 3) as f64;
        v.extend_from_slice(&[p, 2.0 * p, 0.0, 0.0, 1.0]);
    }
    both(&v, 5, 5, 4);
    let r = kmeans(&v, 5, &KMeansConfig { k: 5, max_iter: 20, assignment: Assignment::Hamerly }, &mut MatlabRng::new(4)).unwrap();
    assert!(r.reseeds > 0);
    assert!(r.centers.iter().all(|c| c.is_finite()));
}

#[test]
fn bad_inputs_are_named() {
    let cfg = |k| KMeansConfig { k, max_iter: 10, assignment: Assignment::Hamerly };
    assert!(kmeans(&[0.0; 10], 5, &cfg(3), &mut MatlabRng::new(1)).unwrap_err().contains("at least 3 samples"));
    assert!(kmeans(&[0.0; 10], 5, &cfg(0), &mut MatlabRng::new(1)).is_err());
    assert!(kmeans(&[f64::NAN; 10], 5, &cfg(1), &mut MatlabRng::new(1)).unwrap_err().contains("NaN"));
}
