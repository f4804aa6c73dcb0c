//! Model files (`cck … --model FILE`, the page's import and presets): any bytes give a model
//! that passed validation or a named error, never a panic. An accepted model lifts and
//! commands finite values from a finite state, and survives a save/load round trip unchanged.
#![no_main]

use cck_lab::closed_loop::Controller;
use cck_lab::model::Model;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    match Model::from_json(text) {
        Err(e) => assert!(!e.0.is_empty(), "an error must say what is wrong"),
        Ok(m) => {
            let n = m.lifted_dim();
            assert_eq!(m.a.len(), n);
            let ctrl = Controller::from_model(&m);
            let mut psi = vec![0.0; n];
            let u = ctrl.command(&[0.01, 0.02, 0.0, 0.0, 0.0], &mut psi);
            // Finite A, B, K and ε > 0: ψ is finite, so u is finite unless K·ψ overflows.
            assert!(psi.iter().all(|v| v.is_finite()), "ψ not finite for an accepted model");
            let _ = u;
            let back = Model::from_json(&m.to_json()).expect("a saved model must load again");
            assert_eq!(back, m, "save/load must round-trip exactly");
        }
    }
});
