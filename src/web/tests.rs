//! Browser tests of the wasm build (wasm-bindgen-test in headless Chromium; `cargo xtask test`
//! runs `cargo test --target wasm32-unknown-unknown --lib` with webdriver.json's WebGPU flags;
//! they are lib tests because an integration test would also build the native-only CLI):
//! - the wasm core gives the native core's numbers (tests/fixtures/web_parity.json, written and
//!   checked by the native tests/web_parity.rs) for a retrain and a closed-loop run;
//! - the worker protocol round-trips (request → trained model → live controller; failures named);
//! - the renderer draws a known scene offscreen, on WebGPU and on WebGL2, in the dark and the
//!   light palette, and the read-back pixels show sky, ground, walls, cart and pole where they
//!   belong, in that palette's colours.

#[path = "../../tests/parity_case/mod.rs"]
mod parity_case;

use crate::model::Model;
use crate::plant::{contact, Params, Scenario};
use crate::render::scene::{self, Palette, SceneState};
use crate::web::{give_fit_parts, handle_request_with, render_offscreen_for_test, take_fit_parts, Lab};
use serde_json::Value;
use wasm_bindgen_test::*;

wasm_bindgen_test_configure!(run_in_browser);

const FIXTURE: &str = include_str!("../../tests/fixtures/web_parity.json");

#[wasm_bindgen_test]
fn wasm_core_matches_the_native_core() {
    let now = parity_case::compute();
    let native: Value = serde_json::from_str(FIXTURE).unwrap();
    // Bit for bit (tolerance 0): the data, centres, fit, DARE and closed loop use the same
    // arithmetic natively and in wasm.
    parity_case::compare(&now, &native, 0.0, "").unwrap_or_else(|e| panic!("wasm differs from native: {e}"));
}

fn request(id: u64, config: &str) -> Value {
    let text = format!(r#"{{"type":"train","id":{id},"config":{config}}}"#);
    let mut stages = Vec::new();
    let out = handle_request_with(&text, &|| 0.0, &mut |s| stages.push(s.to_string()));
    let v: Value = serde_json::from_str(&out).unwrap();
    if v["type"] == "trained" {
        assert_eq!(stages, ["data", "centres", "fit", "lqr"]);
    }
    v
}

#[wasm_bindgen_test]
fn worker_protocol_round_trips() {
    let v = request(
        41,
        r#"{"scenario":"walls-spring","tau":2,"observables":5,"dilation":1.1,"samples":3000,"seed":2,"method":"cck"}"#,
    );
    assert_eq!(v["type"], "trained", "{v}");
    assert_eq!(v["id"], 41);
    assert!(v["times"]["total_ms"].is_number());
    let text = v["model"].as_str().unwrap();
    let model = Model::from_json(text).unwrap();
    assert_eq!((model.m(), model.tau, model.epsilon), (5, 2.0, 1.1));
    // The model drives the live lab, and the lab exports the same model.
    let mut lab = Lab::new("walls-spring", 2.0).ok().unwrap();
    lab.set_model_json(text).ok().unwrap();
    assert!(lab.advance(100));
    assert_eq!(lab.state().len(), 9);
    assert!(lab.state().iter().all(|x| x.is_finite()));
    assert_eq!(Model::from_json(&lab.model_json()).unwrap().k, model.k);
    let pred = lab.predict(50);
    assert_eq!(pred.len(), 2 * 50 * 5);
    assert!(pred[..5].iter().all(|x| x.is_finite()));
    let info: Value = serde_json::from_str(&lab.model_info()).unwrap();
    assert_eq!(info["rbf"].as_array().unwrap().len(), 5);
    assert_eq!(info["eig_cl"].as_array().unwrap().len(), 10);
    // DMDc goes through the same protocol.
    let d = request(
        42,
        r#"{"scenario":"canonical","tau":2,"observables":4,"dilation":6,"samples":3000,"seed":1,"method":"dmdc"}"#,
    );
    assert_eq!(d["type"], "trained", "{d}");
    // Failures are named with their stage and a readable message.
    let bad = request(43, r#"{"scenario":"walls","tau":0.01,"observables":9,"dilation":1.1,"samples":3000,"seed":1}"#);
    assert_eq!((bad["type"].as_str(), bad["stage"].as_str(), bad["id"].as_u64()), (Some("failed"), Some("config"), Some(43)));
    assert!(bad["message"].as_str().unwrap().contains("not allowed"));
    let bad = request(44, r#"{"scenario":"moon","tau":2,"observables":9,"dilation":1.1,"samples":3000,"seed":1}"#);
    assert!(bad["message"].as_str().unwrap().contains("unknown scenario"));
    let out = handle_request_with("{not json", &|| 0.0, &mut |_| {});
    assert!(out.contains("malformed request"));
    // A malformed model file leaves the running controller in place.
    assert!(lab.set_model_json("{\"format\": \"cck-lab-model/1\"}").is_err());
    assert!(lab.has_model() && lab.advance(10));
}

#[wasm_bindgen_test]
fn the_worker_keeps_data_and_centres_while_only_epsilon_moves() {
    let cfg = |m: usize, eps: f64| {
        format!(r#"{{"scenario":"walls","tau":2,"observables":{m},"dilation":{eps},"samples":3000,"seed":3,"method":"cck"}}"#)
    };
    let first = request(50, &cfg(5, 1.1));
    assert_eq!(first["type"], "trained", "{first}");
    let moved = request(51, &cfg(5, 1.4));
    assert_eq!((moved["reused"]["data"].as_bool(), moved["reused"]["centres"].as_bool()), (Some(true), Some(true)), "{moved}");
    let m_moved = request(52, &cfg(6, 1.4));
    assert_eq!((m_moved["reused"]["data"].as_bool(), m_moved["reused"]["centres"].as_bool()), (Some(true), Some(false)));
    // What a worker with nothing kept computes: the same model.
    let fresh_text = format!(r#"{{"type":"train","id":53,"fresh":true,"config":{}}}"#, cfg(5, 1.4));
    let fresh: Value = serde_json::from_str(&handle_request_with(&fresh_text, &|| 0.0, &mut |_| {})).unwrap();
    assert_eq!(fresh["reused"]["data"], false);
    assert_eq!(Model::from_json(moved["model"].as_str().unwrap()).unwrap(), Model::from_json(fresh["model"].as_str().unwrap()).unwrap());
}

#[wasm_bindgen_test]
fn score_requests_give_the_search_row_and_the_model() {
    let cfg = r#"{"scenario":"walls","tau":2,"observables":4,"dilation":2,"samples":3000,"seed":1,"method":"cck"}"#;
    let text = format!(r#"{{"type":"score","id":7,"config":{cfg},"trials":5}}"#);
    let tick = std::cell::Cell::new(0.0);
    let clock = || {
        tick.set(tick.get() + 10.0);
        tick.get()
    };
    let v: Value = serde_json::from_str(&handle_request_with(&text, &clock, &mut |_| {})).unwrap();
    assert_eq!((v["type"].as_str(), v["id"].as_u64()), (Some("scored"), Some(7)), "{v}");
    assert_eq!(v["ms"], 10.0, "the time of the cell, by the page's clock");
    // The row is the native search's row for the same one-point grid, field for field.
    let wc: crate::web::WebConfig = serde_json::from_str(cfg).unwrap();
    let grid = crate::search::Grid::single(&wc.to_train_config().unwrap(), 5);
    let (row, model) = crate::search::score_with_model(&grid, &grid.point(0));
    assert_eq!(v["row"], serde_json::to_value(&row).unwrap());
    assert_eq!(v["row"]["observables"], 4);
    assert_eq!(v["row"]["dilation"], 2.0);
    assert_eq!(v["row"]["metrics"]["trials"], 5);
    assert!(v["row"]["loss"].as_f64().unwrap() > 0.0);
    // The model is the cell's controller: it loads into the live lab.
    let text = v["model"].as_str().unwrap();
    assert_eq!(Model::from_json(text).unwrap().k, model.unwrap().k);
    let mut lab = Lab::new("walls", 2.0).ok().unwrap();
    lab.set_model_json(text).ok().unwrap();
    assert!(lab.advance(50));
    // A setting that cannot be trained is a row with its reason and no model; one the page does
    // not accept (limits, trial count) fails as a config error.
    let lqr = r#"{"type":"score","id":8,"config":{"scenario":"walls-spring","tau":10,"observables":40,"dilation":0.1,"samples":2000,"seed":1},"trials":2}"#;
    let v: Value = serde_json::from_str(&handle_request_with(lqr, &|| 0.0, &mut |_| {})).unwrap();
    assert_eq!(v["type"], "scored", "{v}");
    assert_eq!((v["row"]["lqr_ok"].as_bool(), v["model"].is_null()), (Some(false), true));
    assert_eq!(v["row"]["loss"], crate::search::FAILED_LOSS);
    assert!(v["row"]["error"].as_str().unwrap().contains("cannot reach"), "{v}");
    for (trials, what) in [("0", "use 1…1000"), ("5000", "use 1…1000")] {
        let t = format!(r#"{{"type":"score","id":9,"config":{cfg},"trials":{trials}}}"#);
        let v: Value = serde_json::from_str(&handle_request_with(&t, &|| 0.0, &mut |_| {})).unwrap();
        assert_eq!((v["type"].as_str(), v["stage"].as_str()), (Some("failed"), Some("config")), "{v}");
        assert!(v["message"].as_str().unwrap().contains(what), "{v}");
    }
    let big = r#"{"type":"score","id":10,"config":{"scenario":"walls","tau":2,"observables":61,"dilation":2,"samples":3000,"seed":1},"trials":2}"#;
    let v: Value = serde_json::from_str(&handle_request_with(big, &|| 0.0, &mut |_| {})).unwrap();
    assert!(v["message"].as_str().unwrap().contains("at most 60"), "{v}");
}

fn to_u8(c: [f32; 4]) -> [u8; 3] {
    [(c[0] * 255.0).round() as u8, (c[1] * 255.0).round() as u8, (c[2] * 255.0).round() as u8]
}

async fn check_render(force_webgl: bool, pal: Palette) {
    let params = Params::scenario(Scenario::Walls, 2.0);
    let z = [0.05, 0.0, 0.0, 0.0, 0.0];
    let state = SceneState {
        params,
        x: z[0],
        theta: z[1],
        f: 0.0,
        u: 0.0,
        contact: contact(&params, &z),
        trail: vec![],
        dragging: false,
        diverged: false,
    };
    // Large enough that the pole (1.4 cm) covers whole pixels: MSAA blends its edges.
    let (w, h) = (640u32, 360u32);
    let (px, view, backend) = render_offscreen_for_test(&state, &pal, w, h, force_webgl).await.unwrap();
    let theme = if pal == Palette::LIGHT { "light" } else { "dark" };
    console_log!("offscreen render on {backend}, {theme} palette");
    if force_webgl {
        assert_eq!(backend, "WebGL2");
    }
    let at = |wx: f32, wy: f32| {
        let (x, y) = view.to_pixel(glam::Vec2::new(wx, wy));
        let (x, y) = (x.round() as usize, y.round() as usize);
        let o = (y * w as usize + x) * 4;
        [px[o], px[o + 1], px[o + 2]]
    };
    let near = |got: [u8; 3], want: [f32; 4], what: &str| {
        let want = to_u8(want);
        let d = (0..3).map(|i| (got[i] as i32 - want[i] as i32).abs()).max().unwrap();
        assert!(d <= 3, "{backend}, {theme}: {what}: got {got:?}, want {want:?}");
    };
    near(at(0.45, 0.7), pal.sky, "sky");
    near(at(0.45, -0.1), pal.ground, "ground");
    near(at(0.05, 2.0 * scene::WHEEL_R + 0.5 * scene::CART_H), pal.cart, "cart");
    near(at(0.05, scene::PIVOT_Y + 0.25), pal.pole, "pole");
    near(at(0.05, scene::PIVOT_Y + 0.5), pal.tip, "tip");
    let pad_y = 0.5 * (scene::WALL_Y0 + scene::WALL_Y1);
    near(at(-0.2 - 0.5 * scene::WALL_THICK, pad_y), pal.wall, "left wall pad");
    near(at(0.2 + 0.5 * scene::WALL_THICK, pad_y), pal.wall, "right wall pad");
    near(at(-0.2 - 0.5 * scene::WALL_THICK, 0.2), pal.sky, "below the left pad (the walls stand at tip height)");
    near(at(0.0, 0.4), pal.sky, "between the walls");
}

#[wasm_bindgen_test]
async fn renderer_draws_a_known_scene() {
    check_render(false, Palette::DARK).await;
    check_render(false, Palette::LIGHT).await;
}

#[wasm_bindgen_test]
async fn renderer_draws_a_known_scene_on_webgl2() {
    check_render(true, Palette::DARK).await;
    check_render(true, Palette::LIGHT).await;
}

#[wasm_bindgen_test]
fn a_diverged_run_names_the_quantity_and_the_bound() {
    let mut lab = Lab::new("walls-spring", 2.0).ok().unwrap();
    assert!(lab.advance(3) && lab.divergence().is_empty() && lab.diverged_at().is_nan());
    // x one Euler step short of |x| < 1e4 m, moving outward (open loop: u = 0).
    lab.set_state(&[9999.99, 0.0, 5.0, 0.0, 0.0]).ok().unwrap();
    assert!(!lab.advance(5));
    assert!((lab.diverged_at() - 0.04).abs() < 1e-12, "{}", lab.diverged_at());
    assert_eq!(lab.divergence(), "x = 1.0000e4 m left the bound |x| < 1e4 m");
    // The run stays where it left off (the last state within bounds) until reset.
    assert_eq!(lab.state()[1], 9999.99);
    lab.set_state(&[0.0, 0.0, 0.0, 0.0, 2e9]).ok().unwrap();
    assert!(lab.divergence().is_empty(), "set_state starts a fresh run");
    assert!(!lab.advance(1));
    assert!(lab.divergence().starts_with("F = 1.9900e9 N left the bound |F| < 1e9 N"), "{}", lab.divergence());
    lab.reset(1);
    assert!(lab.divergence().is_empty() && lab.advance(10));
}

#[wasm_bindgen_test]
fn every_kmeans_build_equals_the_reference_in_wasm() {
    // The simd128 search (the page's build) and the portable one against the plain k-means, on the
    // pipeline's clustering input in 5-D (walls-spring) and 4-D (canonical, nox), and on
    // uniform data with fewer than three centres.
    use crate::kmeans::{kmeans_isa, reference, Isa, KMeansConfig};
    use crate::pipeline::{training_data, TrainConfig};
    use crate::rng::MatlabRng;
    assert!(Isa::available().contains(&Isa::Simd128), "the page's build has simd128");
    let mut cases = Vec::new();
    for (scenario, m) in [(Scenario::WallsSpring, 9), (Scenario::Canonical, 25)] {
        let cfg = TrainConfig::paper(scenario, 2.0, m, 1.1, 12_000, 3);
        let pairs = training_data(&cfg, &mut MatlabRng::new(3));
        let skip = usize::from(cfg.nox);
        cases.push((pairs.x_tp1.iter().flat_map(|z| z[skip..].to_vec()).collect::<Vec<f64>>(), 5 - skip, m));
    }
    let mut r = MatlabRng::new(5);
    let uniform: Vec<f64> = (0..4 * 6000).map(|_| r.uniform(-1.0, 1.0)).collect();
    cases.push((uniform.clone(), 4, 1));
    cases.push((uniform, 4, 2));
    // A lattice, 3⁴ points 60 times over: many points exactly as far from two centres, where
    // the packed search leaves the nearest in doubt and the exact search decides.
    let lattice: Vec<f64> = (0..60 * 81).flat_map(|i| (0..4).map(move |j| ((i % 81) / 3usize.pow(j)) as f64 % 3.0)).collect();
    let ties_before = crate::kmeans::PACKED_TIES.load(std::sync::atomic::Ordering::Relaxed);
    cases.push((lattice.clone(), 4, 2));
    cases.push((lattice, 4, 5));
    for (data, d, k) in cases {
        let cfg = KMeansConfig { k, max_iter: 100 };
        let plain = reference::kmeans(&data, d, &cfg, &mut MatlabRng::new(7)).unwrap();
        for isa in Isa::available() {
            let fast = kmeans_isa(&data, d, &cfg, &mut MatlabRng::new(7), isa).unwrap();
            assert_eq!(fast, plain, "d = {d}, k = {k}, {isa:?}");
        }
    }
    assert!(crate::kmeans::PACKED_TIES.load(std::sync::atomic::Ordering::Relaxed) > ties_before, "the lattice has ties");
}

#[wasm_bindgen_test]
fn every_fit_build_equals_the_portable_one_in_wasm() {
    // The simd128 lift and block update (the page's build) against the portable build, bit for
    // bit: CCK and DMDc, walls (M = 9, 50: long panels) and nox (M = 3).
    use crate::fit::accumulate_isa;
    use crate::kmeans::Isa;
    use crate::observables::Observables;
    use crate::pipeline::{centers, training_data, TrainConfig};
    use crate::rng::MatlabRng;
    assert!(Isa::available().contains(&Isa::Simd128), "the page's build has simd128");
    for (scenario, m) in [(Scenario::WallsSpring, 9), (Scenario::Canonical, 3), (Scenario::WallsSpring, 50)] {
        let cfg = TrainConfig::paper(scenario, 2.0, m, 1.1, 9_000, 5);
        let mut rng = MatlabRng::new(5);
        let pairs = training_data(&cfg, &mut rng);
        let km = centers(&cfg, &pairs, &mut rng).unwrap();
        let obs = Observables::new(cfg.kernel, cfg.dilation, cfg.nox, &km.rows()).unwrap();
        for with_u in [false, true] {
            let (r0, w0) = accumulate_isa(&obs, &pairs, with_u, Isa::Portable).factors();
            let (r1, w1) = accumulate_isa(&obs, &pairs, with_u, Isa::Simd128).factors();
            let bits = |m: &nalgebra::DMatrix<f64>| m.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&r1), bits(&r0), "{scenario:?}, M {m}, with_u {with_u}");
            assert_eq!(bits(&w1), bits(&w0), "{scenario:?}, M {m}, with_u {with_u}");
        }
    }
}

#[wasm_bindgen_test]
fn a_fit_split_with_a_helper_gives_the_whole_retrains_model() {
    // The worker protocol of a retrain whose fit is split with a helper worker (the helper's
    // requests run here too: its data are made the same way), against a plain retrain.
    let config = r#"{"scenario":"walls-spring","tau":2,"observables":9,"dilation":1.1,"samples":20000,"seed":4,"method":"cck"}"#;
    let call = |text: String| -> Value { serde_json::from_str(&handle_request_with(&text, &|| 0.0, &mut |_| {})).unwrap() };
    let whole = call(format!(r#"{{"type":"train","id":60,"fresh":true,"config":{config}}}"#));
    assert_eq!(whole["type"], "trained", "{whole}");
    let model = |v: &Value| Model::from_json(v["model"].as_str().unwrap()).unwrap();
    for helper in ["answers", "is silent", "answers nonsense", "answers another job's parts"] {
        let split = call(format!(r#"{{"type":"train","id":61,"fresh":true,"split":true,"config":{config}}}"#));
        assert_eq!(split["type"], "fit-split", "{split}");
        let (lo, hi) = (split["lo"].as_u64().unwrap(), split["hi"].as_u64().unwrap());
        assert!(0 < lo && lo < hi, "{split}");
        let parts: Option<Vec<f64>> = match helper {
            "answers" => {
                let _ = call(format!(r#"{{"type":"prepare","id":61,"config":{config}}}"#));
                let part = call(format!(r#"{{"type":"fit-part","id":61,"config":{config},"centres":{},"lo":{lo},"hi":{hi}}}"#, split["centres"]));
                assert_eq!(part["type"], "fit-parts", "{part}");
                assert_eq!(part["count"].as_u64().unwrap(), hi - lo);
                let flat = take_fit_parts();
                assert_eq!(crate::fit::StreamQr::many_from_flat(&flat).unwrap().len() as u64, hi - lo);
                assert!(take_fit_parts().is_empty(), "the parts are taken once");
                Some(flat)
            }
            "is silent" => None,
            // Well-formed streams of the wrong width and sample count (another job's parts).
            "answers another job's parts" => Some([2.0, 2.0, 7.0, 1.0, 0.0, 0.0, 1.0, 0.5, 0.25, 0.125, 1.0].repeat((hi - lo) as usize)),
            // A header that promises more numbers than follow.
            _ => Some(vec![1.0, 2.0, 3.0]),
        };
        assert_eq!(call(r#"{"type":"fit-local","id":61}"#.into())["type"], "fit-local-done");
        if let Some(p) = parts {
            give_fit_parts(p);
        }
        let done = call(r#"{"type":"fit-finish","id":61}"#.into());
        assert_eq!(done["type"], "trained", "{done}");
        assert_eq!(model(&done), model(&whole), "helper {helper}");
    }
    // A helper asked with centres that do not fit the settings is refused by name.
    let bad = call(format!(r#"{{"type":"fit-part","id":62,"config":{config},"centres":[[0,0,0,0,0]],"lo":0,"hi":1}}"#));
    assert_eq!(bad["type"], "failed", "{bad}");
    // A retrain in between gives the waiting split up (its data may be gone).
    assert_eq!(call(format!(r#"{{"type":"train","id":63,"split":true,"config":{config}}}"#))["type"], "fit-split");
    assert_eq!(call(format!(r#"{{"type":"train","id":64,"config":{config}}}"#))["type"], "trained");
    assert_eq!(call(r#"{"type":"fit-finish","id":63}"#.into())["type"], "failed");
    // A finish for a job that is not waiting is refused by name.
    let stale = call(r#"{"type":"fit-finish","id":61}"#.into());
    assert_eq!(stale["type"], "failed");
    assert!(stale["message"].as_str().unwrap().contains("no split retrain 61"), "{stale}");
}

/// The other side of a k-means split as a test sees it: gone at the first swap, or answering
/// values of the wrong length.
struct Broken(&'static str);

impl crate::kmeans::Partner for Broken {
    fn swap(&mut self, _mine: &[f64]) -> Result<Vec<f64>, String> {
        match self.0 {
            "gone" => Err("the other worker of the k-means split did not answer in time".into()),
            _ => Ok(vec![1.0, 2.0, 3.0]),
        }
    }
}

#[wasm_bindgen_test]
fn a_failed_kmeans_split_clusters_alone_and_gives_the_same_model() {
    // Both sides of a working split run in the browser end-to-end test (two workers); here the
    // protocol's failure paths, in one worker: the retrain falls back to its own k-means.
    use crate::web::{handle_request_split_with, runs_kmeans};
    let config = r#"{"scenario":"walls-spring","tau":2,"observables":9,"dilation":1.1,"samples":12000,"seed":5,"method":"cck"}"#;
    let call = |text: String, partner: Option<&mut dyn crate::kmeans::Partner>| -> Value {
        serde_json::from_str(&handle_request_split_with(&text, &|| 0.0, &mut |_| {}, partner)).unwrap()
    };
    let model = |v: &Value| Model::from_json(v["model"].as_str().unwrap()).unwrap();
    let whole = call(format!(r#"{{"type":"train","id":70,"fresh":true,"config":{config}}}"#), None);
    assert_eq!(whole["type"], "trained", "{whole}");
    assert!(whole.get("kmeans_split").is_none(), "no split asked: {whole}");
    for how in ["gone", "nonsense"] {
        let out = call(format!(r#"{{"type":"train","id":71,"fresh":true,"kmeans_split":true,"config":{config}}}"#), Some(&mut Broken(how)));
        assert_eq!(out["type"], "trained", "{out}");
        assert_eq!(out["kmeans_split"], "alone", "{out}");
        let why = out["kmeans_split_error"].as_str().unwrap();
        assert!(why.contains(if how == "gone" { "did not answer" } else { "the other side sent 3" }), "{why}");
        assert_eq!(model(&out), model(&whole), "partner {how}");
        // With the fit split as well, the worker learns of the failure before it waits for
        // the helper's half of the fit.
        let begun = call(format!(r#"{{"type":"train","id":72,"fresh":true,"split":true,"kmeans_split":true,"config":{config}}}"#), Some(&mut Broken(how)));
        assert_eq!(begun["type"], "fit-split", "{begun}");
        assert_eq!(begun["kmeans_split"], "alone", "{begun}");
        assert_eq!(call(r#"{"type":"fit-local","id":72}"#.into(), None)["type"], "fit-local-done");
        let done = call(r#"{"type":"fit-finish","id":72}"#.into(), None);
        assert_eq!(model(&done), model(&whole));
    }
    // An ε change keeps the centres: no k-means runs, so none splits.
    let eps = config.replace("1.1", "1.3");
    let req = format!(r#"{{"type":"train","id":73,"kmeans_split":true,"config":{eps}}}"#);
    assert!(!runs_kmeans(&req));
    assert!(runs_kmeans(&format!(r#"{{"type":"train","id":73,"fresh":true,"config":{eps}}}"#)));
    let out = call(req, Some(&mut Broken("gone")));
    assert_eq!(out["type"], "trained", "{out}");
    assert_eq!(out["reused"]["centres"], true, "{out}");
    assert!(out.get("kmeans_split").is_none(), "{out}");
    assert!(!runs_kmeans("{not json"));
    // The helper's side: named failures, without a partner or with one that is gone.
    let part = format!(r#"{{"type":"kmeans-part","id":74,"config":{config}}}"#);
    let none = call(part.clone(), None);
    assert_eq!((none["type"].as_str(), none["stage"].as_str()), (Some("failed"), Some("config")), "{none}");
    let gone = call(part, Some(&mut Broken("gone")));
    assert_eq!((gone["type"].as_str(), gone["stage"].as_str()), (Some("failed"), Some("centres")), "{gone}");
}

#[wasm_bindgen_test]
fn every_kmeans_scan_build_follows_its_definition_in_wasm() {
    // The simd128 candidate rebuild and dense due scan (k ≤ 64) and the portable ones.
    for isa in crate::kmeans::Isa::available() {
        crate::kmeans::check_scans(isa).unwrap();
    }
}

#[wasm_bindgen_test]
fn every_kmeans_search_build_finds_the_nearest_of_two_an_ulp_apart_in_wasm() {
    // The packed simd128 search where dropping the index bits makes two distances equal.
    for isa in crate::kmeans::Isa::available() {
        crate::kmeans::check_near_ties(isa).unwrap();
    }
}

#[wasm_bindgen_test]
fn the_coarse_kmeans_search_gives_the_exact_centres_and_bounds_that_hold_in_wasm() {
    // The f32 search of the page's build (simd128) and its plain-Rust twin.
    for isa in [crate::kmeans::Isa::Portable, crate::kmeans::Isa::Simd128] {
        crate::kmeans::check_coarse(isa).unwrap();
    }
}

#[wasm_bindgen_test]
fn the_vectorised_exponential_equals_the_scalar_one_in_wasm() {
    // exp_in_place's loop, which LLVM vectorises to simd128 (the lift's hot path), against exp,
    // bit for bit, over the RBF range and beyond, with an odd length (a scalar tail).
    let xs: Vec<f64> = (0..40_001).map(|i| -700.0 + 0.035 * i as f64).collect();
    let mut v = xs.clone();
    crate::math::exp_in_place(&mut v);
    for (x, e) in xs.iter().zip(&v) {
        assert_eq!(crate::math::exp(*x).to_bits(), e.to_bits(), "x = {x}");
    }
}

#[wasm_bindgen_test]
fn the_kmeans_subsample_setting_reaches_the_pipeline() {
    // The page's "k-means on the first … samples" field: the worker clusters the first S
    // samples only (the model records it), re-clusters when S changes but keeps the data, and
    // gives the model the pipeline gives with the same setting; below M it is refused.
    use crate::pipeline::{train, TrainConfig};
    let cfg = |ks: usize| {
        format!(r#"{{"scenario":"walls","tau":2,"observables":5,"dilation":1.1,"samples":6000,"seed":3,"method":"cck","kmeans_sample":{ks}}}"#)
    };
    let all = request(60, &cfg(0));
    assert_eq!(all["type"], "trained", "{all}");
    let sub = request(61, &cfg(1500));
    assert_eq!(sub["type"], "trained", "{sub}");
    assert_eq!((sub["reused"]["data"].as_bool(), sub["reused"]["centres"].as_bool()), (Some(true), Some(false)), "{sub}");
    let (m_all, m_sub) = (Model::from_json(all["model"].as_str().unwrap()).unwrap(), Model::from_json(sub["model"].as_str().unwrap()).unwrap());
    assert_eq!(m_all.training.as_ref().unwrap().kmeans_samples, 6000);
    assert_eq!(m_sub.training.as_ref().unwrap().kmeans_samples, 1500);
    assert_ne!(m_all.centers, m_sub.centers);
    let mut tc = TrainConfig::paper(Scenario::Walls, 2.0, 5, 1.1, 6000, 3);
    tc.kmeans_sample = 1500;
    let direct = train(&tc, &|| 0.0, &mut |_| {}).unwrap();
    assert_eq!(m_sub, Model::from_json(&direct.model.to_json()).unwrap());
    let bad = request(62, &cfg(3));
    assert_eq!((bad["type"].as_str(), bad["stage"].as_str()), (Some("failed"), Some("config")), "{bad}");
    assert!(bad["message"].as_str().unwrap().contains("cannot hold M = 5 centres"), "{bad}");
}

/// A setting larger than a worker can hold is refused before anything is allocated, in words
/// the page shows as they are: the need, the 4 GB a worker has, the N that fits.
#[wasm_bindgen_test]
fn a_setting_beyond_the_workers_memory_is_refused_with_its_need() {
    use crate::pipeline::{train, TrainConfig, TrainError};
    let cfg = TrainConfig::paper(Scenario::WallsSpring, 2.0, 9, 1.1, 100_000_000, 1);
    match train(&cfg, &|| 0.0, &mut |_| {}) {
        Err(TrainError::Memory(m)) => {
            assert!(m.contains("N = 100 000 000 samples with M = 9 would need 14.5 GB (training pairs 8.8 GB, k-means 5.7 GB)"), "{m}");
            assert!(m.contains("a page's worker can hold 4 GB at most") && m.contains("use at most N = "), "{m}");
            assert!(!m.contains("--max-memory"), "a command-line remedy in the page: {m}");
        }
        other => panic!("expected a memory refusal, got {:?}", other.map(|t| t.model.m())),
    }
}

/// Each retrained controller is checked on the true plant (docs/method.md §10–§11): at the
/// paper's settings it holds most starts; at ε = 0.1 and at T = 0.02, where the DARE is solved
/// ("LQR ok") but the live run diverges, it holds few. A loaded model gets the same check.
#[wasm_bindgen_test]
fn a_trained_reply_carries_the_closed_loop_health() {
    let cfg = |tau: f64, eps: f64| format!(r#"{{"scenario":"walls-spring","tau":{tau},"observables":9,"dilation":{eps},"samples":50000,"seed":1,"method":"cck"}}"#);
    let trials = crate::web::protocol::HEALTH_TRIALS as u64;
    let paper = request(60, &cfg(2.0, 1.1));
    assert_eq!(paper["type"], "trained", "{paper}");
    let h = &paper["health"];
    assert_eq!((h["trials"].as_u64(), h["seconds"].as_f64()), (Some(trials), Some(6.0)), "{h}");
    assert!(h["held"].as_u64().unwrap() >= trials * 3 / 4, "{h}");
    for (tau, eps) in [(2.0, 0.1), (0.02, 1.1)] {
        let v = request(61, &cfg(tau, eps));
        assert_eq!(v["type"], "trained", "T = {tau}, ε = {eps}: the DARE is solved: {v}");
        assert!(v["health"]["held"].as_u64().unwrap() <= trials / 4, "T = {tau}, ε = {eps}: {}", v["health"]);
    }
    let clock = js_sys::Function::new_no_args("return performance.now()");
    let loaded: Value = serde_json::from_str(&crate::web::worker::closed_loop_health(paper["model"].as_str().unwrap(), "walls-spring", "", &clock)).unwrap();
    assert_eq!((loaded["trials"].as_u64(), loaded["held"].as_u64()), (h["trials"].as_u64(), h["held"].as_u64()));
    let ms = (0..5).map(|_| {
        let v: Value = serde_json::from_str(&crate::web::worker::closed_loop_health(paper["model"].as_str().unwrap(), "walls-spring", "", &clock)).unwrap();
        v["ms"].as_f64().unwrap()
    });
    console_log!("closed-loop health at the paper's settings: best of 5 {} ms", ms.fold(f64::INFINITY, f64::min));
    let bad: Value = serde_json::from_str(&crate::web::worker::closed_loop_health("{", "walls-spring", "", &clock)).unwrap();
    assert!(bad["error"].is_string(), "{bad}");
    // Under another law: named in the reply; a law that is not allowed says why.
    let model = paper["model"].as_str().unwrap();
    let clipped: Value = serde_json::from_str(&crate::web::worker::closed_loop_health(model, "walls-spring", r#"{"controller":"lqr","u_max":2}"#, &clock)).unwrap();
    assert_eq!(clipped["law"], serde_json::json!({ "clipped-lqr": { "u_max": 2.0 } }), "{clipped}");
    for (law, why) in [(r#"{"controller":"lqr","f_max":2}"#, "needs the MPC"), (r#"{"controller":"mpc","horizon":900}"#, "horizon 900"), (r#"{"controller":"pid"}"#, "not a controller"), (r#"{"controller":"mpc","u_max":-1}"#, "finite number > 0")] {
        let v: Value = serde_json::from_str(&crate::web::worker::closed_loop_health(model, "walls-spring", law, &clock)).unwrap();
        assert!(v["error"].as_str().is_some_and(|e| e.contains(why)), "{law}: {v}");
    }
}

/// The lab's control law (src/web/law.rs): the laws it accepts, and a run under the MPC that
/// honours its bounds and counts its steps.
#[wasm_bindgen_test]
fn the_lab_runs_the_law_it_is_given() {
    use crate::mpc::{ControlLaw, MpcSettings};
    use crate::web::law::LiveLaw;
    let inf = f64::INFINITY;
    assert_eq!(LiveLaw::parse("lqr", 0, inf, inf), Ok(ControlLaw::Lqr));
    assert_eq!(LiveLaw::parse("lqr", 0, 5.0, f64::NAN), Ok(ControlLaw::ClippedLqr { u_max: 5.0 }));
    assert_eq!(LiveLaw::parse("mpc", 0, 3.0, 2.0), Ok(ControlLaw::Mpc(MpcSettings { horizon: 30, u_max: Some(3.0), f_max: Some(2.0) })));
    assert!(LiveLaw::parse("mpc", 201, inf, inf).unwrap_err().contains("horizon 201"));
    let model = include_str!("../../reference/models/cartpole_tors_walls__tau_2.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json");
    let mut lab = Lab::new("walls-spring", 2.0).ok().unwrap();
    lab.set_model_json(model).ok().unwrap();
    lab.set_control("mpc", 30, 3.0, 2.0).ok().unwrap();
    lab.set_state(&[0.1, 0.2, 0.0, 0.0, 0.0]).ok().unwrap();
    assert!(lab.advance(300));
    let s: Value = serde_json::from_str(&lab.control_status()).unwrap();
    assert_eq!((s["controller"].as_str(), s["running"].as_bool(), s["steps"].as_u64()), (Some("mpc"), Some(true), Some(300)), "{s}");
    assert!(s["qp_steps"].as_u64().unwrap() > 0, "{s}");
    let h = lab.history();
    assert!(h.chunks(crate::web::STRIDE).all(|r| r[6].abs() <= 3.0 && r[5].abs() <= 2.0 + 1e-9));
    let plan = lab.plan();
    assert_eq!(plan.len(), 30 * crate::web::PLAN_STRIDE);
    assert!(plan.chunks(crate::web::PLAN_STRIDE).all(|p| p.iter().all(|v| v.is_finite()) && p[0].abs() <= 3.0));
    // Back to the paper's LQR: no plan, and the counts restart with a new MPC.
    lab.set_control("lqr", 0, inf, inf).ok().unwrap();
    assert!(lab.plan().is_empty());
    lab.set_control("mpc", 30, 3.0, 2.0).ok().unwrap();
    let s: Value = serde_json::from_str(&lab.control_status()).unwrap();
    assert_eq!(s["steps"].as_u64(), Some(0));
}
