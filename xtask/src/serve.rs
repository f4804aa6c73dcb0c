//! `cargo xtask serve`: builds the browser app (`web::build`) and serves `web/` on
//! http://127.0.0.1:PORT with the project's static server (`server`).

use std::net::TcpListener;

/// `cargo xtask serve [--port PORT]` (PORT also from the environment; default 8080).
pub fn serve(args: &[String]) -> Result<(), String> {
    let mut port: u16 = std::env::var("PORT")
        .ok()
        .and_then(|p| p.parse().ok())
        .unwrap_or(8080);
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--port" | "-p" => {
                port = it
                    .next()
                    .and_then(|p| p.parse().ok())
                    .ok_or("--port needs a number")?;
            }
            other => return Err(format!("unknown option '{other}' (usage: cargo xtask serve [--port PORT])")),
        }
    }
    crate::web::build()?;
    let root = crate::exec::root().join("web");
    let listener = TcpListener::bind(("127.0.0.1", port))
        .map_err(|e| format!("cannot listen on 127.0.0.1:{port}: {e}"))?;
    eprintln!("xtask: serving {} on http://127.0.0.1:{port}/ (Ctrl-C stops)", root.display());
    crate::server::run(listener, root);
    Ok(())
}

