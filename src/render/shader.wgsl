// navrl camera: the same projection, texturing and shading as render/camera.rs + cpu.rs.

struct View {
    cam: vec4f,     // camera position
    fwd: vec4f,
    right: vec4f,
    up: vec4f,
    proj: vec4f,    // 1/tan(h/2), 1/tan(v/2), depth a, depth b
    sun: vec4f,     // normalised direction to the light, intensity
    tint: vec4f,    // light colour, ambient
    params: vec4f,  // texture tile (m), texture size (texels), image size (texels)
}

@group(0) @binding(0) var<uniform> view: View;
@group(0) @binding(1) var tex: texture_2d_array<f32>;
// The worlds' own images (mesh parts' base-colour textures), drawn at their texture coordinates.
@group(0) @binding(2) var images: texture_2d_array<f32>;

struct VOut {
    @builtin(position) clip: vec4f,
    @location(0) world: vec3f,
    @location(1) @interpolate(flat) normal: vec3f,
    @location(2) @interpolate(flat) layer: u32,
    // The material's colour, which multiplies the texels (1 for boxes).
    @location(3) @interpolate(flat) tint: vec3f,
    @location(4) uv: vec2f,
    // Bit 1 (MAPPED): `layer` is an image's and `uv` says where on it; else a pool texture's,
    // at world-space coordinates. Bit 2 (SMOOTH): lit by `vnormal`, else by `normal`.
    @location(5) @interpolate(flat) flags: u32,
    // The vertex normals, interpolated.
    @location(6) vnormal: vec3f,
}

@vertex
fn vs(
    @location(0) pos: vec3f,
    @location(1) normal: vec3f,
    @location(2) layer: u32,
    @location(3) tint: vec3f,
    @location(4) uv: vec2f,
    @location(5) flags: u32,
    @location(6) vnormal: vec3f,
) -> VOut {
    let d = pos - view.cam.xyz;
    let zc = dot(d, view.fwd.xyz);
    let xc = dot(d, view.right.xyz);
    let yc = dot(d, view.up.xyz);
    var out: VOut;
    out.clip = vec4f(xc * view.proj.x, yc * view.proj.y, view.proj.z * zc + view.proj.w, zc);
    out.world = pos;
    out.normal = normal;
    out.layer = layer;
    out.tint = tint;
    out.uv = uv;
    out.flags = flags;
    out.vnormal = vnormal;
    return out;
}

struct FOut {
    @location(0) color: vec4f,
    // Planar depth in metres as its f32 bit pattern (R32Uint works on Vulkan and GL alike).
    @location(1) depth: u32,
}

fn shade(in: VOut) -> vec4f {
    let n = in.normal;
    var albedo: vec3f;
    if (in.flags & 1u) != 0u {
        let size = view.params.z;
        let t = vec2i(min(floor(fract(in.uv) * size), vec2f(size - 1.0)));
        albedo = textureLoad(images, t, in.layer, 0).rgb * in.tint;
    } else {
        let a = abs(n);
        var uv: vec2f;
        if a.x >= a.y && a.x >= a.z {
            uv = in.world.yz;
        } else if a.y >= a.z {
            uv = in.world.xz;
        } else {
            uv = in.world.xy;
        }
        uv = uv / view.params.x;
        let size = view.params.y;
        let t = vec2i(min(floor(fract(uv) * size), vec2f(size - 1.0)));
        albedo = textureLoad(tex, t, in.layer, 0).rgb * in.tint;
    }
    var lit_n = n;
    if (in.flags & 2u) != 0u {
        // render/triangles.rs's shading_normal: turned to the side the face shows.
        let s = normalize(in.vnormal);
        lit_n = select(s, -s, dot(s, n) < 0.0);
    }
    let lit = view.tint.w + view.sun.w * max(dot(lit_n, view.sun.xyz), 0.0);
    return vec4f(clamp(albedo * view.tint.rgb * lit, vec3f(0.0), vec3f(1.0)), 1.0);
}

// Colour only: depth is read back from the z-buffer.
@fragment
fn fs_color(in: VOut) -> @location(0) vec4f {
    return shade(in);
}

// Colour and planar depth, for backends that cannot copy the z-buffer out (GL).
@fragment
fn fs(in: VOut) -> FOut {
    var out: FOut;
    out.color = shade(in);
    out.depth = bitcast<u32>(dot(in.world - view.cam.xyz, view.fwd.xyz));
    return out;
}
