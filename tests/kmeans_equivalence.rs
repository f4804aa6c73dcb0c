//! Every build of the fast k-means (bounds, vectors, threads, the two-worker split) gives
//! exactly the clustering of the plain one (`kmeans::reference`): the same centres bit for
//! bit, the same iteration and re-seed counts.

use cck_lab::kmeans::{kmeans, kmeans_isa, kmeans_split, reference, Isa, KMeansConfig, KMeansResult, Partner, Split};
use std::sync::mpsc::{channel, Receiver, Sender};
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
    let cfg = KMeansConfig { k, max_iter: 100 };
    let a = reference::kmeans(data, d, &cfg, &mut MatlabRng::new(seed)).unwrap();
    let b = kmeans(data, d, &cfg, &mut MatlabRng::new(seed)).unwrap();
    assert_eq!(a.iterations, b.iterations, "k = {k}, seed {seed}");
    assert_eq!(a.centers, b.centers, "k = {k}, seed {seed}");
    assert_eq!(a.reseeds, b.reseeds);
}

#[test]
fn the_fast_kmeans_equals_the_reference_on_uniform_data() {
    for (k, seed) in [(3, 1), (9, 2), (25, 3)] {
        both(&data(20_000, 5, seed, false), 5, k, seed);
        both(&data(20_000, 4, seed + 10, false), 4, k, seed);
    }
}

#[test]
fn the_fast_kmeans_equals_the_reference_on_clustered_data_and_converges() {
    let d = data(8_000, 5, 7, true);
    both(&d, 5, 4, 11);
    let r = kmeans(&d, 5, &KMeansConfig { k: 4, max_iter: 100 }, &mut MatlabRng::new(11)).unwrap();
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
    let r = kmeans(&v, 5, &KMeansConfig { k: 5, max_iter: 20 }, &mut MatlabRng::new(4)).unwrap();
    assert!(r.reseeds > 0);
    assert!(r.centers.iter().all(|c| c.is_finite()));
}

#[test]
fn bad_inputs_are_named() {
    let cfg = |k| KMeansConfig { k, max_iter: 10 };
    assert!(kmeans(&[0.0; 10], 5, &cfg(3), &mut MatlabRng::new(1)).unwrap_err().contains("at least 3 samples"));
    assert!(kmeans(&[0.0; 10], 5, &cfg(0), &mut MatlabRng::new(1)).is_err());
    assert!(kmeans(&[f64::NAN; 10], 5, &cfg(1), &mut MatlabRng::new(1)).unwrap_err().contains("NaN"));
}

#[test]
fn every_build_equals_the_reference_on_the_papers_data_with_many_centres() {
    // The pipeline's clustering input (next states of walls-spring, 5-D; canonical, 4-D) at
    // the page's largest M: many points near several centres exercise the third-nearest bound
    // and the candidate horizon.
    use cck_lab::pipeline::{training_data, TrainConfig};
    use cck_lab::plant::Scenario;
    for (scenario, m, n) in [(Scenario::WallsSpring, 50, 30_000), (Scenario::WallsSpring, 9, 50_000), (Scenario::Canonical, 25, 20_000)] {
        let cfg = TrainConfig::paper(scenario, 2.0, m, 1.1, n, 3);
        let mut rng = MatlabRng::new(3);
        let pairs = training_data(&cfg, &mut rng);
        let skip = usize::from(cfg.nox);
        let d = 5 - skip;
        let flat: Vec<f64> = pairs.x_tp1.iter().flat_map(|z| z[skip..].to_vec()).collect();
        let kcfg = KMeansConfig { k: m, max_iter: 100 };
        let plain = reference::kmeans(&flat, d, &kcfg, &mut rng.clone()).unwrap();
        for isa in Isa::available() {
            let fast = kmeans_isa(&flat, d, &kcfg, &mut rng.clone(), isa).unwrap();
            assert_eq!(plain, fast, "{scenario:?} M = {m}, {isa:?}");
        }
    }
}

#[test]
fn every_build_equals_the_portable_build() {
    // Each vector build of the assignment pass this CPU has (AVX2, AVX-512 natively; simd128 in
    // wasm) against the portable one, in 4 and 5 dimensions (the fast searches are specialised
    // to those) and with fewer than three centres (infinite second and third distances).
    for (k, seed) in [(1, 8), (2, 9), (3, 5), (9, 6), (40, 7)] {
        for d in [4, 5, 3] {
            let v = data(15_000, d, seed, false);
            let run = |isa| kmeans_isa(&v, d, &KMeansConfig { k, max_iter: 100 }, &mut MatlabRng::new(seed), isa).unwrap();
            let portable = run(Isa::Portable);
            let plain = reference::kmeans(&v, d, &KMeansConfig { k, max_iter: 100 }, &mut MatlabRng::new(seed)).unwrap();
            assert_eq!(portable, plain, "k = {k}, d = {d}");
            for isa in Isa::available() {
                assert_eq!(run(isa), portable, "k = {k}, d = {d}, {isa:?}");
            }
        }
    }
}

#[test]
fn a_build_the_cpu_lacks_is_refused() {
    let v = data(100, 4, 1, false);
    for isa in [Isa::Avx2, Isa::Avx512, Isa::Simd128] {
        let r = kmeans_isa(&v, 4, &KMeansConfig { k: 2, max_iter: 10 }, &mut MatlabRng::new(1), isa);
        assert_eq!(r.is_ok(), Isa::available().contains(&isa), "{isa:?}");
    }
}

/// One side's end of a split: what it sends goes to the other side's receiver. `fail_after`
/// swaps succeed that often, then the side is gone (its messages stop).
struct Channel {
    tx: Sender<Vec<f64>>,
    rx: Receiver<Vec<f64>>,
    swaps: usize,
    fail_after: usize,
}

impl Partner for Channel {
    fn swap(&mut self, mine: &[f64]) -> Result<Vec<f64>, String> {
        if self.swaps == self.fail_after {
            return Err("this side stopped (a test asked it to)".into());
        }
        self.swaps += 1;
        self.tx.send(mine.to_vec()).map_err(|_| "the other side is gone".to_string())?;
        self.rx.recv().map_err(|_| "the other side is gone".to_string())
    }
}

/// Both sides of a split clustering, each on its own thread; side 1 stops after `fail_after`
/// swaps. Returns both results and how many swaps side 0 made.
fn split_run(data: &[f64], d: usize, k: usize, seed: u32, fail_after: usize) -> [(Result<KMeansResult, String>, usize); 2] {
    let cfg = KMeansConfig { k, max_iter: 100 };
    let (tx0, rx1) = channel();
    let (tx1, rx0) = channel();
    let mut ends = [Some(Channel { tx: tx0, rx: rx0, swaps: 0, fail_after: usize::MAX }), Some(Channel { tx: tx1, rx: rx1, swaps: 0, fail_after })];
    std::thread::scope(|s| {
        let handles = [0, 1].map(|side| {
            let mut end = ends[side].take().unwrap();
            s.spawn(move || {
                let r = kmeans_split(data, d, &cfg, &mut MatlabRng::new(seed), &mut Split { side, partner: &mut end });
                (r, end.swaps)
            })
        });
        handles.map(|h| h.join().unwrap())
    })
}

#[test]
fn a_split_over_two_workers_gives_the_one_worker_centres() {
    // Uniform and clustered data, 4 and 5 dimensions, chunk counts odd and even (2048 points a
    // chunk), and one chunk only (no swaps: both sides cluster everything).
    let cases = [(20_000, 5, 9, 2, false), (20_000, 4, 25, 3, false), (8_000, 5, 4, 11, true), (6_145, 5, 50, 5, false), (2_000, 5, 9, 1, false)];
    for (n, d, k, seed, clustered) in cases {
        let v = data(n, d, seed, clustered);
        let one = kmeans(&v, d, &KMeansConfig { k, max_iter: 100 }, &mut MatlabRng::new(seed)).unwrap();
        let [(a, swaps), (b, _)] = split_run(&v, d, k, seed, usize::MAX);
        assert_eq!(a.unwrap(), one, "side 0, n = {n}, d = {d}, k = {k}");
        assert_eq!(b.unwrap(), one, "side 1, n = {n}, d = {d}, k = {k}");
        // One swap a pass, and for each k-means++ pick after the first two (the block sums, then
        // the pick; a third when a walk runs off side 0's rows).
        if n > 2048 {
            let least = one.iterations + 2 * (k - 1);
            assert!((least..=least + k - 1).contains(&swaps), "{swaps} swaps, n = {n}, k = {k}");
        } else {
            assert_eq!(swaps, 0, "one chunk: no swaps");
        }
    }
    // The paper's clustering input (walls-spring next states, N = 50 000, M = 9).
    use cck_lab::pipeline::{training_data, TrainConfig};
    use cck_lab::plant::Scenario;
    let cfg = TrainConfig::paper(Scenario::WallsSpring, 2.0, 9, 1.1, 50_000, 1);
    let mut rng = MatlabRng::new(1);
    let pairs = training_data(&cfg, &mut rng);
    let flat: Vec<f64> = pairs.x_tp1.as_flattened().to_vec();
    let run = |r: &mut MatlabRng| kmeans(&flat, 5, &KMeansConfig { k: 9, max_iter: 100 }, r).unwrap();
    let one = run(&mut rng.clone());
    let (tx0, rx1) = channel();
    let (tx1, rx0) = channel();
    let mut ends = [Channel { tx: tx0, rx: rx0, swaps: 0, fail_after: usize::MAX }, Channel { tx: tx1, rx: rx1, swaps: 0, fail_after: usize::MAX }];
    let results: Vec<KMeansResult> = std::thread::scope(|s| {
        let hs: Vec<_> = ends
            .iter_mut()
            .enumerate()
            .map(|(side, end)| {
                let (flat, mut r) = (&flat, rng.clone());
                s.spawn(move || kmeans_split(flat, 5, &KMeansConfig { k: 9, max_iter: 100 }, &mut r, &mut Split { side, partner: end }).unwrap())
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert_eq!(results, vec![one.clone(), one]);
}

#[test]
fn a_split_reseeds_empty_clusters_as_one_worker_does() {
    // Three distinct points repeated over three chunks, five clusters: k-means++ picks
    // duplicates, and the farthest point that starts an empty cluster may lie on either side
    // (or tie across them).
    for (n, k, seed) in [(5_000, 5, 4), (6_000, 6, 2), (4_500, 4, 9)] {
        let mut v = Vec::new();
        for i in 0..n {
            let p = ((i * 7) % 3) as f64;
            v.extend_from_slice(&[p, 2.0 * p, 0.0, 0.0, 1.0]);
        }
        let one = kmeans(&v, 5, &KMeansConfig { k, max_iter: 100 }, &mut MatlabRng::new(seed)).unwrap();
        assert!(one.reseeds > 0, "n = {n}, k = {k}: the case must re-seed");
        let [(a, _), (b, _)] = split_run(&v, 5, k, seed, usize::MAX);
        assert_eq!(a.unwrap(), one);
        assert_eq!(b.unwrap(), one);
    }
}

#[test]
fn a_side_that_stops_ends_the_split_with_an_error_not_a_hang() {
    let v = data(10_000, 5, 3, false);
    let [(a, _), (b, _)] = split_run(&v, 5, 9, 3, 2);
    assert!(a.unwrap_err().contains("gone"));
    assert!(b.unwrap_err().contains("stopped"));
    let cfg = KMeansConfig { k: 3, max_iter: 10 };
    let (tx, rx) = channel();
    let mut end = Channel { tx, rx, swaps: 0, fail_after: usize::MAX };
    assert!(kmeans_split(&v, 5, &cfg, &mut MatlabRng::new(1), &mut Split { side: 2, partner: &mut end }).unwrap_err().contains("side 2"));
}
