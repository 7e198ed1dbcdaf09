// The target cube drawn with analytic pixel coverage: a sensor that integrates light over each
// pixel's square (a box filter), at the cost of one sample per pixel.
//
// The CPU projects the cube's visible faces (and the mark on the top face) into the image. Per
// pixel, this shader computes the fraction of the pixel's square that each face covers. Along an
// edge that fraction is the exact box filter of a half-plane (a closed form in the pixel centre's
// distance to the edge and the edge's direction); where two edges of one face meet inside a pixel
// (its corners) the two fractions multiply, an approximation confined to the few pixels at the
// corners, which the corner detector's line fits leave out. Visible faces of a convex body do not
// overlap, so the pixel's colour is Σ coverage·colour plus (1 − Σ coverage) of what lies behind:
// premultiplied "over" blending.
//
// Only the pixels that an edge crosses need that arithmetic. The CPU (src/render/overlay.rs)
// draws two sets of triangles: the interior of each polygon, the pixels it wholly covers, with
// its flat colour and interpolated depth (fs_interior*: the rasterizer's fast path); and a rim
// three quarters of a pixel wide on either side of every edge with the coverage shader
// (fs_overlay*). Rim and interior meet edge to edge; where a pixel's square is wholly inside a
// polygon both would give it the same bytes. Rims overlap
// one another at corners and along shared edges: the rim pass writes its depth and tests Less, so
// the first rim triangle to reach a pixel draws it and the others (same depth) do not blend it a
// second time.
// The code is straight-line on purpose: a software rasterizer runs every branch for every pixel.

struct Target {
    // Four polygons of four corners each, framebuffer pixels (y down), counter-clockwise on screen
    // (positive shoelace area): two corners per vec4. Polygon 3 is the mark, inside polygon 0.
    pts: array<vec4<f32>, 8>,
    // rgb colour, w = 1 when the polygon is present.
    colors: array<vec4<f32>, 4>,
    // x: depth (0..1) of the cube's nearest vertex.
    depth: vec4<f32>,
    // Plane of each face polygon in the camera's optical frame: n·X = w.
    planes: array<vec4<f32>, 3>,
    // Edge k of polygon p as lines[4p + k] = (nx, ny, c, 0): n·x + c is the distance (pixels) of
    // framebuffer point x inside the edge.
    lines: array<vec4<f32>, 16>,
    // A tag on polygon 0 (src/render/overlay.rs: TagGpu): the homography rows from the
    // framebuffer to its cells, its code's bits (0–31, 32–35), its ink's colour.
    tag_h: array<vec4<f32>, 3>,
    tag_bits: vec4<u32>,
    tag_ink: vec4<f32>,
};

// One target as one view sees it. Each target is drawn with its own slot of the view's uniform
// buffer (a dynamic offset): read without an index, the same for every pixel of a draw, so a
// software rasterizer loads it once rather than per pixel.
struct Overlay {
    cube: Target,
    // x, y: the view's size.
    size: vec4<f32>,
    // fx, fy, cx, cy of the view.
    intrinsics: vec4<f32>,
    // near, far planes.
    clip: vec4<f32>,
    // x, y: the view's top-left corner in its target (a stereo pair shares one, side by side).
    origin: vec4<f32>,
};

@group(0) @binding(0) var<uniform> overlay: Overlay;

struct Out {
    @builtin(position) clip: vec4<f32>,
};

struct VertexIn {
    // Clip-space position, w = 1.
    @location(0) position: vec4<f32>,
    // x: target index (its uniform slot), y: polygon (the interior's colour).
    @location(1) ids: vec4<u32>,
};

@vertex
fn vs_overlay(in: VertexIn) -> Out {
    var out: Out;
    out.clip = on_pixel_grid(in.position, overlay.size);
    return out;
}

struct InteriorOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) color: vec3<f32>,
};

@vertex
fn vs_interior(in: VertexIn) -> InteriorOut {
    var out: InteriorOut;
    out.clip = on_pixel_grid(in.position, overlay.size);
    out.color = overlay.cube.colors[in.ids.y].rgb;
    return out;
}

// A wholly covered pixel: the coverage shader would give this polygon's colour with alpha 1.
@fragment
fn fs_interior(in: InteriorOut) -> @location(0) vec4<f32> {
    return vec4<f32>(in.color, 1.0);
}

@fragment
fn fs_interior_gray(in: InteriorOut) -> @location(0) vec4<f32> {
    let y = dot(in.color, vec3<f32>(0.299, 0.587, 0.114));
    return vec4<f32>(y, y, y, 1.0);
}

// The box-filtered coverage of the pixel square centred at distance d inside a half-plane whose
// unit normal is n: 0 far outside, 1 far inside, quadratic where a pixel corner crosses the edge.
fn half_plane(d: f32, n: vec2<f32>) -> f32 {
    // (An absent polygon has zero normals: a small floor keeps its coverage 0 rather than NaN.)
    let a = max(max(abs(n.x), abs(n.y)), 1e-6);
    let b = min(abs(n.x), abs(n.y));
    let t = clamp(d + 0.5 * (a + b), 0.0, a + b);
    let ramp = (t - 0.5 * b) / a;
    let toe = t * t / (2.0 * a * max(b, 1e-6));
    let shoulder = 1.0 - (a + b - t) * (a + b - t) / (2.0 * a * max(b, 1e-6));
    return select(select(ramp, shoulder, t > a), toe, t < b);
}

// Coverage of the pixel centred at x by polygon p: the product of its four edges' half-planes.
fn coverage(p: u32, x: vec2<f32>) -> f32 {
    var c = 1.0;
    for (var k = 0u; k < 4u; k = k + 1u) {
        let l = overlay.cube.lines[4u * p + k];
        c = c * half_plane(dot(l.xy, x) + l.z, l.xy);
    }
    return c;
}

// Whether tag cell (column u, row v) is white: outside the black square the face's white, its
// border black, its data cells the code's (bit 35 − (6 (v − 1) + u − 1), 1 = white: the layout
// of src/vision/tags.rs).
fn tag_white(u: i32, v: i32) -> f32 {
    let inside = u >= 0 && v >= 0 && u <= 7 && v <= 7;
    let data = u >= 1 && v >= 1 && u <= 6 && v <= 6;
    let b = u32(max(35 - (6 * (v - 1) + (u - 1)), 0));
    let word = select(overlay.cube.tag_bits.x, overlay.cube.tag_bits.y, b >= 32u);
    let bit = f32((word >> (b & 31u)) & 1u);
    return select(1.0, select(0.0, bit, data), inside);
}

// The fraction of the pixel centred at x on the side u < line of the tag's grid line u = line,
// given u at the centre and its gradient (pixels⁻¹): the half-plane's box filter.
fn below(line: f32, u: f32, g: vec2<f32>) -> f32 {
    let len = max(length(g), 1e-6);
    return half_plane((line - u) / len, g / len);
}

// The tag's colour over the pixel centred at x (framebuffer): its cells box-filtered over the
// pixel, the cells of the 3 × 3 around the centre's each weighted by the product of its column's
// and its row's share (exact along a grid line, the product's approximation where two cross;
// normalized, for cells smaller than a pixel and a half).
fn tag_color(x: vec2<f32>, face: vec3<f32>) -> vec3<f32> {
    let t = overlay.cube;
    let p = vec3<f32>(x, 1.0);
    let a = dot(t.tag_h[0].xyz, p);
    let b = dot(t.tag_h[1].xyz, p);
    let c = dot(t.tag_h[2].xyz, p);
    let u = a / c;
    let v = b / c;
    let gu = (t.tag_h[0].xy * c - a * t.tag_h[2].xy) / (c * c);
    let gv = (t.tag_h[1].xy * c - b * t.tag_h[2].xy) / (c * c);
    let iu = floor(u);
    let iv = floor(v);
    let cu = array<f32, 3>(
        below(iu, u, gu) - below(iu - 1.0, u, gu),
        below(iu + 1.0, u, gu) - below(iu, u, gu),
        below(iu + 2.0, u, gu) - below(iu + 1.0, u, gu),
    );
    let cv = array<f32, 3>(
        below(iv, v, gv) - below(iv - 1.0, v, gv),
        below(iv + 1.0, v, gv) - below(iv, v, gv),
        below(iv + 2.0, v, gv) - below(iv + 1.0, v, gv),
    );
    var white = 0.0;
    var total = 0.0;
    for (var j = 0; j < 3; j = j + 1) {
        for (var k = 0; k < 3; k = k + 1) {
            let w = cu[j] * cv[k];
            white = white + w * tag_white(i32(iu) + j - 1, i32(iv) + k - 1);
            total = total + w;
        }
    }
    let share = white / max(total, 1e-6);
    return mix(t.tag_ink.rgb, face, share);
}

struct Shaded {
    color: vec4<f32>,
    depth: f32,
};

fn shade(in: Out) -> Shaded {
    return shade_with(in, false);
}

// `tagged`: polygon 0 shows the tag (tag_color) rather than its flat colour.
fn shade_with(in: Out, tagged: bool) -> Shaded {
    let x = in.clip.xy - overlay.origin.xy;
    let mark = coverage(3u, x) * overlay.cube.colors[3].w;
    var rgb = mark * overlay.cube.colors[3].rgb;
    var alpha = 0.0;
    var best = 0.0;
    var best_face = 0u;
    for (var f = 0u; f < 3u; f = f + 1u) {
        let color = overlay.cube.colors[f];
        let a = coverage(f, x) * color.w;
        alpha = alpha + a;
        if (a > best) {
            best = a;
            best_face = f;
        }
        // The mark lies inside face 0: that part of face 0 shows the mark's colour.
        let own = select(a, max(a - mark, 0.0), f == 0u);
        var face = color.rgb;
        if (tagged && f == 0u) {
            face = tag_color(x, color.rgb);
        }
        rgb = rgb + own * face;
    }
    if (alpha <= 0.0) {
        discard;
    }
    return finish(in, vec4<f32>(rgb, min(alpha, 1.0)), overlay.cube.planes[best_face]);
}

fn finish(in: Out, color: vec4<f32>, plane: vec4<f32>) -> Shaded {
    // Depth of the most covering face's plane along this pixel's ray, so that anything in front
    // of the cube (a finger, a plate) hides it pixel by pixel.
    let k = overlay.intrinsics;
    let x = in.clip.xy - overlay.origin.xy;
    let ray = vec3<f32>((x.x - 0.5 - k.z) / k.x, (x.y - 0.5 - k.w) / k.y, 1.0);
    let z = plane.w / dot(plane.xyz, ray);
    let n = overlay.clip.x;
    let f = overlay.clip.y;
    var out: Shaded;
    out.color = color;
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

// A tagged target: its top face (polygon 0) shows the tag, the rest as above.
@fragment
fn fs_overlay_tag(in: Out) -> FragOut {
    let s = shade_with(in, true);
    return FragOut(s.color, s.depth);
}

@fragment
fn fs_overlay_tag_gray(in: Out) -> FragOut {
    let s = shade_with(in, true);
    let y = dot(s.color.rgb, vec3<f32>(0.299, 0.587, 0.114));
    return FragOut(vec4<f32>(y, y, y, s.color.a), s.depth);
}

struct TaggedInteriorOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) color: vec3<f32>,
    @location(1) @interpolate(flat) polygon: u32,
};

@vertex
fn vs_interior_tag(in: VertexIn) -> TaggedInteriorOut {
    var out: TaggedInteriorOut;
    out.clip = on_pixel_grid(in.position, overlay.size);
    out.color = overlay.cube.colors[in.ids.y].rgb;
    out.polygon = in.ids.y;
    return out;
}

fn interior_tag(in: TaggedInteriorOut) -> vec3<f32> {
    if (in.polygon == 0u) {
        return tag_color(in.clip.xy - overlay.origin.xy, in.color);
    }
    return in.color;
}

@fragment
fn fs_interior_tag(in: TaggedInteriorOut) -> @location(0) vec4<f32> {
    return vec4<f32>(interior_tag(in), 1.0);
}

@fragment
fn fs_interior_tag_gray(in: TaggedInteriorOut) -> @location(0) vec4<f32> {
    let y = dot(interior_tag(in), vec3<f32>(0.299, 0.587, 0.114));
    return vec4<f32>(y, y, y, 1.0);
}
