//! Where a mesh file may point: only at files inside its env file's folder. A scene found on the
//! internet is untrusted input; its URIs must not read `/etc/passwd` or reach the network.

use std::path::{Component, Path, PathBuf};

use super::error::MeshError;

/// The file `uri` names, relative to `dir`, if it stays inside `root` (the env file's folder).
/// `file` is the referring file, for the error.
pub fn resolve(root: &Path, dir: &Path, uri: &str, file: &Path) -> Result<PathBuf, MeshError> {
    let forbidden = |why| MeshError::ForbiddenUri {
        file: file.to_path_buf(),
        uri: uri.to_string(),
        why,
    };
    if uri.contains("://") || uri.starts_with("//") || has_scheme(uri) {
        return Err(forbidden("points to the network or another scheme"));
    }
    let decoded = percent_decode(uri).ok_or_else(|| forbidden("is not valid percent-encoding"))?;
    let rel = Path::new(&decoded);
    if rel.is_absolute() || rel.components().any(|c| matches!(c, Component::Prefix(_))) {
        return Err(forbidden("is an absolute path"));
    }
    let mut joined = dir.to_path_buf();
    for c in rel.components() {
        match c {
            // `pop` in the guard: a parent that exists is stepped up to, one that does not is refused.
            Component::ParentDir if !joined.pop() => {
                return Err(forbidden("leaves the folder"));
            }
            Component::Normal(p) => joined.push(p),
            _ => {}
        }
    }
    // Symbolic links may still lead out: compare the real paths where the file exists.
    let real_root = root.canonicalize().unwrap_or_else(|_| root.to_path_buf());
    let inside = match joined.canonicalize() {
        Ok(real) => real.starts_with(&real_root),
        Err(_) => lexically_inside(&joined, root),
    };
    if !inside {
        return Err(forbidden("leaves the folder"));
    }
    Ok(joined)
}

fn lexically_inside(path: &Path, root: &Path) -> bool {
    path.starts_with(root)
}

/// `c:` or `data:`-like prefixes (a letter, then letters, digits, `+-.`, then a colon).
fn has_scheme(uri: &str) -> bool {
    match uri.find(':') {
        Some(i) if i > 0 => {
            let s = &uri[..i];
            s.starts_with(|c: char| c.is_ascii_alphabetic())
                && s.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "+-.".contains(c))
        }
        _ => false,
    }
}

fn percent_decode(s: &str) -> Option<String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = s.get(i + 1..i + 3)?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_files_inside_the_folder_resolve() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("meshes");
        std::fs::create_dir(&dir).unwrap();
        let f = dir.join("room.gltf");
        assert_eq!(
            resolve(root.path(), &dir, "room%20a.bin", &f).unwrap(),
            dir.join("room a.bin")
        );
        assert_eq!(
            resolve(root.path(), &dir, "../tex/wall.png", &f).unwrap(),
            root.path().join("tex/wall.png")
        );
        for bad in [
            "../../etc/passwd",
            "/etc/passwd",
            "http://example.com/a.bin",
            "//host/share/a.bin",
            "file:a.bin",
        ] {
            let e = resolve(root.path(), &dir, bad, &f).unwrap_err();
            assert!(matches!(e, MeshError::ForbiddenUri { .. }), "{bad}: {e}");
            assert!(e.to_string().contains("room.gltf"), "{e}");
        }
    }
}
