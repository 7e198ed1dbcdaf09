// The scene lit per pixel by the scene's lights with their shadows (shaders/lighting.wgsl):
// the instanced shapes, textured meshes and the backdrop's flat triangles of shaders/scene.wgsl
// (prepended, with its materials and patterns), their albedo interpolated and lit per fragment.

struct LitOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) albedo: vec3<f32>,
    @location(1) uv: vec2<f32>,
    @location(2) @interpolate(flat) pattern: u32,
    @location(3) world: vec3<f32>,
    @location(4) normal: vec3<f32>,
    @location(5) @interpolate(flat) material: u32,
    @location(6) tex: vec2<f32>,
};

fn lit_vertex(in: VertexIn) -> LitOut {
    let base = transform(in);
    let model = mat4x4<f32>(in.m0, in.m1, in.m2, in.m3);
    let s = in.scale_material.xyz;
    let m3 = mat3x3<f32>(in.m0.xyz, in.m1.xyz, in.m2.xyz);
    let material = u32(in.scale_material.w + 0.5);
    var out: LitOut;
    out.clip = base.clip;
    out.uv = base.uv;
    out.pattern = base.pattern;
    out.world = (model * vec4<f32>(in.position, 1.0)).xyz;
    out.normal = m3 * (in.normal / (s * s));
    out.material = material;
    out.albedo = in.color.rgb;
    if (material == 1u || material == 3u) {
        out.albedo = target_albedo(in.normal);
    }
    out.tex = vec2<f32>(0.0);
    return out;
}

@vertex
fn vs_lit(in: VertexIn) -> LitOut {
    return lit_vertex(in);
}

@vertex
fn vs_lit_textured(in: VertexIn, @location(8) tex: vec2<f32>) -> LitOut {
    var out = lit_vertex(in);
    out.tex = vec2<f32>(tex.x, 1.0 - tex.y);
    return out;
}

// The albedo with its pattern (the mark, the tag, the checker: shaders/scene.wgsl's `shade`).
fn patterned(in: LitOut) -> vec3<f32> {
    var base: VertexOut;
    base.clip = in.clip;
    base.color = in.albedo;
    base.uv = in.uv;
    base.pattern = in.pattern;
    return shade(base);
}

fn lit_fragment(in: LitOut, albedo: vec3<f32>) -> vec3<f32> {
    return lit_color(albedo, in.world, in.normal, lighting.finishes[min(in.material, 3u)]);
}

@fragment
fn fs_lit(in: LitOut) -> @location(0) vec4<f32> {
    return vec4<f32>(lit_fragment(in, patterned(in)), 1.0);
}

@fragment
fn fs_lit_gray(in: LitOut) -> @location(0) vec4<f32> {
    let y = dot(lit_fragment(in, patterned(in)), vec3<f32>(0.299, 0.587, 0.114));
    return vec4<f32>(y, y, y, 1.0);
}

fn textured_albedo(in: LitOut) -> vec3<f32> {
    return in.albedo * textureSample(texture_image, texture_sampler, in.tex).rgb;
}

@fragment
fn fs_lit_textured(in: LitOut) -> @location(0) vec4<f32> {
    return vec4<f32>(lit_fragment(in, textured_albedo(in)), 1.0);
}

@fragment
fn fs_lit_textured_gray(in: LitOut) -> @location(0) vec4<f32> {
    let y = dot(lit_fragment(in, textured_albedo(in)), vec3<f32>(0.299, 0.587, 0.114));
    return vec4<f32>(y, y, y, 1.0);
}

// The backdrop's flat triangles (the table's checker squares), lit per fragment.
struct LitWorldOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) albedo: vec3<f32>,
    @location(1) world: vec3<f32>,
    @location(2) @interpolate(flat) normal: vec3<f32>,
};

@vertex
fn vs_lit_world(in: WorldIn) -> LitWorldOut {
    var out: LitWorldOut;
    out.clip = on_pixel_grid(view.clip_from_world * vec4<f32>(in.position, 1.0), view.image);
    out.albedo = in.albedo;
    out.world = in.position;
    out.normal = in.normal;
    return out;
}

fn lit_world(in: LitWorldOut) -> vec3<f32> {
    return lit_color(in.albedo * table_pattern(in.world.xy), in.world, in.normal, lighting.finishes[2]);
}

@fragment
fn fs_lit_world(in: LitWorldOut) -> @location(0) vec4<f32> {
    return vec4<f32>(lit_world(in), 1.0);
}

@fragment
fn fs_lit_world_gray(in: LitWorldOut) -> @location(0) vec4<f32> {
    let y = dot(lit_world(in), vec3<f32>(0.299, 0.587, 0.114));
    return vec4<f32>(y, y, y, 1.0);
}
