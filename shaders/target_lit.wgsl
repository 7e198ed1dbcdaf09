// The target cube with analytic coverage (shaders/target.wgsl, prepended), lit per pixel by the
// scene's lights with their shadows (shaders/lighting.wgsl, prepended): each polygon's colour is
// its albedo (src/render/overlay.rs writes albedos when the scene has lights), lit at the point
// where the pixel centre's ray meets the polygon's plane.

// The world point and normal of polygon plane `plane` (optical frame) along the ray through the
// framebuffer point x of this view.
fn on_plane(x: vec2<f32>, plane: vec4<f32>) -> array<vec3<f32>, 2> {
    let k = overlay.intrinsics;
    let ray = vec3<f32>((x.x - 0.5 - k.z) / k.x, (x.y - 0.5 - k.w) / k.y, 1.0);
    let p = ray * (plane.w / dot(plane.xyz, ray));
    let world = lighting.world_from_camera * vec4<f32>(p, 1.0);
    let n = (lighting.world_from_camera * vec4<f32>(plane.xyz, 0.0)).xyz;
    return array<vec3<f32>, 2>(world.xyz, n);
}

fn lit_polygon(x: vec2<f32>, plane: vec4<f32>, albedo: vec3<f32>) -> vec3<f32> {
    let at = on_plane(x, plane);
    return lit_color(albedo, at[0], at[1], lighting.finishes[1]);
}

fn shade_lit(in: Out, tagged: bool) -> Shaded {
    let x = in.clip.xy - overlay.origin.xy;
    let t = overlay.cube;
    let mark = coverage(3u, x) * t.colors[3].w;
    var rgb = mark * lit_polygon(x, t.planes[0], t.colors[3].rgb);
    var alpha = 0.0;
    var best = 0.0;
    var best_face = 0u;
    for (var f = 0u; f < 3u; f = f + 1u) {
        let color = t.colors[f];
        let a = coverage(f, x) * color.w;
        alpha = alpha + a;
        if (a > best) {
            best = a;
            best_face = f;
        }
        let own = select(a, max(a - mark, 0.0), f == 0u);
        var albedo = color.rgb;
        if (tagged && f == 0u) {
            albedo = tag_color(x, color.rgb);
        }
        if (own > 0.0) {
            rgb = rgb + own * lit_polygon(x, t.planes[f], albedo);
        }
    }
    if (alpha <= 0.0) {
        discard;
    }
    return finish(in, vec4<f32>(rgb, min(alpha, 1.0)), t.planes[best_face]);
}

@fragment
fn fs_overlay_lit(in: Out) -> FragOut {
    let s = shade_lit(in, false);
    return FragOut(s.color, s.depth);
}

@fragment
fn fs_overlay_lit_gray(in: Out) -> FragOut {
    let s = shade_lit(in, false);
    let y = dot(s.color.rgb, vec3<f32>(0.299, 0.587, 0.114));
    return FragOut(vec4<f32>(y, y, y, s.color.a), s.depth);
}

@fragment
fn fs_overlay_lit_tag(in: Out) -> FragOut {
    let s = shade_lit(in, true);
    return FragOut(s.color, s.depth);
}

@fragment
fn fs_overlay_lit_tag_gray(in: Out) -> FragOut {
    let s = shade_lit(in, true);
    let y = dot(s.color.rgb, vec3<f32>(0.299, 0.587, 0.114));
    return FragOut(vec4<f32>(y, y, y, s.color.a), s.depth);
}

// Wholly covered pixels: the polygon's albedo (the tag's on a tagged top face), lit on its plane
// (the mark lies on the top face's).
fn interior_lit(in: TaggedInteriorOut, tagged: bool) -> vec3<f32> {
    let x = in.clip.xy - overlay.origin.xy;
    var albedo = in.color;
    if (tagged && in.polygon == 0u) {
        albedo = tag_color(x, in.color);
    }
    let plane = overlay.cube.planes[select(in.polygon, 0u, in.polygon == 3u)];
    return lit_polygon(x, plane, albedo);
}

@fragment
fn fs_interior_lit(in: TaggedInteriorOut) -> @location(0) vec4<f32> {
    return vec4<f32>(interior_lit(in, false), 1.0);
}

@fragment
fn fs_interior_lit_gray(in: TaggedInteriorOut) -> @location(0) vec4<f32> {
    let y = dot(interior_lit(in, false), vec3<f32>(0.299, 0.587, 0.114));
    return vec4<f32>(y, y, y, 1.0);
}

@fragment
fn fs_interior_lit_tag(in: TaggedInteriorOut) -> @location(0) vec4<f32> {
    return vec4<f32>(interior_lit(in, true), 1.0);
}

@fragment
fn fs_interior_lit_tag_gray(in: TaggedInteriorOut) -> @location(0) vec4<f32> {
    let y = dot(interior_lit(in, true), vec3<f32>(0.299, 0.587, 0.114));
    return vec4<f32>(y, y, y, 1.0);
}
