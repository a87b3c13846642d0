//! The module graph as ARCHITECTURE.md draws it: every `crate::` edge between the library's
//! top-level modules is in its edge table and every edge in the table is in the code, the graph
//! has no cycle, and no two files of one module import each other. Test code (after
//! `#[cfg(test)]`) may reach anywhere and is not counted.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

type Edges = BTreeSet<(String, String)>;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The library's code of a file: comments and everything from `#[cfg(test)]` on dropped.
fn library_code(p: &Path) -> String {
    let text = std::fs::read_to_string(p).unwrap();
    let text = text.split("#[cfg(test)]").next().unwrap_or("");
    text.lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n")
}

fn ident(s: &str) -> &str {
    let end = s
        .find(|c: char| !(c.is_alphanumeric() || c == '_'))
        .unwrap_or(s.len());
    &s[..end]
}

/// The first path segments after each `prefix` (`prefix{a, b::c}` gives a and b).
fn segments_after<'a>(code: &'a str, prefix: &str) -> Vec<&'a str> {
    let mut out = vec![];
    for (i, _) in code.match_indices(prefix) {
        let before = code[..i].chars().next_back();
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
            continue;
        }
        let rest = &code[i + prefix.len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let mut depth = 0;
            let mut start = true;
            for (j, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => start = true,
                    c if start && !c.is_whitespace() => {
                        out.push(ident(&group[j..]));
                        start = false;
                    }
                    _ => {}
                }
            }
        } else {
            out.push(ident(rest));
        }
    }
    out.into_iter().filter(|s| !s.is_empty()).collect()
}

/// (top-level module, file stem, sibling directory) of a library file.
fn place(src: &Path, p: &Path) -> (String, String, PathBuf) {
    let rel = p.strip_prefix(src).unwrap();
    let top = rel
        .components()
        .next()
        .unwrap()
        .as_os_str()
        .to_string_lossy();
    let top = top.trim_end_matches(".rs").to_string();
    let stem = p.file_stem().unwrap().to_string_lossy().to_string();
    (top, stem, p.parent().unwrap().to_path_buf())
}

fn code_graph() -> (Edges, Vec<String>) {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = vec![];
    rust_files(&src, &mut files);
    let mut edges = Edges::new();
    let mut files_in: BTreeMap<PathBuf, BTreeMap<String, BTreeSet<String>>> = BTreeMap::new();
    for p in &files {
        let rel = p.strip_prefix(&src).unwrap();
        // The binary (main.rs, cli/) is not part of the library's graph.
        if rel == Path::new("main.rs") || rel == Path::new("lib.rs") || rel.starts_with("cli") {
            continue;
        }
        let (top, stem, dir) = place(&src, p);
        let code = library_code(p);
        for m in segments_after(&code, "crate::") {
            if m != top {
                edges.insert((top.clone(), m.to_string()));
            }
        }
        if stem != "mod" {
            let siblings = files_in.entry(dir.clone()).or_default();
            let uses = siblings.entry(stem.clone()).or_default();
            for m in segments_after(&code, "super::") {
                uses.insert(m.to_string());
            }
            let own = format!("crate::{top}::");
            if dir.ends_with(&top) {
                for m in segments_after(&code, &own) {
                    uses.insert(m.to_string());
                }
            }
        }
    }
    let mut mutual = vec![];
    for (dir, files) in &files_in {
        for (a, uses) in files {
            for b in uses {
                if a < b && files.get(b).is_some_and(|u| u.contains(a)) {
                    mutual.push(format!("{}: {a} <-> {b}", dir.display()));
                }
            }
        }
    }
    (edges, mutual)
}

/// The edge table of ARCHITECTURE.md: `| \`m\` | \`a\`, \`b\` |` rows after "## Module edges".
fn drawn_graph() -> Edges {
    let doc =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("ARCHITECTURE.md"))
            .unwrap();
    let table = doc
        .split("## Module edges")
        .nth(1)
        .expect("ARCHITECTURE.md has a \"## Module edges\" section");
    let mut edges = Edges::new();
    for line in table.lines().skip_while(|l| !l.starts_with('|')) {
        if !line.starts_with('|') {
            break;
        }
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let (Some(from), Some(to)) = (cells.get(1), cells.get(2)) else {
            continue;
        };
        let name = |c: &str| c.trim().trim_matches('`').to_string();
        if !from.starts_with('`') {
            continue;
        }
        for t in to.split(',').filter(|t| t.contains('`')) {
            edges.insert((name(from), name(t)));
        }
    }
    edges
}

fn cycle(edges: &Edges) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        edges: &Edges,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|p| p == n) {
            return Some(path[i..].to_vec());
        }
        if done.contains(n) {
            return None;
        }
        path.push(n.to_string());
        for (_, to) in edges.iter().filter(|(f, _)| f == n) {
            if let Some(c) = visit(to, edges, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(n.to_string());
        None
    }
    let mut done = BTreeSet::new();
    edges
        .iter()
        .find_map(|(f, _)| visit(f, edges, &mut vec![], &mut done))
}

#[test]
fn the_module_edges_are_the_ones_architecture_md_draws() {
    let (code, _) = code_graph();
    let drawn = drawn_graph();
    let missing: Vec<_> = code.difference(&drawn).collect();
    let stale: Vec<_> = drawn.difference(&code).collect();
    assert!(
        missing.is_empty() && stale.is_empty(),
        "in the code but not in ARCHITECTURE.md: {missing:?}\nin ARCHITECTURE.md but not in the code: {stale:?}"
    );
}

#[test]
fn the_module_graph_has_no_cycle_and_no_two_files_import_each_other() {
    let (code, mutual) = code_graph();
    assert_eq!(cycle(&code), None, "a cycle among the top-level modules");
    assert!(
        mutual.is_empty(),
        "files that import each other: {mutual:?}"
    );
}

#[test]
fn the_scanner_reads_grouped_and_inline_paths() {
    let code =
        "use crate::{env::SimEnv, model};\nlet x = crate::rl::argmax(q);\nuse navrl_crate::x;";
    assert_eq!(segments_after(code, "crate::"), ["env", "model", "rl"]);
    let mut e = Edges::new();
    e.insert(("a".into(), "b".into()));
    e.insert(("b".into(), "a".into()));
    assert!(cycle(&e).is_some());
}
