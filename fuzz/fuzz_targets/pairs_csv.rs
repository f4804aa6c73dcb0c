//! Training-data CSVs (`cck fit --data FILE`): any bytes give pairs of finite numbers or an
//! error that names the line or column, never a panic.
#![no_main]

use cck_lab::data::read_pairs_csv;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    match read_pairs_csv(text) {
        Err(e) => assert!(!e.is_empty()),
        Ok(p) => {
            assert_eq!(p.x_t.len(), p.x_tp1.len());
            assert_eq!(p.x_t.len(), p.u.len());
            assert!(p.x_t.iter().chain(&p.x_tp1).flatten().all(|v| v.is_finite()));
            assert!(p.u.iter().all(|v| v.is_finite()));
        }
    }
});
