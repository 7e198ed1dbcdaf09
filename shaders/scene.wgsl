// The scene shader: unit meshes instanced with a model matrix, ambient + directional lighting,
// and procedural materials (the target cube's shaded faces and mark, a checker); and flat
// triangles given in world coordinates (the table's checker squares, built on the CPU).

struct View {
    clip_from_world: mat4x4<f32>,
    // xyz: direction toward the light in world; w: ambient fraction.
    light: vec4<f32>,
    // xy: the view's image size, pixels.
    image: vec4<f32>,
    // The tagged target's code (bits 0–17, 18–35), its black square's fraction of the face.
    tag: vec4<f32>,
    // The table's texture (0 the checker, 1 wood, 2 noise, 3 speckle: src/render/scene.rs
    // TableTexture) and its scale, m.
    table: vec4<f32>,
};

@group(0) @binding(0) var<uniform> view: View;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    // instance: model matrix columns, scale (xyz) and material (w), colour
    @location(2) m0: vec4<f32>,
    @location(3) m1: vec4<f32>,
    @location(4) m2: vec4<f32>,
    @location(5) m3: vec4<f32>,
    @location(6) scale_material: vec4<f32>,
    @location(7) color: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    // Lit colour: the faces are flat and the light directional, so lighting per vertex is exact
    // on boxes and smooth enough on cylinders; few varyings keep a software rasterizer fast.
    @location(0) color: vec3<f32>,
    // The target's top face: object x, y (for the mark); the table: world x, y (for the checker).
    @location(1) uv: vec2<f32>,
    // 0 plain, 1 target top face (unlit, with the mark), 2 checker, 3 tagged target top face.
    @location(2) @interpolate(flat) pattern: u32,
};

// Material 1, the target cube (unit cube coordinates): the top face (+z) white with a dark square
// mark near corner 0 at (-0.5, -0.5); the other faces in distinct greys, so the top face stands
// apart from them in any view. Keep in step with TARGET_ALBEDO in src/render/scene.rs.
fn target_albedo(n: vec3<f32>) -> vec3<f32> {
    if (n.z > 0.5) {
        return vec3<f32>(0.97, 0.97, 0.97);
    }
    if (n.z < -0.5) {
        return vec3<f32>(0.15, 0.15, 0.15);
    }
    if (n.x > 0.5) {
        return vec3<f32>(0.42, 0.20, 0.18);
    }
    if (n.x < -0.5) {
        return vec3<f32>(0.20, 0.38, 0.22);
    }
    if (n.y > 0.5) {
        return vec3<f32>(0.22, 0.25, 0.45);
    }
    return vec3<f32>(0.40, 0.38, 0.15);
}

@vertex
fn vs_main(in: VertexIn) -> VertexOut {
    return transform(in);
}

fn transform(in: VertexIn) -> VertexOut {
    let model = mat4x4<f32>(in.m0, in.m1, in.m2, in.m3);
    let world = model * vec4<f32>(in.position, 1.0);
    let s = in.scale_material.xyz;
    let material = u32(in.scale_material.w + 0.5);
    // model = R·S, so model·(n / s²) = R·(n / s): the correctly transformed normal direction.
    let m3 = mat3x3<f32>(in.m0.xyz, in.m1.xyz, in.m2.xyz);
    let n = normalize(m3 * (in.normal / (s * s)));
    let ambient = view.light.w;
    var light = ambient + (1.0 - ambient) * max(dot(n, normalize(view.light.xyz)), 0.0);
    var albedo = in.color.rgb;
    var out: VertexOut;
    out.pattern = 0u;
    out.uv = world.xy;
    if (material == 1u || material == 3u) {
        albedo = target_albedo(in.normal);
        if (in.normal.z > 0.5) {
            // The top face is uniformly lit so that its brightness does not depend on the pose.
            light = 1.0;
            out.pattern = material;
            out.uv = in.position.xy;
        }
    } else if (material == 2u) {
        out.pattern = 2u;
    }
    out.clip = on_pixel_grid(view.clip_from_world * world, view.image);
    out.color = albedo * light;
    return out;
}

fn shade(in: VertexOut) -> vec3<f32> {
    if (in.pattern == 1u) {
        let mark = abs(in.uv.x + 0.25) < 0.08 && abs(in.uv.y + 0.25) < 0.08;
        return select(in.color, vec3<f32>(0.08, 0.08, 0.08), mark);
    }
    if (in.pattern == 3u) {
        // The tag (src/vision/tags.rs's layout), one sample per pixel: only where the analytic
        // overlay cannot draw the target (within 1.5 near planes of the camera).
        let f = view.tag.z;
        let u = i32(floor((in.uv.y / f + 0.5) * 8.0));
        let v = i32(floor((in.uv.x / f + 0.5) * 8.0));
        let inside = u >= 0 && v >= 0 && u <= 7 && v <= 7;
        let data = u >= 1 && v >= 1 && u <= 6 && v <= 6;
        let b = max(35 - (6 * (v - 1) + (u - 1)), 0);
        let word = u32(select(view.tag.x, view.tag.y, b >= 18));
        let white = select(true, data && ((word >> u32(b % 18)) & 1u) == 1u, inside);
        return select(vec3<f32>(0.08, 0.08, 0.08), in.color, white);
    }
    if (in.pattern == 2u) {
        // Table: a 5 cm checker in world x, y.
        let c = floor(in.uv.x / 0.05) + floor(in.uv.y / 0.05);
        let odd = c - 2.0 * floor(c / 2.0);
        return in.color * select(1.0, 0.8, odd > 0.5);
    }
    return in.color;
}

@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    return vec4<f32>(shade(in), 1.0);
}

// Gray targets (R8Unorm) take the luma of the same shading.
@fragment
fn fs_gray(in: VertexOut) -> @location(0) vec4<f32> {
    let c = shade(in);
    let y = dot(c, vec3<f32>(0.299, 0.587, 0.114));
    return vec4<f32>(y, y, y, 1.0);
}

// Textured meshes: the lit colour times the texture (Rgba8Unorm, its rows top to bottom; the
// mesh's v runs up from the image's bottom row), sampled bilinearly, repeating.
@group(1) @binding(0) var texture_image: texture_2d<f32>;
@group(1) @binding(1) var texture_sampler: sampler;

struct TexturedOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec3<f32>,
    @location(1) tex: vec2<f32>,
};

@vertex
fn vs_textured(in: VertexIn, @location(8) tex: vec2<f32>) -> TexturedOut {
    let base = transform(in);
    var out: TexturedOut;
    out.clip = base.clip;
    out.color = base.color;
    out.tex = vec2<f32>(tex.x, 1.0 - tex.y);
    return out;
}

fn shade_textured(in: TexturedOut) -> vec3<f32> {
    return in.color * textureSample(texture_image, texture_sampler, in.tex).rgb;
}

@fragment
fn fs_textured(in: TexturedOut) -> @location(0) vec4<f32> {
    return vec4<f32>(shade_textured(in), 1.0);
}

@fragment
fn fs_textured_gray(in: TexturedOut) -> @location(0) vec4<f32> {
    let y = dot(shade_textured(in), vec3<f32>(0.299, 0.587, 0.114));
    return vec4<f32>(y, y, y, 1.0);
}

// Flat triangles in world coordinates, one albedo each (src/render/mesh.rs: checker_box): the
// colour is constant over a triangle, so nothing is interpolated per pixel.
struct WorldIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) albedo: vec3<f32>,
};

struct FlatOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) color: vec3<f32>,
};

@vertex
fn vs_world(in: WorldIn) -> FlatOut {
    let ambient = view.light.w;
    let light = ambient + (1.0 - ambient) * max(dot(normalize(in.normal), normalize(view.light.xyz)), 0.0);
    var out: FlatOut;
    out.clip = on_pixel_grid(view.clip_from_world * vec4<f32>(in.position, 1.0), view.image);
    out.color = in.albedo * light;
    return out;
}

@fragment
fn fs_flat(in: FlatOut) -> @location(0) vec4<f32> {
    return vec4<f32>(in.color, 1.0);
}

@fragment
fn fs_flat_gray(in: FlatOut) -> @location(0) vec4<f32> {
    let y = dot(in.color, vec3<f32>(0.299, 0.587, 0.114));
    return vec4<f32>(y, y, y, 1.0);
}

// The table's procedural textures: a factor on its albedo at world (x, y).
fn hash2(c: vec2<f32>) -> f32 {
    // An integer hash of the lattice cell (exact for |cells| < 2^23), to [0, 1).
    var h = u32(i32(c.x) * 73856093) ^ u32(i32(c.y) * 19349663);
    h = (h ^ (h >> 16u)) * 0x7feb352du;
    h = (h ^ (h >> 15u)) * 0x846ca68bu;
    h = h ^ (h >> 16u);
    return f32(h >> 8u) / 16777216.0;
}

fn value_noise(p: vec2<f32>) -> f32 {
    let c = floor(p);
    let f = p - c;
    let s = f * f * (3.0 - 2.0 * f);
    let a = hash2(c);
    let b = hash2(c + vec2<f32>(1.0, 0.0));
    let d = hash2(c + vec2<f32>(0.0, 1.0));
    let e = hash2(c + vec2<f32>(1.0, 1.0));
    return mix(mix(a, b, s.x), mix(d, e, s.x), s.y);
}

fn table_pattern(xy: vec2<f32>) -> f32 {
    let kind = u32(view.table.x + 0.5);
    let scale = max(view.table.y, 1e-4);
    let p = xy / scale;
    if (kind == 1u) {
        // Wood: rings about a centre far off the table, bent by noise, stretched along x.
        let q = vec2<f32>(p.x * 0.12, p.y) + vec2<f32>(0.0, 0.8 * value_noise(p * vec2<f32>(0.3, 2.0)));
        let ring = fract(length(q - vec2<f32>(-40.0, -13.0)));
        return 0.7 + 0.35 * smoothstep(0.0, 0.5, ring) * (1.0 - smoothstep(0.6, 1.0, ring));
    }
    if (kind == 2u) {
        return 0.6 + 0.5 * (0.65 * value_noise(p) + 0.35 * value_noise(p * 3.7 + vec2<f32>(17.0, 5.0)));
    }
    if (kind == 3u) {
        let h = hash2(floor(p * 10.0));
        return select(0.92 + 0.16 * fract(h * 7.0), 0.35, h < 0.2);
    }
    return 1.0;
}

struct WorldTexturedOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) color: vec3<f32>,
    @location(1) world: vec2<f32>,
};

// vs_world's, with the world position for the pattern (an entry point cannot call another).
@vertex
fn vs_world_textured(in: WorldIn) -> WorldTexturedOut {
    let ambient = view.light.w;
    let light = ambient + (1.0 - ambient) * max(dot(normalize(in.normal), normalize(view.light.xyz)), 0.0);
    var out: WorldTexturedOut;
    out.clip = on_pixel_grid(view.clip_from_world * vec4<f32>(in.position, 1.0), view.image);
    out.color = in.albedo * light;
    out.world = in.position.xy;
    return out;
}

@fragment
fn fs_world_textured(in: WorldTexturedOut) -> @location(0) vec4<f32> {
    return vec4<f32>(in.color * table_pattern(in.world), 1.0);
}

@fragment
fn fs_world_textured_gray(in: WorldTexturedOut) -> @location(0) vec4<f32> {
    let y = dot(in.color * table_pattern(in.world), vec3<f32>(0.299, 0.587, 0.114));
    return vec4<f32>(y, y, y, 1.0);
}
