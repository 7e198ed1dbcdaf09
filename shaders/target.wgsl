// The target cube drawn with exact, analytic pixel coverage: a sensor that integrates light over
// each pixel's square (a box filter), at the cost of one sample per pixel.
//
// The CPU projects the cube's visible faces (and the mark on the top face) into the image; this
// shader draws one screen-space rectangle around them and, per pixel, clips the pixel's square
// against each projected face polygon (Sutherland–Hodgman) to get the exact fraction it covers.
// Visible faces of a convex body do not overlap, so the pixel's colour is Σ coverage·colour plus
// (1 − Σ coverage) of what lies behind: premultiplied "over" blending does exactly that.

struct Target {
    // Four polygons of four corners each, framebuffer pixels (y down), counter-clockwise on screen
    // (positive shoelace area): two corners per vec4. Polygon 3 is the mark, inside polygon 0.
    pts: array<vec4<f32>, 8>,
    // rgb colour, w = 1 when the polygon is present.
    colors: array<vec4<f32>, 4>,
    // The rectangle to draw: x0, y0, x1, y1 (framebuffer pixels).
    bbox: vec4<f32>,
    // x: depth (0..1) of the cube's nearest vertex (the rectangle's depth).
    depth: vec4<f32>,
    // Plane of each face polygon in the camera's optical frame: n·X = w.
    planes: array<vec4<f32>, 3>,
};

struct Overlay {
    targets: array<Target, 4>,
    // x, y: framebuffer size; z: number of targets.
    size: vec4<f32>,
    // fx, fy, cx, cy of the view.
    intrinsics: vec4<f32>,
    // near, far planes.
    clip: vec4<f32>,
};

@group(0) @binding(0) var<uniform> overlay: Overlay;

struct Out {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) target_index: u32,
};

@vertex
fn vs_overlay(@builtin(vertex_index) v: u32, @builtin(instance_index) i: u32) -> Out {
    let t = overlay.targets[i];
    let corner = array<vec2<f32>, 6>(
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 0.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 1.0), vec2<f32>(0.0, 1.0),
    );
    let c = corner[v];
    let p = mix(t.bbox.xy, t.bbox.zw, c);
    var out: Out;
    out.clip = vec4<f32>(2.0 * p.x / overlay.size.x - 1.0, 1.0 - 2.0 * p.y / overlay.size.y, t.depth.x, 1.0);
    out.target_index = i;
    return out;
}

fn corner_of(t: Target, poly: u32, k: u32) -> vec2<f32> {
    let v = t.pts[poly * 2u + k / 2u];
    if (k % 2u == 0u) {
        return v.xy;
    }
    return v.zw;
}

// Area of the unit pixel square with corner `origin` inside the convex polygon `poly` of `t`.
fn coverage(t: Target, poly: u32, origin: vec2<f32>) -> f32 {
    var p: array<vec2<f32>, 12>;
    var n = 4u;
    p[0] = vec2<f32>(0.0, 0.0);
    p[1] = vec2<f32>(1.0, 0.0);
    p[2] = vec2<f32>(1.0, 1.0);
    p[3] = vec2<f32>(0.0, 1.0);
    for (var e = 0u; e < 4u; e = e + 1u) {
        // Pixel-local coordinates keep f32 precision.
        let a = corner_of(t, poly, e) - origin;
        let b = corner_of(t, poly, (e + 1u) % 4u) - origin;
        let d = b - a;
        var q: array<vec2<f32>, 12>;
        var m = 0u;
        for (var i = 0u; i < n; i = i + 1u) {
            let cur = p[i];
            let nxt = p[(i + 1u) % n];
            // Inside: left of a→b in y-down coordinates with positive area, i.e. cross ≥ 0.
            let dc = d.x * (cur.y - a.y) - d.y * (cur.x - a.x);
            let dn = d.x * (nxt.y - a.y) - d.y * (nxt.x - a.x);
            if (dc >= 0.0) {
                q[m] = cur;
                m = m + 1u;
            }
            if ((dc >= 0.0) != (dn >= 0.0)) {
                q[m] = cur + (nxt - cur) * (dc / (dc - dn));
                m = m + 1u;
            }
        }
        n = m;
        if (n == 0u) {
            return 0.0;
        }
        for (var i = 0u; i < n; i = i + 1u) {
            p[i] = q[i];
        }
    }
    var area = 0.0;
    for (var i = 0u; i < n; i = i + 1u) {
        let a = p[i];
        let b = p[(i + 1u) % n];
        area = area + a.x * b.y - b.x * a.y;
    }
    return clamp(0.5 * area, 0.0, 1.0);
}

struct Shaded {
    color: vec4<f32>,
    depth: f32,
};

fn shade(in: Out) -> Shaded {
    let t = overlay.targets[in.target_index];
    let origin = floor(in.clip.xy);
    var rgb = vec3<f32>(0.0);
    var alpha = 0.0;
    var mark = 0.0;
    if (t.colors[3].w > 0.5) {
        mark = coverage(t, 3u, origin);
        rgb = rgb + mark * t.colors[3].rgb;
    }
    var best = 0.0;
    var plane = t.planes[0];
    for (var f = 0u; f < 3u; f = f + 1u) {
        if (t.colors[f].w > 0.5) {
            var a = coverage(t, f, origin);
            alpha = alpha + a;
            if (a > best) {
                best = a;
                plane = t.planes[f];
            }
            if (f == 0u) {
                // The mark lies inside face 0: that part of the face shows the mark's colour.
                a = max(a - mark, 0.0);
            }
            rgb = rgb + a * t.colors[f].rgb;
        }
    }
    if (alpha <= 0.0) {
        discard;
    }
    // Depth of the most covering face's plane along this pixel's ray, so that anything in front
    // of the cube (a finger, a plate) hides it pixel by pixel.
    let k = overlay.intrinsics;
    let ray = vec3<f32>((in.clip.x - 0.5 - k.z) / k.x, (in.clip.y - 0.5 - k.w) / k.y, 1.0);
    let z = plane.w / dot(plane.xyz, ray);
    let n = overlay.clip.x;
    let f = overlay.clip.y;
    var out: Shaded;
    out.color = vec4<f32>(rgb, min(alpha, 1.0));
    out.depth = clamp(f / (f - n) - f * n / ((f - n) * z), 0.0, 1.0);
    return out;
}

struct FragOut {
    @location(0) color: vec4<f32>,
    @builtin(frag_depth) depth: f32,
};

@fragment
fn fs_overlay(in: Out) -> FragOut {
    let s = shade(in);
    return FragOut(s.color, s.depth);
}

@fragment
fn fs_overlay_gray(in: Out) -> FragOut {
    let s = shade(in);
    let y = dot(s.color.rgb, vec3<f32>(0.299, 0.587, 0.114));
    return FragOut(vec4<f32>(y, y, y, s.color.a), s.depth);
}
