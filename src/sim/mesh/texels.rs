//! A mesh part's base-colour image (PNG or JPEG), decoded under size limits and resampled to
//! `IMAGE_SIZE`^2 texels: a file from outside must not make the decoder allocate without bound,
//! and one size lets a single GPU texture array hold every world's images.

use std::path::Path;
use std::sync::Arc;

use image::imageops::FilterType;
use image::{ImageFormat, ImageReader, Limits, RgbaImage};

use super::error::MeshError;
use crate::sim::IMAGE_SIZE;

/// Images wider or taller than this are refused before they are decoded.
pub const MAX_SIDE: u32 = 16_384;
/// What the decoder may allocate for one image: 4096 x 4096 RGBA8 and its working memory, so
/// that a file's header cannot make navrl hold gigabytes.
const MAX_ALLOC: u64 = 128 << 20;

/// RGBA8 texels, `IMAGE_SIZE`^2, row 0 at the image's top (glTF's v = 0).
pub type Texels = Arc<[[u8; 4]]>;

/// The texels of the encoded image `bytes`, which `file` names as `what` (for the error).
pub fn decode(bytes: &[u8], file: &Path, what: &str) -> Result<Texels, MeshError> {
    let bad = |message: String| MeshError::Parse {
        file: file.to_path_buf(),
        message: format!("{what}: {message}"),
    };
    let mut reader = ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| bad(format!("cannot read the image: {e}")))?;
    match reader.format() {
        Some(ImageFormat::Png | ImageFormat::Jpeg) => {}
        Some(other) => {
            return Err(MeshError::Unsupported {
                file: file.to_path_buf(),
                feature: format!("{what}: {other:?} images (navrl reads PNG and JPEG)"),
            })
        }
        None => return Err(bad("not a PNG or JPEG image".into())),
    }
    let mut limits = Limits::default();
    limits.max_image_width = Some(MAX_SIDE);
    limits.max_image_height = Some(MAX_SIDE);
    limits.max_alloc = Some(MAX_ALLOC);
    reader.limits(limits);
    let img = reader
        .decode()
        .map_err(|e| bad(format!("cannot decode the image: {e}")))?
        .into_rgba8();
    Ok(resample(&img))
}

/// `img` at `IMAGE_SIZE`^2: nearest texels where it is not larger (a 64-texel pool texture
/// comes back exactly, each texel four times), a triangle filter where it is.
fn resample(img: &RgbaImage) -> Texels {
    let (w, h) = img.dimensions();
    let n = IMAGE_SIZE as u32;
    let out: Vec<[u8; 4]> = if w <= n && h <= n {
        (0..n)
            .flat_map(|y| (0..n).map(move |x| (x * w / n, y * h / n)))
            .map(|(x, y)| img.get_pixel(x, y).0)
            .collect()
    } else {
        let small = image::imageops::resize(img, n, n, FilterType::Triangle);
        small.pixels().map(|p| p.0).collect()
    };
    out.into()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png(img: &RgbaImage) -> Vec<u8> {
        let mut out = std::io::Cursor::new(Vec::new());
        img.write_to(&mut out, ImageFormat::Png).unwrap();
        out.into_inner()
    }

    #[test]
    fn a_small_image_comes_back_texel_for_texel_and_a_large_one_averaged() {
        let small = RgbaImage::from_fn(64, 64, |x, y| image::Rgba([x as u8, y as u8, 7, 255]));
        let t = decode(&png(&small), Path::new("a.gltf"), "image 0").unwrap();
        assert_eq!(t.len(), IMAGE_SIZE * IMAGE_SIZE);
        for (i, texel) in t.iter().enumerate() {
            let (x, y) = (i % IMAGE_SIZE, i / IMAGE_SIZE);
            assert_eq!(*texel, [(x / 4) as u8, (y / 4) as u8, 7, 255]);
        }
        // Stripes two texels wide, eight times finer than the image: grey after resampling.
        let big = RgbaImage::from_fn(2048, 2048, |x, _| {
            let v = if x / 2 % 2 == 0 { 0 } else { 255 };
            image::Rgba([v, v, v, 255])
        });
        let t = decode(&png(&big), Path::new("a.gltf"), "image 0").unwrap();
        assert!(t.iter().all(|p| (100..156).contains(&p[0])), "{:?}", t[0]);
    }

    #[test]
    fn what_is_not_a_png_or_jpeg_is_refused_by_name() {
        let e = decode(b"not an image", Path::new("room.obj"), "map_Kd wall.png").unwrap_err();
        assert!(
            e.to_string().contains("room.obj") && e.to_string().contains("map_Kd"),
            "{e}"
        );
        let mut gif = std::io::Cursor::new(Vec::new());
        RgbaImage::new(4, 4)
            .write_to(&mut gif, ImageFormat::Gif)
            .unwrap();
        let e = decode(&gif.into_inner(), Path::new("a.glb"), "image 2").unwrap_err();
        assert!(matches!(e, MeshError::Unsupported { .. }), "{e}");
        // A PNG header that claims 100k x 100k pixels is refused before decoding.
        let mut huge = png(&RgbaImage::new(1, 1));
        huge[16..20].copy_from_slice(&100_000u32.to_be_bytes());
        huge[20..24].copy_from_slice(&100_000u32.to_be_bytes());
        let e = decode(&huge, Path::new("a.glb"), "image 0").unwrap_err();
        assert!(e.to_string().contains("image 0"), "{e}");
    }
}
