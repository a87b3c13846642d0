//! What can be wrong with a mesh file: every case names the file, none panics.

use std::path::PathBuf;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum MeshError {
    #[error("{}: cannot read: {source}", file.display())]
    Io {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {message}", file.display())]
    Parse { file: PathBuf, message: String },
    #[error("{}: {feature} is not supported", file.display())]
    Unsupported { file: PathBuf, feature: String },
    #[error("{}: the URI {uri:?} {why}; meshes read only files inside their env file's folder", file.display())]
    ForbiddenUri {
        file: PathBuf,
        uri: String,
        why: &'static str,
    },
    #[error("{}: vertex {index} is not finite ({value:?})", file.display())]
    NonFinite {
        file: PathBuf,
        index: usize,
        value: [f32; 3],
    },
    #[error("{}: {triangles} triangles exceed the limit of {limit} (library.max_mesh_triangles)", file.display())]
    TooLarge {
        file: PathBuf,
        triangles: usize,
        limit: usize,
    },
    #[error("{}: {what}", file.display())]
    OutOfRange { file: PathBuf, what: String },
    #[error("{}: not enough memory for its {triangles} triangles", file.display())]
    OutOfMemory { file: PathBuf, triangles: usize },
    #[error("{}: no triangle left ({dropped} degenerate or zero-area ones dropped)", file.display())]
    Empty { file: PathBuf, dropped: usize },
}
