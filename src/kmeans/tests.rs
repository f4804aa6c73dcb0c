use super::seeding::{pick_split, walk};
use super::*;

#[test]
fn the_coarse_search_gives_the_exact_searchs_centres_and_bounds_that_hold() {
    for isa in Isa::available().into_iter().filter(|&i| i != Isa::Avx512) {
        check_coarse(isa).unwrap();
    }
}

#[test]
fn every_build_of_the_scans_follows_their_definitions() {
    for isa in Isa::available() {
        check_scans(isa).unwrap();
    }
}

#[test]
fn every_build_of_the_search_finds_the_nearest_of_two_an_ulp_apart() {
    for isa in Isa::available() {
        check_near_ties(isa).unwrap();
    }
}

#[test]
fn the_packed_search_decides_exact_ties_as_the_reference() {
    // A 4-D lattice, 3⁴ points 60 times over: many points exactly as far from two centres.
    // The packed AVX2 search leaves those in doubt and searches them exactly; every build
    // must give the reference clustering.
    let lattice: Vec<f64> = (0..60 * 81).flat_map(|i| (0..4).map(move |j| ((i % 81) / 3usize.pow(j)) as f64 % 3.0)).collect();
    #[cfg(any(target_arch = "x86_64", all(target_arch = "wasm32", target_feature = "simd128")))]
    let before = kernels::PACKED_TIES.load(std::sync::atomic::Ordering::Relaxed);
    for k in [2, 5, 17] {
        let cfg = KMeansConfig { k, max_iter: 100 };
        let plain = reference::kmeans(&lattice, 4, &cfg, &mut MatlabRng::new(7)).unwrap();
        for isa in Isa::available() {
            let fast = kmeans_isa(&lattice, 4, &cfg, &mut MatlabRng::new(7), isa).unwrap();
            assert_eq!(fast, plain, "k = {k}, {isa:?}");
        }
    }
    #[cfg(any(target_arch = "x86_64", all(target_arch = "wasm32", target_feature = "simd128")))]
    if Isa::available().contains(&Isa::Avx2) {
        assert!(kernels::PACKED_TIES.load(std::sync::atomic::Ordering::Relaxed) > before, "the lattice has ties");
    }
}

struct Ends(std::sync::mpsc::Sender<Vec<f64>>, std::sync::mpsc::Receiver<Vec<f64>>);

impl Partner for Ends {
    fn swap(&mut self, mine: &[f64]) -> Result<Vec<f64>, String> {
        self.0.send(mine.to_vec()).map_err(|e| e.to_string())?;
        self.1.recv().map_err(|e| e.to_string())
    }
}

#[test]
fn a_split_pick_is_the_one_worker_pick_where_the_walk_runs_off_a_side() {
    // k-means++ picks by walking the weights from the target's block on; split at row
    // `at`, each side holds its rows' weights only. Targets inside side 0, past its rows
    // (side 1 goes on), inside side 1, past the last row (n − 1, as one worker), and zero
    // weights where the running total reaches the target (skipped).
    let (n, at) = (6000, 4096);
    let d2: Vec<f64> = (0..n).map(|i| if (4090..4110).contains(&i) { 0.0 } else { 1.0 + (i % 7) as f64 }).collect();
    let total: f64 = d2.iter().sum();
    let before_at: f64 = d2[..at].iter().sum();
    for (start, target) in [(0, 100.5), (1024, before_at - 3.0), (2048, before_at + 0.5), (3072, before_at + 40.0), (4096, 57.0), (5120, total * 2.0), (0, before_at - 0.5)] {
        let acc = 3.25; // the running total of the blocks before `start` (any value will do)
        let one = walk(&d2, start..n, acc, target).unwrap_or(n - 1);
        let (tx0, rx1) = std::sync::mpsc::channel();
        let (tx1, rx0) = std::sync::mpsc::channel();
        let got: Vec<usize> = std::thread::scope(|sc| {
            let sides = [(0, 0..at, Ends(tx0, rx0)), (1, at..n, Ends(tx1, rx1))].map(|(side, rows, mut end)| {
                let mut mine = vec![f64::NAN; n];
                mine[rows.clone()].copy_from_slice(&d2[rows.clone()]);
                sc.spawn(move || {
                    let mut s = Split { side, partner: &mut end };
                    pick_split(&mine, (rows.start, rows.end), at, n, start, acc, target, &mut s).unwrap()
                })
            });
            sides.map(|h| h.join().unwrap()).to_vec()
        });
        assert_eq!(got, vec![one, one], "start {start}, target {target}");
    }
}
