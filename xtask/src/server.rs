//! A small std-only static HTTP server for the browser app: correct MIME types, a strict
//! Content-Security-Policy, and the cross-origin isolation headers the page's shared memory
//! needs. `cargo xtask serve` runs it in the foreground; the browser tests on a free port.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Component, Path, PathBuf};

/// The same policy is in the `<meta>` tag of index.html and embed.html.
pub const CSP: &str = "default-src 'self'; script-src 'self' 'wasm-unsafe-eval'; worker-src 'self'; \
                       style-src 'self'; img-src 'self' data: blob:; connect-src 'self'";

/// Binds a free port on 127.0.0.1 and serves `root` on a background thread; returns the port.
pub fn spawn_background(root: PathBuf) -> Result<u16, String> {
    let listener = TcpListener::bind(("127.0.0.1", 0)).map_err(|e| format!("cannot listen: {e}"))?;
    let port = listener.local_addr().map_err(|e| e.to_string())?.port();
    std::thread::spawn(move || run(listener, root));
    Ok(port)
}

/// Serves `root` on `listener` until the process ends, a thread a connection.
pub fn run(listener: TcpListener, root: PathBuf) {
    for stream in listener.incoming().flatten() {
        let root = root.clone();
        std::thread::spawn(move || {
            let _ = handle(stream, &root);
        });
    }
}

pub fn mime(path: &Path) -> &'static str {
    match path.extension().and_then(|e| e.to_str()).unwrap_or("") {
        "html" => "text/html; charset=utf-8",
        "js" | "mjs" => "text/javascript; charset=utf-8",
        "css" => "text/css; charset=utf-8",
        "wasm" => "application/wasm",
        "json" => "application/json",
        "png" => "image/png",
        "svg" => "image/svg+xml",
        "ico" => "image/x-icon",
        "txt" | "md" => "text/plain; charset=utf-8",
        _ => "application/octet-stream",
    }
}

/// Maps a request path to a file under root; None for anything that escapes it.
pub fn resolve(root: &Path, url_path: &str) -> Option<PathBuf> {
    let path = url_path.split(['?', '#']).next().unwrap_or("/");
    let mut out = root.to_path_buf();
    for c in Path::new(path.trim_start_matches('/')).components() {
        match c {
            Component::Normal(p) => out.push(p),
            Component::CurDir => {}
            _ => return None,
        }
    }
    if out.is_dir() {
        out.push("index.html");
    }
    Some(out)
}

fn handle(stream: TcpStream, root: &Path) -> std::io::Result<()> {
    stream.set_read_timeout(Some(std::time::Duration::from_secs(30)))?;
    let mut reader = BufReader::new(stream.try_clone()?);
    loop {
        let mut line = String::new();
        if reader.read_line(&mut line)? == 0 {
            return Ok(());
        }
        let mut parts = line.split_whitespace();
        let method = parts.next().unwrap_or("").to_string();
        let target = parts.next().unwrap_or("/").to_string();
        let mut keep_alive = true;
        let mut content_len = 0usize;
        loop {
            let mut h = String::new();
            if reader.read_line(&mut h)? == 0 || h == "\r\n" || h == "\n" {
                break;
            }
            let lower = h.to_ascii_lowercase();
            if lower.starts_with("connection:") && lower.contains("close") {
                keep_alive = false;
            }
            if let Some(v) = lower.strip_prefix("content-length:") {
                content_len = v.trim().parse().unwrap_or(0);
            }
        }
        if content_len > 0 {
            let mut sink = vec![0u8; content_len.min(1 << 20)];
            reader.read_exact(&mut sink)?;
        }
        let mut out = stream.try_clone()?;
        let (status, ctype, body) = if method != "GET" && method != "HEAD" {
            ("405 Method Not Allowed", "text/plain; charset=utf-8", b"method not allowed\n".to_vec())
        } else {
            match resolve(root, &target).and_then(|p| std::fs::read(&p).ok().map(|b| (p, b))) {
                Some((p, b)) => ("200 OK", mime(&p), b),
                None => ("404 Not Found", "text/plain; charset=utf-8", b"not found\n".to_vec()),
            }
        };
        let head = format!(
            "HTTP/1.1 {status}\r\nContent-Type: {ctype}\r\nContent-Length: {}\r\n\
             Content-Security-Policy: {CSP}\r\nX-Content-Type-Options: nosniff\r\n\
             Cross-Origin-Opener-Policy: same-origin\r\nCross-Origin-Embedder-Policy: require-corp\r\n\
             Cache-Control: no-cache\r\nConnection: {}\r\n\r\n",
            body.len(),
            if keep_alive { "keep-alive" } else { "close" }
        );
        out.write_all(head.as_bytes())?;
        if method != "HEAD" {
            out.write_all(&body)?;
        }
        out.flush()?;
        if !keep_alive {
            return Ok(());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A GET over TCP to a server on a free port: (status line, headers and body).
    fn get(port: u16, path: &str) -> String {
        let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
        write!(s, "GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").unwrap();
        let mut out = String::new();
        s.read_to_string(&mut out).unwrap();
        out
    }

    #[test]
    fn serves_files_under_its_root_with_the_policy_and_nothing_outside() {
        let root = std::env::temp_dir().join(format!("xtask-server-{}", std::process::id()));
        std::fs::create_dir_all(root.join("js")).unwrap();
        std::fs::write(root.join("index.html"), "<p>lab</p>").unwrap();
        std::fs::write(root.join("js/app.js"), "export {};").unwrap();
        let port = spawn_background(root.clone()).unwrap();

        let page = get(port, "/?preset=C");
        assert!(page.starts_with("HTTP/1.1 200 OK"), "{page}");
        assert!(page.contains("Content-Type: text/html; charset=utf-8") && page.contains(CSP), "{page}");
        assert!(page.contains("Cross-Origin-Embedder-Policy: require-corp") && page.ends_with("<p>lab</p>"), "{page}");
        assert!(get(port, "/js/app.js").contains("Content-Type: text/javascript; charset=utf-8"));
        assert!(get(port, "/../Cargo.toml").starts_with("HTTP/1.1 404"));
        assert!(get(port, "/missing.js").starts_with("HTTP/1.1 404"));
        assert_eq!(resolve(&root, "/a/../b"), None);
        assert_eq!(mime(Path::new("m.wasm")), "application/wasm");
        let _ = std::fs::remove_dir_all(&root);
    }
}
