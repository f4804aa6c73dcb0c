//! `cargo xtask dist`: the static site in dist/, which any static host serves as it is
//! (GitHub Pages, an S3 bucket, `python3 -m http.server`), from any sub-path:
//!
//! - the lab (index.html), embed.html, the `<cck-lab>` element with what it loads (style.css,
//!   js/, pkg/ with the wasm of `cargo xtask build-web`: profile wasm-release, then wasm-opt -Oz)
//!   and the presets (models/);
//! - the companion book (book/ in the repository, built with mdBook into dist/book/);
//! - `.br` and `.gz` copies of every text file and the wasm, for hosts that serve precompressed
//!   files (nginx `gzip_static`/`brotli_static`, a CDN);
//! - `_headers` (COOP/COEP, CSP) for hosts that read one (Netlify, Cloudflare Pages). Without
//!   those headers the page is not cross-origin isolated and the retrain runs k-means in one
//!   worker, with the same model.
//!
//! `cargo xtask book` builds the book alone into dist/book/; `cargo xtask test-dist` builds
//! dist/ and runs tests/e2e/dist.mjs against it, served by python3's http.server.

use crate::setup::{apt_install, cargo_install_with, version_of};
use crate::exec::{root, run};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The mdBook release the book is built with (`cargo install mdbook --version …`).
pub const MDBOOK: &str = "0.5.4";

/// Files worth a precompressed copy (text and the wasm; images and fonts are compressed already).
const COMPRESSIBLE: &[&str] = &["html", "js", "mjs", "css", "wasm", "json", "svg", "txt", "map"];

/// Smaller files go out as they are: a compressed copy would save less than a packet.
const COMPRESS_MIN_BYTES: u64 = 1024;

/// The headers for hosts that read `_headers`. The lab's pages get the policy of their `<meta>`
/// tag (server.rs's CSP); mdBook's pages carry inline scripts and styles of their own, so the
/// book's policy allows those, and nothing from elsewhere.
fn headers_file() -> String {
    let book_csp = "default-src 'self'; script-src 'self' 'unsafe-inline' 'wasm-unsafe-eval'; worker-src 'self'; \
                    style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; font-src 'self' data:; connect-src 'self'";
    let lab = crate::server::CSP;
    format!(
        "# Headers for static hosts that read this file (Netlify, Cloudflare Pages). The site works without them;\n\
         # with COOP/COEP the page is cross-origin isolated, and the retrain may split k-means over two workers.\n\
         /*\n  Cross-Origin-Opener-Policy: same-origin\n  Cross-Origin-Embedder-Policy: require-corp\n  X-Content-Type-Options: nosniff\n\
         /\n  Content-Security-Policy: {lab}\n\
         /index.html\n  Content-Security-Policy: {lab}\n\
         /embed.html\n  Content-Security-Policy: {lab}\n\
         /js/*\n  Content-Security-Policy: {lab}\n\
         /book/*\n  Content-Security-Policy: {book_csp}\n"
    )
}

fn dist_dir() -> PathBuf {
    root().join("dist")
}

/// mdBook at the pinned version, installed with cargo when missing or another version.
fn mdbook() -> Result<(), String> {
    // `mdbook --version` prints "mdbook v0.5.4".
    let ok = version_of("mdbook").is_some_and(|v| v.trim().trim_start_matches("mdbook").trim().trim_start_matches('v') == MDBOOK);
    // The book builder alone (no live-reload server, no file watcher), unoptimised: it builds
    // in half a minute instead of several, and a book of ten pages still builds in a second.
    cargo_install_with("mdbook", MDBOOK, ok, &["--no-default-features", "--features", "search", "--debug"])
}

/// brotli and gzip on the command line (Debian's `brotli` and `gzip` packages when missing).
fn compressors() -> Result<(), String> {
    if version_of("gzip").is_none() {
        apt_install("gzip (the precompressed .gz copies)", &["gzip"], "gzip")?;
    }
    if version_of("brotli").is_none() {
        apt_install("brotli (the precompressed .br copies)", &["brotli"], "the brotli command-line tool (https://github.com/google/brotli)")?;
    }
    Ok(())
}

/// `cargo xtask book`: the book into dist/book/ (its labs load ../cck-lab.js, which
/// `cargo xtask dist` puts beside it).
pub fn book_only() -> Result<(), String> {
    build_book(&dist_dir().join("book"))?;
    eprintln!("xtask: the book is in dist/book/ (its labs need the rest of dist/: cargo xtask dist)");
    Ok(())
}

fn build_book(dest: &Path) -> Result<(), String> {
    mdbook()?;
    let dest_s = dest.to_str().ok_or("the dist path is not UTF-8")?;
    run("mdbook", &["build", "book", "--dest-dir", dest_s])?;
    // mdBook's 404 page sets <base href="/"> (its site-url), which breaks under a sub-path; a
    // host shows its own 404 page instead.
    let _ = std::fs::remove_file(dest.join("404.html"));
    // Only the site's root matters to GitHub Pages; dist/ has its own.
    let _ = std::fs::remove_file(dest.join(".nojekyll"));
    Ok(())
}

/// Copies the tree `src` into `dst`, leaving out dotfiles.
fn copy_tree(src: &Path, dst: &Path) -> Result<(), String> {
    std::fs::create_dir_all(dst).map_err(|e| format!("mkdir {}: {e}", dst.display()))?;
    let entries = std::fs::read_dir(src).map_err(|e| format!("cannot read {}: {e}", src.display()))?;
    for entry in entries {
        let entry = entry.map_err(|e| e.to_string())?;
        let name = entry.file_name();
        if name.to_string_lossy().starts_with('.') {
            continue;
        }
        let (from, to) = (entry.path(), dst.join(&name));
        if from.is_dir() {
            copy_tree(&from, &to)?;
        } else {
            std::fs::copy(&from, &to).map_err(|e| format!("copy {}: {e}", from.display()))?;
        }
    }
    Ok(())
}

fn files_under(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), String> {
    let entries = std::fs::read_dir(dir).map_err(|e| format!("cannot read {}: {e}", dir.display()))?;
    for entry in entries {
        let path = entry.map_err(|e| e.to_string())?.path();
        if path.is_dir() {
            files_under(&path, out)?;
        } else {
            out.push(path);
        }
    }
    Ok(())
}

fn ext(p: &Path) -> &str {
    p.extension().and_then(|e| e.to_str()).unwrap_or("")
}

fn size(p: &Path) -> u64 {
    std::fs::metadata(p).map(|m| m.len()).unwrap_or(0)
}

/// Every site-internal reference is relative: an attribute value or CSS url() that starts with
/// one "/" would leave the sub-path the site is served from.
fn check_relative(files: &[PathBuf], dist: &Path) -> Result<(), String> {
    let mut bad = Vec::new();
    for f in files.iter().filter(|f| matches!(ext(f), "html" | "css")) {
        let text = std::fs::read_to_string(f).map_err(|e| format!("{}: {e}", f.display()))?;
        for pat in ["src=\"/", "href=\"/", "src='/", "href='/", "url(/", "url(\"/", "url('/"] {
            for (i, _) in text.match_indices(pat) {
                if text[i + pat.len()..].starts_with('/') {
                    continue; // "//host/…": another site, not this one's root
                }
                let rel = f.strip_prefix(dist).unwrap_or(f).display().to_string();
                let line = text[..i].matches('\n').count() + 1;
                bad.push(format!("{rel}:{line}: {}", &text[i..(i + 40).min(text.len())].replace('\n', " ")));
            }
        }
    }
    if bad.is_empty() {
        Ok(())
    } else {
        Err(format!("dist/ has root-relative URLs, which break under a sub-path:\n  {}", bad.join("\n  ")))
    }
}

/// gzip -9 and brotli -q 11 copies (FILE.gz, FILE.br) beside each compressible file.
fn precompress(files: &[PathBuf]) -> Result<usize, String> {
    let targets: Vec<&PathBuf> = files
        .iter()
        .filter(|f| COMPRESSIBLE.contains(&ext(f)) && size(f) >= COMPRESS_MIN_BYTES)
        .collect();
    if targets.is_empty() {
        return Ok(0);
    }
    // -n: no name or time stamp in the .gz, so the same input gives the same bytes.
    for (cmd, args) in [("gzip", &["-9", "-n", "-k", "-f"][..]), ("brotli", &["-q", "11", "-k", "-f"][..])] {
        eprintln!("xtask: $ {cmd} {} ({} files in dist/)", args.join(" "), targets.len());
        let status = Command::new(cmd)
            .args(args)
            .args(&targets)
            .status()
            .map_err(|e| format!("cannot start '{cmd}': {e}"))?;
        if !status.success() {
            return Err(format!("'{cmd}' failed ({status})"));
        }
    }
    Ok(targets.len())
}

/// `cargo xtask dist`: writes dist/ (see the module's documentation).
pub fn dist() -> Result<(), String> {
    compressors()?;
    crate::web::build()?;
    let dist = dist_dir();
    if dist.exists() {
        std::fs::remove_dir_all(&dist).map_err(|e| format!("cannot remove the old {}: {e}", dist.display()))?;
    }
    copy_tree(&root().join("web"), &dist)?;
    build_book(&dist.join("book"))?;
    std::fs::write(dist.join("_headers"), headers_file()).map_err(|e| format!("dist/_headers: {e}"))?;
    // GitHub Pages: serve the tree as it is (no Jekyll, which would drop _headers).
    std::fs::write(dist.join(".nojekyll"), "").map_err(|e| format!("dist/.nojekyll: {e}"))?;

    let mut files = Vec::new();
    files_under(&dist, &mut files)?;
    check_relative(&files, &dist)?;
    for needed in ["index.html", "embed.html", "cck-lab.js", "pkg/cck_lab_bg.wasm", "book/index.html"] {
        if !dist.join(needed).is_file() {
            return Err(format!("dist/{needed} is missing after the build"));
        }
    }
    let compressed = precompress(&files)?;
    let wasm = dist.join("pkg/cck_lab_bg.wasm");
    let with = |suffix: &str| size(&PathBuf::from(format!("{}{suffix}", wasm.display())));
    let total: u64 = files.iter().map(|f| size(f)).sum();
    eprintln!(
        "xtask: dist/ written: {} files, {total} bytes before the {compressed} precompressed copies; \
         pkg/cck_lab_bg.wasm {} bytes, {} brotli, {} gzip",
        files.len(),
        with(""),
        with(".br"),
        with(".gz")
    );
    Ok(())
}

/// `cargo xtask test-dist` (and the last browser step of `cargo xtask test`): builds dist/ and
/// checks it in headless Chromium as a plain static server serves it (tests/e2e/dist.mjs).
pub fn test() -> Result<(), String> {
    let b = crate::setup::browser()?;
    if version_of("python3").is_none() {
        apt_install("python3 (the plain static server of the dist test)", &["python3"], "Python 3")?;
    }
    // dist() builds the web layer, which installs the npm packages (playwright-core) too.
    dist()?;
    eprintln!("xtask: $ node tests/e2e/dist.mjs");
    let t0 = std::time::Instant::now();
    let status = Command::new("node")
        .arg(root().join("tests/e2e/dist.mjs"))
        .env("DIST", dist_dir())
        .env("CHROMIUM", &b.chromium)
        .env("ARTIFACTS", root().join("tests/artifacts"))
        .current_dir(root())
        .status()
        .map_err(|e| format!("cannot start node: {e}"))?;
    if !status.success() {
        return Err(format!("tests/e2e/dist.mjs failed ({status})"));
    }
    eprintln!("xtask: the dist test passed in {:.0} s", t0.elapsed().as_secs_f64());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn root_relative_urls_are_refused_and_relative_ones_pass() {
        let dir = std::env::temp_dir().join(format!("xtask-dist-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let ok = dir.join("ok.html");
        std::fs::write(&ok, r#"<script src="cck-lab.js"></script><a href="../index.html">x</a><a href="//cdn.example/x">y</a><a href="https://example.org/">z</a>"#).unwrap();
        let css = dir.join("ok.css");
        std::fs::write(&css, "a { background: url(figures/x.svg) }").unwrap();
        assert!(check_relative(&[ok.clone(), css.clone()], &dir).is_ok());
        let bad = dir.join("bad.html");
        std::fs::write(&bad, "<p>\n<script src=\"/pkg/cck_lab.js\"></script>").unwrap();
        let err = check_relative(&[ok, css, bad], &dir).unwrap_err();
        assert!(err.contains("bad.html:2"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn headers_file_gives_the_lab_its_policy_and_the_book_its_own() {
        let h = headers_file();
        assert!(h.contains("/*\n  Cross-Origin-Opener-Policy: same-origin\n  Cross-Origin-Embedder-Policy: require-corp\n"));
        assert!(h.contains(&format!("/index.html\n  Content-Security-Policy: {}\n", crate::server::CSP)));
        assert!(h.contains("/book/*\n  Content-Security-Policy: default-src 'self'; script-src 'self' 'unsafe-inline'"));
    }
}
