// Shared by the scene and target shaders (prepended to each).
//
// A vertex's position on the rasterizer's grid of 1/256 pixel, in the view's own image.
// `image`: the view's size (xy) and its place in the target it is drawn into whole (z: a
// stereo pair's right eye lies 640 px along its target). The vertex's pixel position there is
// computed as lavapipe's viewport transform computes it, rounded to the grid, moved back to
// the view's own image, and returned in clip space. The rasterizer then adds the viewport's
// actual offset, a whole number of pixels (the right eye's 640 px; for a window of the image,
// an area of interest, the offset that lands it in its small target), and rounds to the same
// grid: a grid point plus whole pixels is exact in f32, so every vertex lands on the same grid
// point of the image whatever the offset, and a window's pixels are the whole image's, byte
// for byte. (Without it, the f32 sum with the offset may round a vertex to the neighbouring
// grid point, and a pixel centre on that edge changes sides.) 1/256 pixel is lavapipe's
// subpixel precision and the finest that GPUs use. Vertices behind the camera are left to the
// clipper. Where the clipper makes new vertices (triangles that leave the view), it does so
// from these positions: an edge pixel there may differ from a rendering without this step.
fn on_pixel_grid(c: vec4<f32>, image: vec4<f32>) -> vec4<f32> {
    if (!(c.w > 0.0)) {
        return c;
    }
    let size = image.xy;
    let inv = 1.0 / c.w;
    let half = 0.5 * size;
    let px = vec2<f32>(c.x * inv * half.x + (image.z + half.x), c.y * inv * (-half.y) + half.y);
    let snapped = round(px * 256.0) / 256.0 - vec2<f32>(image.z, 0.0);
    let back = vec2<f32>(snapped.x * 2.0 / size.x - 1.0, 1.0 - snapped.y * 2.0 / size.y);
    return vec4<f32>(back * c.w, c.z, c.w);
}
