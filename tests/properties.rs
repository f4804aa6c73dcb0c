//! Property tests over the allowed configuration space: every configuration gives either a
//! model whose numbers are all finite or a named error (never a panic), and a model saved and
//! loaded again is identical.

// A native test: `wasm-pack test` builds every test target for wasm32, where it is empty.
#![cfg(not(target_arch = "wasm32"))]

use cck_lab::fit::FitMethod;
use cck_lab::model::Model;
use cck_lab::pipeline::{train, TrainConfig};
use cck_lab::plant::Scenario;
use proptest::prelude::*;

fn scenario() -> impl Strategy<Value = Scenario> {
    prop_oneof![Just(Scenario::Canonical), Just(Scenario::Walls), Just(Scenario::WallsSpring)]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, .. ProptestConfig::default() })]

    #[test]
    fn every_configuration_gives_a_finite_model_or_a_named_error(
        s in scenario(),
        tau in 0.0101f64..12.0,
        m in 1usize..14,
        eps in 0.02f64..25.0,
        extra in 0usize..1500,
        seed in 0u32..1000,
        dmdc in any::<bool>(),
    ) {
        let mut cfg = TrainConfig::paper(s, tau, m, eps, 5 + m + extra, seed);
        if dmdc {
            cfg.method = FitMethod::Dmdc;
        }
        match train(&cfg, &|| 0.0, &mut |_| {}) {
            Ok(t) => {
                let mdl = &t.model;
                prop_assert!(mdl.a.iter().flatten().chain(&mdl.b).chain(&mdl.k).all(|v| v.is_finite()));
                prop_assert!(t.lqr.closed_loop_radius < 1.0);
                prop_assert!(mdl.validate().is_ok());
                let back = Model::from_json(&mdl.to_json()).unwrap();
                prop_assert_eq!(&back, mdl);
            }
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(msg.len() > 20, "unhelpful message: {msg}");
            }
        }
    }

    #[test]
    fn out_of_range_settings_are_refused_by_name(
        tau in -5.0f64..0.01,
        eps in -5.0f64..0.0,
    ) {
        let e = train(&TrainConfig::paper(Scenario::Walls, tau, 3, 1.0, 100, 1), &|| 0.0, &mut |_| {}).unwrap_err();
        prop_assert!(e.to_string().contains("T"), "{e}");
        let e = train(&TrainConfig::paper(Scenario::Walls, 2.0, 3, eps, 100, 1), &|| 0.0, &mut |_| {}).unwrap_err();
        prop_assert!(e.to_string().contains("ε"), "{e}");
    }

    #[test]
    fn model_json_round_trips_bit_for_bit(
        vals in prop::collection::vec(-1e6f64..1e6, 7 * 7 + 3 * 7),
        eps in 0.01f64..50.0,
        tau in 0.02f64..20.0,
    ) {
        let n = 7;
        let m = Model {
            format: cck_lab::model::FORMAT.into(),
            method: FitMethod::Cck,
            scenario: Some(Scenario::Walls),
            tau,
            dt: 0.01,
            kernel: Default::default(),
            epsilon: eps,
            nox: false,
            centered: eps > 25.0,
            state_scale: if eps > 40.0 { vec![0.5, 1.0, 2.0, 4.0, 8.0] } else { Vec::new() },
            centers: vec![vals[..5].to_vec(), vals[5..10].to_vec()],
            a: (0..n).map(|i| vals[i * n..(i + 1) * n].to_vec()).collect(),
            b: vals[49..56].to_vec(),
            k: vals[56..63].to_vec(),
            q_diag: vals[63..70].iter().map(|v| v.abs()).collect(),
            r: 1.0,
            training: None,
            diagnostics: None,
            source: None,
        };
        prop_assert_eq!(Model::from_json(&m.to_json()).unwrap(), m);
    }
}
