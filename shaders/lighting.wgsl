// Lights, shadows and a Blinn–Phong finish, for the scene's lit pipelines (shaders/lit.wgsl)
// and the lit target (shaders/target_lit.wgsl): used only when a scene gives lights
// (`scene.lights`); today's single unshadowed light is shaders/scene.wgsl's.
//
// A surface point p with albedo ρ, unit normal n (toward the viewer), finish (k_s, α), seen from
// the eye e (v = normalize(e − p)), reflects
//     L = ρ·A + Σ_lights E_i · S_i · (ρ·max(n·l_i, 0) + k_s·max(n·h_i, 0)^α·[n·l_i > 0]),
// with A the ambient light, l_i the unit vector toward light i, h_i = normalize(l_i + v), S_i its
// shadow (1 lit, 0 in shadow: the shadow map's filtered comparison) and E_i its irradiance on a
// surface facing it: colour × intensity for a directional light; colour × intensity / d² for a
// point light at distance d (intensity: at 1 m); a spot light's times a smooth step from its
// outer to its inner cone.

struct Light {
    // xyz: position (point, spot) or the direction toward the light (directional); w: kind
    // (0 directional, 1 point, 2 spot).
    position: vec4<f32>,
    // rgb: colour × intensity; w: the shadow map's layer, or −1 without a shadow.
    radiance: vec4<f32>,
    // xyz: a spot's axis, away from the light; w: the cosine of its outer half-angle.
    axis: vec4<f32>,
    // x: the cosine of a spot's inner half-angle (full light inside it); y: the shadow map's
    // texel, m (orthographic) or m per m of distance (perspective); z: 1 for a perspective map.
    params: vec4<f32>,
    shadow_from_world: mat4x4<f32>,
};

struct Lighting {
    // rgb: the ambient light.
    ambient: vec4<f32>,
    // xyz: the eye (the camera's centre, world).
    eye: vec4<f32>,
    // The finish (k_s, α) of each material: plain, target, checker (the table), tagged target.
    finishes: array<vec4<f32>, 4>,
    // The view's camera (optical frame) in world.
    world_from_camera: mat4x4<f32>,
    lights: array<Light, 8>,
};

@group(2) @binding(0) var<uniform> lighting: Lighting;
@group(2) @binding(1) var shadow_maps: texture_depth_2d_array;
@group(2) @binding(2) var shadow_sampler: sampler_comparison;

// Light i's shadow at p (normal n): the map's comparison at p moved half a texel along the
// normal (against acne on surfaces at a grazing angle to the light), filtered over 2 × 2 taps
// half a texel either side, each a bilinear 2 × 2 comparison: an edge blurred over two texels,
// its half-way point where the caster's edge projects.
fn shadow(l: Light, p: vec3<f32>, n: vec3<f32>) -> f32 {
    let layer = i32(l.radiance.w);
    if (layer < 0) {
        return 1.0;
    }
    var texel = l.params.y;
    if (l.params.z > 0.5) {
        texel = texel * distance(p, l.position.xyz);
    }
    let q = l.shadow_from_world * vec4<f32>(p + n * (0.5 * texel), 1.0);
    let c = q.xyz / q.w;
    let uv = vec2<f32>(0.5 * c.x + 0.5, 0.5 - 0.5 * c.y);
    if (any(uv < vec2<f32>(0.0)) || any(uv > vec2<f32>(1.0)) || c.z > 1.0) {
        return 1.0;
    }
    let h = 0.5 / vec2<f32>(textureDimensions(shadow_maps).xy);
    let lit = textureSampleCompareLevel(shadow_maps, shadow_sampler, uv + vec2<f32>(-h.x, -h.y), layer, c.z)
        + textureSampleCompareLevel(shadow_maps, shadow_sampler, uv + vec2<f32>(h.x, -h.y), layer, c.z)
        + textureSampleCompareLevel(shadow_maps, shadow_sampler, uv + vec2<f32>(-h.x, h.y), layer, c.z)
        + textureSampleCompareLevel(shadow_maps, shadow_sampler, uv + vec2<f32>(h.x, h.y), layer, c.z);
    return 0.25 * lit;
}

// The lights as the pipeline was made for them (src/render/renderer/lit.rs): their number,
// each one's kind (2 bits: 0 directional, 1 point, 2 spot) and whether it casts a shadow (1
// bit). Constants, so that a software rasterizer, which runs every branch of a shader for every
// pixel, runs only the code these lights need.
override light_count: u32 = 0u;
override light_kinds: u32 = 0u;
override light_shadows: u32 = 0u;

// Light i's share of the light a surface point reflects toward the eye (the formula above).
fn light_term(i: u32, albedo: vec3<f32>, p: vec3<f32>, n: vec3<f32>, v: vec3<f32>, finish: vec4<f32>) -> vec3<f32> {
    let l = lighting.lights[i];
    let kind = (light_kinds >> (2u * i)) & 3u;
    var to_light = normalize(l.position.xyz);
    var e = l.radiance.rgb;
    if (kind != 0u) {
        let d = l.position.xyz - p;
        let d2 = dot(d, d);
        to_light = d * inverseSqrt(d2);
        e = e / d2;
        if (kind == 2u) {
            e = e * smoothstep(l.axis.w, l.params.x, dot(-to_light, l.axis.xyz));
        }
    }
    let ndl = dot(n, to_light);
    let h = normalize(to_light + v);
    let specular = finish.x * pow(max(dot(n, h), 0.0), finish.y);
    var s = 1.0;
    if (((light_shadows >> i) & 1u) == 1u) {
        s = shadow(l, p, n);
    }
    return select(vec3<f32>(0.0), e * s * (albedo * ndl + vec3<f32>(specular)), ndl > 0.0);
}

// The light a surface point reflects toward the eye (the formula above).
fn lit_color(albedo: vec3<f32>, p: vec3<f32>, normal: vec3<f32>, finish: vec4<f32>) -> vec3<f32> {
    let v = normalize(lighting.eye.xyz - p);
    var n = normalize(normal);
    // A two-sided surface seen from behind.
    if (dot(n, v) < 0.0) {
        n = -n;
    }
    var c = lighting.ambient.rgb * albedo;
    if (light_count > 0u) { c = c + light_term(0u, albedo, p, n, v, finish); }
    if (light_count > 1u) { c = c + light_term(1u, albedo, p, n, v, finish); }
    if (light_count > 2u) { c = c + light_term(2u, albedo, p, n, v, finish); }
    if (light_count > 3u) { c = c + light_term(3u, albedo, p, n, v, finish); }
    if (light_count > 4u) { c = c + light_term(4u, albedo, p, n, v, finish); }
    if (light_count > 5u) { c = c + light_term(5u, albedo, p, n, v, finish); }
    if (light_count > 6u) { c = c + light_term(6u, albedo, p, n, v, finish); }
    if (light_count > 7u) { c = c + light_term(7u, albedo, p, n, v, finish); }
    return c;
}
