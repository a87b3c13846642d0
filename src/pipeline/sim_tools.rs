//! `navrl envs`, `navrl render` and `navrl drive`: looking at and flying through the library.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, RgbImage, RgbaImage};

use crate::config::Config;
use crate::env::{Crash, Environment, SimEnvBuilder};
use crate::render::{depth_to_rgb, save_depth_png, save_rgb_png, top_down_map, Choice, Frame};
use crate::sim::{BlockKind, Library, Role, TextureSet, World};

pub fn library(cfg: &Config) -> Result<Library> {
    Library::from_config(&cfg.library)
}

/// The table printed by `navrl envs`.
pub fn envs_table(cfg: &Config) -> Result<String> {
    let lib = library(cfg)?;
    let tex = TextureSet::builtin()?;
    let mut s = String::new();
    writeln!(
        s,
        "{:<15} {:<5} {:>12} {:>6} {:>6} {:>8} {:>9} {:>7}  description",
        "name", "role", "size (m)", "walls", "furn.", "mesh tri", "unseen tx", "starts"
    )?;
    for spec in &lib.envs {
        let w = World::build(spec, &tex);
        let (x, y) = w.size;
        let furniture = w
            .blocks
            .iter()
            .filter(|b| b.kind == BlockKind::Furniture)
            .count();
        let role = if spec.role == Role::Meta {
            "meta"
        } else {
            "test"
        };
        writeln!(
            s,
            "{:<15} {:<5} {:>12} {:>6} {:>6} {:>8} {:>8.0}% {:>7}  {}",
            spec.name,
            role,
            format!("{x:.0}x{y:.0}x{:.1}", spec.height_m),
            w.wall_count(),
            furniture,
            w.triangles.len(),
            w.unseen_share * 100.0,
            spec.starts.len(),
            spec.description
        )?;
    }
    writeln!(
        s,
        "textures: {} in the pool, {} unseen (test environments only)",
        tex.pool.len(),
        tex.unseen.len()
    )?;
    let choice = Choice::new(cfg.camera.renderer)?;
    writeln!(s, "renderer: {} ({})", choice.kind.name(), choice.why)?;
    Ok(s)
}

/// `navrl render`: RGB, depth and top-down map PNGs of one start pose, and which renderer
/// drew them (and why).
pub fn render_start(
    cfg: &Config,
    env: &str,
    start: usize,
    out: &Path,
) -> Result<(Vec<std::path::PathBuf>, String)> {
    let lib = library(cfg)?;
    let mut sim = SimEnvBuilder::new(cfg, &lib, &[env])?.build()?;
    let starts = sim.starts().to_vec();
    let Some(&pose) = starts.get(start) else {
        bail!(
            "{env} has {} start poses; --start {start} is out of range",
            starts.len()
        );
    };
    sim.place_drone(0, pose)?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let rgb = out.join(format!("{env}_start{start}_rgb.png"));
    let depth = out.join(format!("{env}_start{start}_depth.png"));
    let map = out.join(format!("{env}_map.png"));
    save_rgb_png(sim.frame(0), &rgb)?;
    save_depth_png(sim.frame(0), cfg.reward.max_depth_m, &depth)?;
    top_down_map(sim.world(), &starts, &[], 16.0)
        .save(&map)
        .with_context(|| format!("cannot write {}", map.display()))?;
    Ok((vec![rgb, depth, map], sim.renderer_name()))
}

pub struct DriveReport {
    pub distance_m: f32,
    pub steps: usize,
    pub crash: Option<Crash>,
    pub total_reward: f32,
}

/// `navrl drive`: flies a list of actions from a start pose, stopping at the first crash;
/// writes the frames (RGB beside depth) as an animated GIF, or a PNG strip for `.png`.
pub fn drive(
    cfg: &Config,
    env: &str,
    start: usize,
    actions: &[usize],
    out: Option<&Path>,
) -> Result<DriveReport> {
    let lib = library(cfg)?;
    let mut sim = SimEnvBuilder::new(cfg, &lib, &[env])?.build()?;
    let Some(&pose) = sim.starts().get(start) else {
        bail!(
            "{env} has {} start poses; --start {start} is out of range",
            sim.starts().len()
        );
    };
    sim.place_drone(0, pose)?;
    let mut pictures = vec![side_by_side(sim.frame(0), cfg.reward.max_depth_m)];
    let mut report = DriveReport {
        distance_m: 0.0,
        steps: 0,
        crash: None,
        total_reward: 0.0,
    };
    for &a in actions {
        let step = sim.step(&[a])?.remove(0);
        report.steps += 1;
        report.total_reward += step.reward;
        report.distance_m = step.episode_m;
        if step.done {
            report.crash = step.crash;
            break;
        }
        pictures.push(side_by_side(sim.frame(0), cfg.reward.max_depth_m));
    }
    if let Some(path) = out {
        write_pictures(&pictures, path)?;
    }
    Ok(report)
}

fn side_by_side(f: &Frame, max_depth: f32) -> RgbImage {
    let (w, h) = (f.width, f.height);
    let mut img = RgbImage::new(w * 2, h);
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            img.put_pixel(
                x,
                y,
                image::Rgb([f.rgb[i * 3], f.rgb[i * 3 + 1], f.rgb[i * 3 + 2]]),
            );
            img.put_pixel(x + w, y, image::Rgb(depth_to_rgb(f.depth[i], max_depth)));
        }
    }
    img
}

fn write_pictures(pictures: &[RgbImage], path: &Path) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    let is_png = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if is_png {
        let (w, h) = pictures[0].dimensions();
        let mut strip = RgbImage::new(w, h * pictures.len() as u32);
        for (k, p) in pictures.iter().enumerate() {
            image::imageops::replace(&mut strip, p, 0, (k as u32 * h) as i64);
        }
        return strip
            .save(path)
            .with_context(|| format!("cannot write {}", path.display()));
    }
    let file =
        std::fs::File::create(path).with_context(|| format!("cannot write {}", path.display()))?;
    let mut gif = GifEncoder::new_with_speed(file, 10);
    gif.set_repeat(Repeat::Infinite)?;
    for p in pictures {
        let rgba: RgbaImage = image::DynamicImage::ImageRgb8(p.clone()).into_rgba8();
        gif.encode_frame(image::Frame::from_parts(
            rgba,
            0,
            0,
            Delay::from_numer_denom_ms(150, 1),
        ))?;
    }
    Ok(())
}

/// What `navrl export-mesh` wrote.
pub struct MeshExport {
    pub triangles: usize,
    pub textures: usize,
    pub bytes: usize,
    /// The env file beside the mesh that loads it back (`out` with `.toml`), and its world's name
    /// (the source's with `_mesh`).
    pub env_file: PathBuf,
    pub env_name: String,
}

/// Writes a world (boxes, meshes or both) as one binary glTF: a primitive per texture (a pool
/// layer, or one of the meshes' own images) and colour, each with its texture as PNG and the
/// texture coordinates the simulator draws it at (the pool's in world space), so a viewer shows
/// what the camera sees, unlit. +y up, as glTF says. Beside it, an env file that loads it back
/// as a mesh world with the source's role, height, light and start poses.
pub fn export_mesh(cfg: &Config, env: &str, out: &Path) -> Result<MeshExport> {
    use crate::render::{face_uv, world_triangles};
    use crate::sim::mesh::write::{gltf, NamedPart};
    use crate::sim::{Vec3, IMAGE_SIZE, TEXTURE_SIZE};

    let lib = library(cfg)?;
    let tex = TextureSet::builtin()?;
    let spec = lib.get(env)?;
    let world = World::build(spec, &tex);
    // Per texture (false: a pool layer; true: an image), material colour and whether it is
    // shaded smooth: its triangles, their vertices' texture coordinates and normals.
    type Layered = (Vec<[Vec3; 3]>, Vec<[f32; 2]>, Vec<Vec3>);
    type Key = ((bool, u32), [u32; 3], bool);
    let mut by_texture: std::collections::BTreeMap<Key, Layered> = Default::default();
    for t in world_triangles(&world) {
        let source = t.image.map_or((false, t.layer), |im| (true, im.index));
        let slot = by_texture
            .entry((source, t.tint.map(f32::to_bits), t.smooth.is_some()))
            .or_default();
        slot.0.push(t.v);
        slot.2.extend(t.smooth.into_iter().flatten());
        match t.image {
            Some(im) => slot.1.extend(im.uv),
            None => slot.1.extend(t.v.map(|p| {
                let (u, w) = face_uv(p, t.normal);
                [u / tex.tile_m, w / tex.tile_m]
            })),
        }
    }
    let mut pngs = Vec::with_capacity(by_texture.len());
    let mut names = Vec::with_capacity(by_texture.len());
    for &((image, k), _, _) in by_texture.keys() {
        let (texels, size, name) = if image {
            (
                &world.images[k as usize][..],
                IMAGE_SIZE,
                format!("image-{k}"),
            )
        } else {
            (
                &tex.layers[k as usize][..],
                TEXTURE_SIZE,
                tex.names[k as usize].clone(),
            )
        };
        let texels: Vec<u8> = texels.iter().flatten().copied().collect();
        let img =
            RgbaImage::from_raw(size as u32, size as u32, texels).context("a texture's size")?;
        let mut png = std::io::Cursor::new(Vec::new());
        img.write_to(&mut png, image::ImageFormat::Png)?;
        pngs.push(png.into_inner());
        names.push(name);
    }
    let parts: Vec<NamedPart> = by_texture
        .iter()
        .zip(pngs.iter().zip(&names))
        .map(
            |((&(_, tint, smooth), (tris, uvs, normals)), (png, name))| NamedPart {
                name,
                triangles: tris,
                colour: tint.map(f32::from_bits),
                texture: Some((png, uvs)),
                normals: smooth.then_some(&normals[..]),
            },
        )
        .collect();
    let bytes = gltf(&parts, true);
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    crate::durable::write_file(out, &bytes)?;
    let env_file = out.with_extension("toml");
    let env_name = format!("{env}_mesh");
    let glb = out.file_name().context("--out names no file")?;
    let text = mesh_env_file(spec, &env_name, &glb.to_string_lossy());
    crate::durable::write_file(&env_file, text.as_bytes())?;
    Ok(MeshExport {
        triangles: by_texture.values().map(|p| p.0.len()).sum(),
        textures: pngs.len(),
        bytes: bytes.len(),
        env_file,
        env_name,
    })
}

/// An env file named `name` of the mesh `glb` (beside it), with `spec`'s role, plan cell,
/// height, light and start poses.
fn mesh_env_file(spec: &crate::sim::EnvSpec, name: &str, glb: &str) -> String {
    let role = match spec.role {
        Role::Meta => "meta",
        Role::Test => "test",
    };
    let l = &spec.light;
    let mut text = format!(
        "# {name}: {} exported by `navrl export-mesh`, drawn and flown from its triangles.\n\
         name = {name:?}\nrole = \"{role}\"\ndescription = \"mesh: {} as triangles\"\n\
         cell_m = {:?}\nheight_m = {:?}\ntexture_seed = {}\n\
         light = {{ ambient = {:?}, sun = {:?}, intensity = {:?}, tint = {:?} }}\n\n\
         [[mesh]]\nfile = {glb:?}\nup = \"y\"\n",
        spec.name,
        spec.name,
        spec.cell_m,
        spec.height_m,
        spec.texture_seed,
        l.ambient,
        l.sun,
        l.intensity,
        l.tint
    );
    for s in &spec.starts {
        text += &format!(
            "\n[[start]]\nx = {:?}\ny = {:?}\nyaw_deg = {:?}\n",
            s.x, s.y, s.yaw_deg
        );
    }
    text
}
