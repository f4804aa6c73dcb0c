//! `cargo xtask serve`: a small static file server for the browser app.

pub fn serve(_args: &[String]) -> Result<(), String> {
    Err("the browser app is not built yet (issue 3)".into())
}
