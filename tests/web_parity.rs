//! The native core's numbers for the browser parity test (src/web/tests.rs runs the same case in
//! wasm and compares with tests/fixtures/web_parity.json). This test keeps the fixture current:
//! `CCK_UPDATE_FIXTURES=1 cargo test --release --test web_parity` rewrites it.

// A native test: `wasm-pack test` builds every test target for wasm32, where it is empty.
#![cfg(not(target_arch = "wasm32"))]

mod parity_case;

const FIXTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/web_parity.json");

#[test]
fn web_parity_fixture_is_the_native_output() {
    let now = parity_case::compute();
    if std::env::var("CCK_UPDATE_FIXTURES").is_ok_and(|v| v == "1") {
        std::fs::write(FIXTURE, serde_json::to_string_pretty(&now).unwrap() + "\n").unwrap();
    }
    let text = std::fs::read_to_string(FIXTURE).expect("tests/fixtures/web_parity.json");
    let stored: serde_json::Value = serde_json::from_str(&text).unwrap();
    parity_case::compare(&now, &stored, 0.0, "")
        .unwrap_or_else(|e| panic!("the fixture is out of date ({e}); rerun with CCK_UPDATE_FIXTURES=1"));
}
