//! The module graph as ARCHITECTURE.md draws it. Every `crate::` edge between the library's
//! top-level modules is in its edge table and every edge in the table is in the code; every
//! edge goes from a higher layer of its layers block to a lower one; and inside each folder
//! of modules the files' imports form no cycle of any length (a re-export in `mod.rs` is
//! followed to the file that defines the item). Only `#[cfg(test)] mod` blocks are left out:
//! test code may reach anywhere. The documents' size limits are held here too.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

type Edges = BTreeSet<(String, String)>;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    for e in entries {
        let p = e.expect("a directory entry").path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The code with comments, string and char literals blanked (so braces and paths in them
/// count for nothing), lines kept where they were.
fn strip(text: &str) -> String {
    let c: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    let blank = |out: &mut String, ch: char| out.push(if ch == '\n' { '\n' } else { ' ' });
    while i < c.len() {
        let next = c.get(i + 1).copied();
        if c[i] == '/' && next == Some('/') {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if c[i] == '/' && next == Some('*') {
            let mut depth = 0;
            while i < c.len() {
                if c[i] == '/' && c.get(i + 1) == Some(&'*') {
                    depth += 1;
                    i += 2;
                } else if c[i] == '*' && c.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    blank(&mut out, c[i]);
                    i += 1;
                }
            }
        } else if c[i] == 'r'
            && matches!(next, Some('"') | Some('#'))
            && !c[..i]
                .last()
                .is_some_and(|p| p.is_alphanumeric() || *p == '_')
        {
            // A raw string: r"..." or r#"..."#.
            let mut j = i + 1;
            let mut hashes = 0;
            while c.get(j) == Some(&'#') {
                hashes += 1;
                j += 1;
            }
            if c.get(j) != Some(&'"') {
                out.push(c[i]);
                i += 1;
                continue;
            }
            j += 1;
            loop {
                if j >= c.len() {
                    break;
                }
                if c[j] == '"' && (0..hashes).all(|h| c.get(j + 1 + h) == Some(&'#')) {
                    j += 1 + hashes;
                    break;
                }
                blank(&mut out, c[j]);
                j += 1;
            }
            out.push_str("\"\"");
            i = j;
        } else if c[i] == '"' {
            i += 1;
            while i < c.len() && c[i] != '"' {
                if c[i] == '\\' {
                    i += 1;
                }
                if i < c.len() {
                    blank(&mut out, c[i]);
                }
                i += 1;
            }
            out.push_str("\"\"");
            i += 1;
        } else if c[i] == '\'' && next == Some('\\') {
            // An escaped char literal: '\n', '\'', '\u{7b}'.
            i += 2;
            while i < c.len() && c[i] != '\'' {
                i += 1;
            }
            out.push_str("' '");
            i += 1;
        } else if c[i] == '\'' && c.get(i + 2) == Some(&'\'') {
            out.push_str("' '");
            i += 3;
        } else {
            out.push(c[i]);
            i += 1;
        }
    }
    out
}

/// The code without its `#[cfg(test)] mod name { ... }` blocks, and the names of the test
/// modules declared as files (`#[cfg(test)] mod name;`).
fn without_test_mods(code: &str) -> (String, Vec<String>) {
    let mut out = String::with_capacity(code.len());
    let mut files = vec![];
    let mut rest = code;
    while let Some(at) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..at]);
        let after = &rest[at + "#[cfg(test)]".len()..];
        // Other attributes may stand between the cfg and the item.
        let mut item = after.trim_start();
        while item.starts_with("#[") {
            let end = item.find(']').map_or(item.len(), |e| e + 1);
            item = item[end..].trim_start();
        }
        let module = item
            .strip_prefix("pub(crate) mod ")
            .or_else(|| item.strip_prefix("pub mod "))
            .or_else(|| item.strip_prefix("mod "));
        let Some(module) = module else {
            // A test-only item that is not a module is library code for this check.
            out.push_str("#[cfg(test)]");
            rest = after;
            continue;
        };
        let name = ident(module.trim_start());
        let tail = module.trim_start()[name.len()..].trim_start();
        if let Some(body) = tail.strip_prefix(';') {
            files.push(name.to_string());
            rest = body;
            continue;
        }
        let body = tail.strip_prefix('{').expect("a test module opens a block");
        let mut depth = 1;
        let mut end = body.len();
        for (j, ch) in body.char_indices() {
            match ch {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        end = j + 1;
                        break;
                    }
                }
                _ => {}
            }
        }
        assert_eq!(depth, 0, "a test module's block never closes");
        // Keep the line count, so nothing after it moves.
        let skipped = &rest[at..rest.len() - body.len() + end];
        out.extend(skipped.chars().filter(|&ch| ch == '\n'));
        rest = &body[end..];
    }
    out.push_str(rest);
    (out, files)
}

fn ident(s: &str) -> &str {
    let end = s
        .find(|c: char| !(c.is_alphanumeric() || c == '_'))
        .unwrap_or(s.len());
    &s[..end]
}

/// Every path that starts with `prefix`, as its segments (`prefix{a::b, c}` gives [a, b] and
/// [c]; a glob or `self` ends a path).
fn paths_after(code: &str, prefix: &str) -> Vec<Vec<String>> {
    let mut out = vec![];
    for (i, _) in code.match_indices(prefix) {
        let before = code[..i].chars().next_back();
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
            continue;
        }
        read_path(&code[i + prefix.len()..], &[], &mut out);
    }
    out
}

/// The paths a `use` tree names, from its start (after `crate::` or `use `).
fn read_path(s: &str, base: &[String], out: &mut Vec<Vec<String>>) {
    let mut segs = base.to_vec();
    let mut s = s.trim_start();
    loop {
        if let Some(group) = s.strip_prefix('{') {
            let mut depth = 0;
            let mut start = 0;
            for (j, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => {
                        read_path(&group[start..j], &segs, out);
                        return;
                    }
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        read_path(&group[start..j], &segs, out);
                        start = j + 1;
                    }
                    _ => {}
                }
            }
            return;
        }
        let id = ident(s);
        if id.is_empty() || id == "self" {
            break;
        }
        segs.push(id.to_string());
        let after = s[id.len()..].trim_start();
        match after.strip_prefix("::") {
            Some(more) => s = more.trim_start(),
            None => {
                // `a::B as C`: the alias rides as a last segment `as C`.
                if let Some(alias) = after.strip_prefix("as ") {
                    segs.push(format!("as {}", ident(alias.trim_start())));
                }
                break;
            }
        }
    }
    if !segs.is_empty() {
        out.push(segs);
    }
}

/// One library file: its module path (`["model", "kernels", "acting"]`; a `mod.rs` is its
/// folder's module) and its code without test modules.
struct File {
    module: Vec<String>,
    is_mod: bool,
    code: String,
}

fn library_files(src: &Path) -> Vec<File> {
    let mut paths = vec![];
    rust_files(src, &mut paths);
    let mut files = vec![];
    let mut test_files = BTreeSet::new();
    for p in &paths {
        let rel = p.strip_prefix(src).expect("under src");
        let mut module: Vec<String> = rel
            .components()
            .map(|c| {
                c.as_os_str()
                    .to_string_lossy()
                    .trim_end_matches(".rs")
                    .to_string()
            })
            .collect();
        let is_mod = module.last().is_some_and(|m| m == "mod");
        if is_mod || module == ["lib"] || module == ["main"] {
            module.pop();
        }
        let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let (code, tests) = without_test_mods(&strip(&text));
        for t in tests {
            // `mod t;` in a/b.rs is a/b/t.rs, in a/mod.rs a/t.rs: the module's child either way.
            let mut m = module.clone();
            m.push(t);
            test_files.insert(m);
        }
        files.push(File {
            module,
            is_mod,
            code,
        });
    }
    files.retain(|f| !test_files.contains(&f.module));
    files
}

/// The module a path of a file's code names, made absolute: `crate::a::b`, or `super::b`
/// from the file's own module.
fn absolute(file: &File) -> Vec<Vec<String>> {
    let code = &file.code;
    let mut out: Vec<Vec<String>> = paths_after(code, "crate::");
    // `super::` is the parent of the file's module (a mod.rs is its folder's module).
    let parent: Vec<String> = file.module[..file.module.len().saturating_sub(1)].to_vec();
    for p in paths_after(code, "super::") {
        let mut base = parent.clone();
        let mut p = p;
        while p.first().is_some_and(|s| s == "super") {
            base.pop();
            p.remove(0);
        }
        base.extend(p);
        out.push(base);
    }
    out
}

/// What `pub use` lines re-export, in any file: (the file's module, the name it exports) ->
/// the absolute path of what it names.
type Exports = BTreeMap<(Vec<String>, String), Vec<String>>;

fn re_exports(files: &[File]) -> Exports {
    let mut out = Exports::new();
    for f in files {
        for line in f.code.split(';') {
            let line = line.trim();
            let Some(rest) = ["pub use ", "pub(crate) use ", "pub(super) use "]
                .iter()
                .find_map(|p| line.strip_prefix(p))
            else {
                continue;
            };
            let mut paths = vec![];
            read_path(rest, &[], &mut paths);
            for mut p in paths {
                let name = match p.last().and_then(|l| l.strip_prefix("as ")) {
                    Some(alias) => {
                        let alias = alias.to_string();
                        p.pop();
                        alias
                    }
                    None => p.last().cloned().unwrap_or_default(),
                };
                // Relative to the file's module (`self::`, a child), its parent (`super::`)
                // or the crate (`crate::`).
                let mut base = match p.first().map(String::as_str) {
                    Some("crate") => vec![],
                    Some("super") => f.module[..f.module.len().saturating_sub(1)].to_vec(),
                    _ => f.module.clone(),
                };
                let skip = usize::from(matches!(
                    p.first().map(String::as_str),
                    Some("crate" | "super" | "self")
                ));
                base.extend(p.into_iter().skip(skip));
                out.insert((f.module.clone(), name), base);
            }
        }
    }
    out
}

/// The path with every re-export on the way followed to the module that defines the item.
fn resolve(
    mut path: Vec<String>,
    exports: &Exports,
    modules: &BTreeSet<Vec<String>>,
) -> Vec<String> {
    for _ in 0..8 {
        let Some(k) = (1..path.len())
            .rev()
            .find(|&k| modules.contains(&path[..k]))
        else {
            break;
        };
        match exports.get(&(path[..k].to_vec(), path[k].clone())) {
            Some(target) if *target != path[..=k] => {
                let mut next = target.clone();
                next.extend(path[k + 1..].iter().cloned());
                path = next;
            }
            _ => break,
        }
    }
    path
}

/// The top-level modules' edges, and each folder's edges between its files and subfolders
/// (folder -> (file or subfolder, file or subfolder)): a file deep in a subfolder counts, in
/// each folder above it, as that folder's child that holds it.
fn graphs(src: &Path) -> (Edges, BTreeMap<Vec<String>, Edges>) {
    graphs_of(&library_files(src))
}

fn graphs_of(files: &[File]) -> (Edges, BTreeMap<Vec<String>, Edges>) {
    let exports = re_exports(files);
    let mut top = Edges::new();
    let mut within: BTreeMap<Vec<String>, Edges> = BTreeMap::new();
    let modules: BTreeSet<Vec<String>> = files.iter().map(|f| f.module.clone()).collect();
    for f in files {
        // The binary (main.rs, cli/) is not part of the library's graph.
        if f.module.is_empty() || f.module[0] == "cli" {
            continue;
        }
        // The folder the file lies in (a mod.rs is its folder's module).
        let dir: &[String] = if f.is_mod {
            &f.module
        } else {
            &f.module[..f.module.len() - 1]
        };
        for path in absolute(f) {
            if path[0] != f.module[0] {
                top.insert((f.module[0].clone(), path[0].clone()));
            }
            let path = resolve(path, &exports, &modules);
            for depth in 1..=dir.len() {
                // A folder's mod.rs re-exports its children: not an edge of its own folder.
                if f.is_mod && depth == dir.len() {
                    continue;
                }
                let folder = &dir[..depth];
                if path.len() <= depth || path[..depth] != *folder {
                    continue;
                }
                let me = if depth == dir.len() {
                    f.module.last().expect("a file's own name")
                } else {
                    &dir[depth]
                };
                let seg = &path[depth];
                let mut child = folder.to_vec();
                child.push(seg.clone());
                if modules.contains(&child) && seg != me {
                    within
                        .entry(folder.to_vec())
                        .or_default()
                        .insert((me.clone(), seg.clone()));
                }
            }
        }
    }
    (top, within)
}

fn architecture_md() -> String {
    std::fs::read_to_string(root().join("ARCHITECTURE.md")).expect("ARCHITECTURE.md")
}

/// The edge table of ARCHITECTURE.md: `| \`m\` | \`a\`, \`b\` |` rows after "## Module edges".
fn drawn_graph(doc: &str) -> Edges {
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

/// The layers block: lines `N  a b c   what they are`, module names up to a run of spaces.
fn layers(doc: &str) -> BTreeMap<String, u32> {
    let block = doc
        .split("Layers;")
        .nth(1)
        .and_then(|s| s.split("```").nth(1))
        .expect("ARCHITECTURE.md has a layers block after \"Layers;\"");
    let mut out = BTreeMap::new();
    for line in block.lines().filter(|l| !l.trim().is_empty()) {
        let (n, rest) = line
            .trim()
            .split_once(' ')
            .unwrap_or_else(|| panic!("a layer line: {line:?}"));
        let n: u32 = n
            .parse()
            .unwrap_or_else(|_| panic!("a layer number: {line:?}"));
        let names = rest.trim_start().split("  ").next().unwrap_or("");
        for m in names.split_whitespace() {
            assert!(out.insert(m.to_string(), n).is_none(), "{m} in two layers");
        }
    }
    out
}

/// Edges that do not go from a higher layer to a lower one, and modules with no layer.
fn layer_breaks(edges: &Edges, layer: &BTreeMap<String, u32>) -> Vec<String> {
    let mut out = vec![];
    for (a, b) in edges {
        match (layer.get(a), layer.get(b)) {
            (Some(la), Some(lb)) if la > lb => {}
            (Some(la), Some(lb)) => out.push(format!("{a} (layer {la}) -> {b} (layer {lb})")),
            _ => out.push(format!("{a} -> {b}: a module without a layer")),
        }
    }
    out
}

fn cycle(edges: &Edges) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        edges: &Edges,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|p| p == n) {
            let mut c = path[i..].to_vec();
            c.push(n.to_string());
            return Some(c);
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

/// Every library source folder of the workspace: navrl's and its own crates'.
fn source_roots() -> Vec<PathBuf> {
    let mut roots = vec![root().join("src")];
    if let Ok(crates) = std::fs::read_dir(root().join("crates")) {
        let mut more: Vec<PathBuf> = crates
            .flatten()
            .map(|e| e.path().join("src"))
            .filter(|p| p.is_dir())
            .collect();
        more.sort();
        roots.extend(more);
    }
    roots
}

#[test]
fn the_module_edges_are_the_ones_architecture_md_draws() {
    let (code, _) = graphs(&root().join("src"));
    let drawn = drawn_graph(&architecture_md());
    let missing: Vec<_> = code.difference(&drawn).collect();
    let stale: Vec<_> = drawn.difference(&code).collect();
    assert!(
        missing.is_empty() && stale.is_empty(),
        "in the code but not in ARCHITECTURE.md: {missing:?}\nin ARCHITECTURE.md but not in the code: {stale:?}"
    );
}

#[test]
fn every_module_edge_goes_down_the_layers() {
    let doc = architecture_md();
    let (code, _) = graphs(&root().join("src"));
    let breaks = layer_breaks(&code, &layers(&doc));
    assert!(breaks.is_empty(), "edges against the layers: {breaks:#?}");
}

#[test]
fn no_files_of_a_folder_import_each_other_in_a_cycle() {
    for src in source_roots() {
        let (top, within) = graphs(&src);
        assert_eq!(
            cycle(&top),
            None,
            "{}: a cycle among top-level modules",
            src.display()
        );
        for (folder, edges) in &within {
            assert_eq!(
                cycle(edges),
                None,
                "{}: a cycle among the files of {}",
                src.display(),
                folder.join("::")
            );
        }
    }
}

#[test]
fn the_documents_stay_within_their_limits() {
    for (doc, limit) in [("README.md", 15_000), ("ARCHITECTURE.md", 10_000)] {
        let text = std::fs::read_to_string(root().join(doc)).expect(doc);
        let n = text.chars().count();
        assert!(
            n <= limit,
            "{doc} has {n} characters, over its limit of {limit}"
        );
    }
}

#[test]
fn the_scanner_reads_paths_skips_only_test_modules_and_finds_long_cycles() {
    let code = strip(
        "use crate::{env::SimEnv, model};\nlet x = crate::rl::argmax(q); // crate::fly\n\
         let s = \"crate::pipeline {\"; let c = '{';\nuse navrl_crate::x;\n\
         #[cfg(test)]\nmod tests { fn f() { crate::store::x(); } }\n\
         #[cfg(test)]\nfn helper() { crate::eval::y(); }\nuse crate::phase::Z;",
    );
    let (code, _) = without_test_mods(&code);
    let firsts: Vec<String> = paths_after(&code, "crate::")
        .into_iter()
        .map(|p| p[0].clone())
        .collect();
    assert_eq!(firsts, ["env", "model", "rl", "eval", "phase"]);
    assert_eq!(
        paths_after("use super::{a::B, c::{D, e::F}};", "super::"),
        [vec!["a", "B"], vec!["c", "D"], vec!["c", "e", "F"]]
    );
    let mut e = Edges::new();
    for (a, b) in [("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")] {
        e.insert((a.into(), b.into()));
    }
    assert_eq!(
        cycle(&e).expect("a three-cycle").len(),
        4,
        "a -> b -> c -> a"
    );
    // A re-export followed through two files, an alias, and a subfolder as one node.
    let file = |m: &[&str], is_mod: bool, code: &str| File {
        module: m.iter().map(|s| s.to_string()).collect(),
        is_mod,
        code: code.to_string(),
    };
    let files = [
        file(
            &["m"],
            true,
            "pub use a::Thing as Renamed; pub use b::Other;",
        ),
        file(&["m", "a"], false, "pub use super::c::Thing;"),
        file(&["m", "b"], false, "use crate::m::Renamed;"),
        file(&["m", "c"], false, "use crate::m::sub::Deep;"),
        file(&["m", "sub"], true, "pub use deep::Deep;"),
        file(&["m", "sub", "deep"], false, "use crate::m::Other;"),
    ];
    let exports = re_exports(&files);
    let modules: BTreeSet<Vec<String>> = files.iter().map(|f| f.module.clone()).collect();
    let path = |p: &[&str]| p.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    assert_eq!(
        resolve(path(&["m", "Renamed"]), &exports, &modules),
        path(&["m", "c", "Thing"])
    );
    // deep (in sub) -> b through m's re-export, b -> c through a's (an alias), c -> sub:
    // a cycle among m's children, a subfolder one of them.
    let (_, within) = graphs_of(&files);
    let mut found = within
        .get(&path(&["m"]))
        .and_then(cycle)
        .unwrap_or_else(|| panic!("no cycle in {within:?}"));
    found.sort();
    found.dedup();
    assert_eq!(found, path(&["b", "c", "sub"]), "{within:?}");

    let layer: BTreeMap<String, u32> = [("low".to_string(), 0), ("high".to_string(), 1)].into();
    let mut up = Edges::new();
    up.insert(("low".into(), "high".into()));
    up.insert(("high".into(), "low".into()));
    assert_eq!(
        layer_breaks(&up, &layer).len(),
        1,
        "only low -> high breaks"
    );
}
