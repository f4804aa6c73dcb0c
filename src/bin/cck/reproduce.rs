//! placeholder
use std::path::Path;
pub fn run(_o: &Path, _m: &Path) -> Result<(), String> { Err("x".into()) }
