//! The shape of the code (ARCHITECTURE.md): no source file over 900 lines, and no circle in the
//! import graph between files — Rust paths (`crate::…`, `super::…`) in the library, in the `cck`
//! command and in xtask, and `import` in the page's JavaScript. A file's own `tests.rs` and its
//! test modules may reach anywhere; everything else points one way.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const MAX_LINES: usize = 900;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn files(dir: &Path, ext: &str, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if p.is_dir() {
            if name != "node_modules" && name != "pkg" && name != "target" {
                files(&p, ext, out);
            }
        } else if name.ends_with(ext) {
            out.push(p);
        }
    }
}

/// The text without comments (line comments, doc comments and block comments) and without
/// string literals' contents, so that a path in prose or in a message is not an import.
fn code_of(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let b = text.as_bytes();
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'/' && b.get(i + 1) == Some(&b'/') {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
            i += 2;
            while i + 1 < b.len() && !(b[i] == b'*' && b[i + 1] == b'/') {
                i += 1;
            }
            i += 2;
        } else if b[i] == b'"' {
            i += 1;
            while i < b.len() && b[i] != b'"' {
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
            i += 1;
            out.push_str("\"\"");
        } else {
            out.push(b[i] as char);
            i += 1;
        }
    }
    out
}

/// The circles of a directed graph (its strongly connected components of two or more nodes).
fn circles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    // Tarjan's algorithm, iteratively.
    let nodes: Vec<&String> = graph.keys().collect();
    let index_of: BTreeMap<&String, usize> = nodes.iter().enumerate().map(|(i, n)| (*n, i)).collect();
    let n = nodes.len();
    let (mut index, mut low, mut on) = (vec![usize::MAX; n], vec![0; n], vec![false; n]);
    let (mut stack, mut out, mut next) = (Vec::new(), Vec::new(), 0);
    for start in 0..n {
        if index[start] != usize::MAX {
            continue;
        }
        let mut work = vec![(start, 0usize)];
        while let Some(&mut (v, ref mut child)) = work.last_mut() {
            if *child == 0 && index[v] == usize::MAX {
                (index[v], low[v]) = (next, next);
                next += 1;
                stack.push(v);
                on[v] = true;
            }
            let succ: Vec<usize> = graph[nodes[v]].iter().filter_map(|w| index_of.get(w).copied()).collect();
            if *child < succ.len() {
                let w = succ[*child];
                *child += 1;
                if index[w] == usize::MAX {
                    work.push((w, 0));
                } else if on[w] {
                    low[v] = low[v].min(index[w]);
                }
                continue;
            }
            work.pop();
            if let Some(&(u, _)) = work.last() {
                low[u] = low[u].min(low[v]);
            }
            if low[v] == index[v] {
                let mut comp = Vec::new();
                while let Some(w) = stack.pop() {
                    on[w] = false;
                    comp.push(nodes[w].clone());
                    if w == v {
                        break;
                    }
                }
                if comp.len() > 1 {
                    comp.sort();
                    out.push(comp);
                }
            }
        }
    }
    out
}

/// The inline modules of a file's code (`mod name { … }`): their spans and names.
fn inline_modules(code: &str) -> Vec<(usize, usize, String)> {
    let b = code.as_bytes();
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(at) = code[from..].find("mod ").map(|i| i + from) {
        from = at + 4;
        if at > 0 && (b[at - 1].is_ascii_alphanumeric() || b[at - 1] == b'_') {
            continue;
        }
        let name: String = code[at + 4..].chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        let after = code[at + 4 + name.len()..].trim_start();
        if name.is_empty() || !after.starts_with('{') {
            continue;
        }
        let open = code.len() - after.len();
        let mut depth = 0usize;
        let mut end = code.len();
        for (i, &c) in b.iter().enumerate().skip(open) {
            if c == b'{' {
                depth += 1;
            } else if c == b'}' {
                depth -= 1;
                if depth == 0 {
                    end = i;
                    break;
                }
            }
        }
        out.push((open, end, name));
    }
    out
}

/// The import graph between the Rust files under `dir` (a crate root holding `lib.rs` or
/// `main.rs`): each `crate::a::b` or `super::…` path points at the file of its longest prefix
/// that is a module.
fn rust_graph(dir: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut list = Vec::new();
    files(dir, ".rs", &mut list);
    let rel: BTreeMap<String, String> = list
        .iter()
        .map(|p| (p.strip_prefix(dir).unwrap().to_string_lossy().replace('\\', "/"), std::fs::read_to_string(p).unwrap()))
        .collect();
    let module_of = |file: &str| -> Vec<String> {
        let mut parts: Vec<String> = file.trim_end_matches(".rs").split('/').map(String::from).collect();
        if matches!(parts.last().map(String::as_str), Some("mod" | "lib" | "main")) {
            parts.pop();
        }
        parts
    };
    let file_of = |parts: &[String]| -> String {
        for i in (1..=parts.len()).rev() {
            let stem = parts[..i].join("/");
            for f in [format!("{stem}.rs"), format!("{stem}/mod.rs")] {
                if rel.contains_key(&f) {
                    return f;
                }
            }
        }
        if rel.contains_key("lib.rs") { "lib.rs".into() } else { "main.rs".into() }
    };
    let mut graph = BTreeMap::new();
    for (file, text) in &rel {
        let mut out = BTreeSet::new();
        // Tests reach anywhere; the binaries under bin/ are crates of their own.
        if !file.ends_with("tests.rs") && !file.starts_with("bin/") {
            let code = code_of(text);
            let me = module_of(file);
            let bytes = code.as_bytes();
            // Paths from this module's own children (`mod name;` here, then `name::…`).
            let children: Vec<String> = code
                .lines()
                .filter_map(|l| {
                    let l = l.trim();
                    let rest = l.strip_prefix("pub(crate) mod ").or_else(|| l.strip_prefix("pub(super) mod ")).or_else(|| l.strip_prefix("pub mod ")).or_else(|| l.strip_prefix("mod "))?;
                    rest.strip_suffix(';').map(|n| format!("{n}::"))
                })
                .collect();
            let keywords: Vec<String> = ["crate::".to_string(), "super::".to_string()].into_iter().chain(children).collect();
            let inline = inline_modules(&code);
            for kw in keywords.iter().map(String::as_str) {
                let mut from = 0;
                while let Some(at) = code[from..].find(kw).map(|i| i + from) {
                    from = at + kw.len();
                    if at > 0 && (bytes[at - 1].is_ascii_alphanumeric() || bytes[at - 1] == b'_') {
                        continue;
                    }
                    let path: String = code[at..].chars().take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':').collect();
                    let mut segs: Vec<String> = path.split("::").filter(|s| !s.is_empty()).map(String::from).collect();
                    // `a::b` inside a longer path, and visibilities (`pub(in crate::m)`), are no imports.
                    if at > 0 && bytes[at - 1] == b':' || code[..at].ends_with("(in ") {
                        continue;
                    }
                    // Inside `mod name { … }` the paths are relative to that inline module; a
                    // test module may reach anywhere.
                    let around: Vec<&str> = inline.iter().filter(|(s, e, _)| *s < at && at < *e).map(|(_, _, n)| n.as_str()).collect();
                    if around.contains(&"tests") {
                        continue;
                    }
                    let here: Vec<String> = me.iter().cloned().chain(around.iter().map(|n| n.to_string())).collect();
                    let mut base: Vec<String> = Vec::new();
                    if kw != "crate::" && kw != "super::" {
                        base = here.clone();
                    } else if segs[0] == "super" {
                        base = here.clone();
                        while segs.first().map(String::as_str) == Some("super") {
                            base.pop();
                            segs.remove(0);
                        }
                    } else {
                        segs.remove(0);
                    }
                    base.extend(segs);
                    let target = file_of(&base);
                    if &target != file {
                        out.insert(target);
                    }
                }
            }
        }
        graph.insert(file.clone(), out);
    }
    graph
}

/// The `import … from './x.js'` graph of the page's modules.
fn js_graph(dir: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut list = Vec::new();
    files(dir, ".js", &mut list);
    let mut graph = BTreeMap::new();
    for p in &list {
        let text = std::fs::read_to_string(p).unwrap();
        let mut out = BTreeSet::new();
        for line in text.lines() {
            let l = line.trim_start();
            if !(l.starts_with("import ") || l.starts_with("export ")) {
                continue;
            }
            let Some(q) = l.rfind(" from ") else { continue };
            let spec = l[q + 6..].trim().trim_end_matches(';').trim_matches(|c| c == '\'' || c == '"');
            if spec.starts_with('.') {
                let target = p.parent().unwrap().join(spec);
                let norm = std::fs::canonicalize(&target).unwrap_or(target);
                out.insert(norm.to_string_lossy().into_owned());
            }
        }
        let me = std::fs::canonicalize(p).unwrap_or(p.clone());
        graph.insert(me.to_string_lossy().into_owned(), out);
    }
    graph
}

#[test]
fn no_circle_in_the_import_graph() {
    let r = root();
    for (what, graph) in [
        ("the library (src/)", rust_graph(&r.join("src"))),
        ("the cck command (src/bin/cck/)", rust_graph(&r.join("src/bin/cck"))),
        ("xtask (xtask/src/)", rust_graph(&r.join("xtask/src"))),
        ("the page (web/)", js_graph(&r.join("web"))),
    ] {
        assert!(graph.len() > 3, "{what}: no files found");
        let found = circles(&graph);
        assert!(found.is_empty(), "{what}: files that import each other in a circle: {found:?}");
    }
}

#[test]
fn the_circle_finder_finds_circles() {
    let g = |edges: &[(&str, &str)]| {
        let mut m: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for (a, b) in edges {
            m.entry(a.to_string()).or_default().insert(b.to_string());
            m.entry(b.to_string()).or_default();
        }
        m
    };
    assert!(circles(&g(&[("a", "b"), ("b", "c"), ("a", "c")])).is_empty());
    assert_eq!(circles(&g(&[("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")])), vec![vec!["a".to_string(), "b".into(), "c".into()]]);
    assert_eq!(code_of("use crate::a; // crate::b\nlet s = \"crate::c\"; /* super::d */"), "use crate::a; \nlet s = \"\"; ");
}

#[test]
fn no_source_file_over_900_lines() {
    let r = root();
    let mut list = Vec::new();
    for (dir, ext) in [("src", ".rs"), ("xtask/src", ".rs"), ("tests", ".rs"), ("benches", ".rs"), ("web", ".js"), ("tests/e2e", ".mjs"), ("shaders", ".wgsl")] {
        files(&r.join(dir), ext, &mut list);
    }
    let long: Vec<String> = list
        .iter()
        .filter_map(|p| {
            let n = std::fs::read_to_string(p).ok()?.lines().count();
            (n > MAX_LINES).then(|| format!("{} ({n} lines)", p.strip_prefix(&r).unwrap().display()))
        })
        .collect();
    assert!(long.is_empty(), "files over {MAX_LINES} lines: {long:?}");
}
