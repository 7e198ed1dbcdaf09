//! The source tree's layout, read from the sources as text (no help from the compiler): no two
//! files import each other, directly or around a circle, and the top-level modules depend on one
//! another in one direction only, the order the README's "How it is built" gives.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The top-level modules, lowest first: each may use only those before it.
const ORDER: &[&str] =
    &["files", "setting", "mesh", "camera", "robot", "vision", "servo", "render", "scenario", "sim", "record", "jobs"];

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// The module path of a source file: `src/sim/run.rs` → [sim, run], `src/jobs/mod.rs` → [jobs].
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = rel.iter().map(|c| c.to_string_lossy().into_owned()).collect();
    if matches!(parts.last().map(String::as_str), Some("mod" | "lib" | "main")) {
        parts.pop();
    }
    parts
}

/// The code of a file without its comments and its test module.
fn code(text: &str) -> String {
    let text = text.split("#[cfg(test)]").next().unwrap_or("");
    text.lines().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n")
}

/// Every path `crate::a::b…` or `super::a…` in `code`, with the names of a brace group
/// (`use super::{a, b::c}`) each as a path of its own, relative to the crate root.
fn paths(code: &str, me: &[String]) -> Vec<Vec<String>> {
    let ident = |c: char| c.is_ascii_alphanumeric() || c == '_';
    let mut out = Vec::new();
    let bytes: Vec<char> = code.chars().collect();
    let mut i = 0;
    while i < bytes.len() {
        let rest: String = bytes[i..bytes.len().min(i + 7)].iter().collect();
        let start_ok = i == 0 || !ident(bytes[i - 1]) && bytes[i - 1] != ':';
        let head = if rest.starts_with("crate::") {
            Some((7, Vec::new()))
        } else if rest.starts_with("super::") {
            Some((7, me[..me.len().saturating_sub(1)].to_vec()))
        } else {
            None
        };
        let Some((skip, base)) = head.filter(|_| start_ok) else {
            i += 1;
            continue;
        };
        let mut j = i + skip;
        let mut path = base.clone();
        loop {
            let s = j;
            while j < bytes.len() && ident(bytes[j]) {
                j += 1;
            }
            if j > s {
                path.push(bytes[s..j].iter().collect());
            }
            if j + 1 < bytes.len() && bytes[j] == ':' && bytes[j + 1] == ':' {
                j += 2;
                if j < bytes.len() && bytes[j] == '{' {
                    let close = (j..bytes.len()).find(|&k| bytes[k] == '}').unwrap_or(bytes.len());
                    let group: String = bytes[j + 1..close].iter().collect();
                    for item in group.split(',') {
                        let first = item.trim().split("::").next().unwrap_or("").trim().to_string();
                        if !first.is_empty() && first != "self" {
                            let mut p = path.clone();
                            p.push(first);
                            out.push(p);
                        }
                    }
                    j = close;
                    break;
                }
                continue;
            }
            break;
        }
        out.push(path);
        i = j.max(i + 1);
    }
    out
}

#[test]
fn no_import_circle_and_modules_depend_one_way() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    files.retain(|f| !f.ends_with("main.rs"));
    let modules: BTreeMap<Vec<String>, PathBuf> = files.iter().map(|f| (module_of(&src, f), f.clone())).collect();
    let mut edges: BTreeMap<PathBuf, BTreeSet<PathBuf>> = BTreeMap::new();
    for f in &files {
        let me = module_of(&src, f);
        let text = code(&std::fs::read_to_string(f).unwrap());
        let mut targets: Vec<Vec<String>> = paths(&text, &me);
        // `pub use child::X` in a module file: the module depends on that child.
        for line in text.lines() {
            if let Some(rest) = line.trim().strip_prefix("pub use ") {
                let first = rest.split("::").next().unwrap_or("").to_string();
                let mut p = me.clone();
                p.push(first);
                targets.push(p);
            }
        }
        for t in targets {
            let found = (1..=t.len()).rev().find_map(|k| modules.get(&t[..k]));
            if let Some(target) = found.filter(|t| *t != f) {
                edges.entry(f.clone()).or_default().insert(target.clone());
            }
        }
    }
    // Circles: a file that reaches itself.
    let mut circles = Vec::new();
    for start in &files {
        let mut seen = BTreeSet::new();
        let mut stack: Vec<PathBuf> = edges.get(start).into_iter().flatten().cloned().collect();
        while let Some(n) = stack.pop() {
            if &n == start {
                circles.push(start.strip_prefix(&src).unwrap().display().to_string());
                break;
            }
            if seen.insert(n.clone()) {
                stack.extend(edges.get(&n).into_iter().flatten().cloned());
            }
        }
    }
    assert!(circles.is_empty(), "files on an import circle: {circles:?}");
    // Direction: a top-level module uses only those before it in ORDER.
    let top = |f: &Path| module_of(&src, f).first().cloned().unwrap_or_default();
    let rank = |m: &str| ORDER.iter().position(|o| *o == m);
    let mut wrong = Vec::new();
    for (from, tos) in &edges {
        for to in tos {
            let (a, b) = (top(from), top(to));
            if a == b || a.is_empty() || b.is_empty() {
                continue;
            }
            match (rank(&a), rank(&b)) {
                (Some(x), Some(y)) if y < x => {}
                _ => wrong.push(format!("{} uses {}", from.strip_prefix(&src).unwrap().display(), b)),
            }
        }
    }
    wrong.sort();
    wrong.dedup();
    assert!(wrong.is_empty(), "dependencies against the layout's direction: {wrong:?}");
    // The parser sees the dependencies there are: the loop uses the scenario, jobs use records.
    let uses = |a: &str, b: &str| edges.iter().any(|(f, t)| top(f) == a && t.iter().any(|t| top(t) == b));
    assert!(uses("sim", "scenario") && uses("jobs", "record") && uses("record", "sim") && uses("servo", "camera"));
}
