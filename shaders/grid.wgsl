// Shared by the scene and target shaders (prepended to each).
//
// A vertex's position on the rasterizer's grid of 1/256 pixel, in the view's own image: the
// pixel position of clip position `c` in a `size` image, rounded to the grid, back in clip
// space. The rasterizer then adds the viewport's offset, a whole number of pixels (a stereo
// pair's right eye lies 640 px along its target; a window of the image, an area of interest,
// lies left of and above its small target), and rounds to the same grid: a grid point plus
// whole pixels is exact in f32, so every vertex lands on the same grid point of the image
// whatever the offset, and a window's pixels are the whole image's, byte for byte. (Without
// it, the f32 sum with the offset may round a vertex to the neighbouring grid point, and a
// pixel centre on that edge changes sides.) 1/256 pixel is lavapipe's subpixel precision and
// the finest that GPUs use. Vertices behind the camera are left to the clipper.
fn on_pixel_grid(c: vec4<f32>, size: vec2<f32>) -> vec4<f32> {
    if (!(c.w > 0.0)) {
        return c;
    }
    let ndc = c.xy / c.w;
    let px = vec2<f32>((ndc.x + 1.0) * 0.5 * size.x, (1.0 - ndc.y) * 0.5 * size.y);
    let snapped = round(px * 256.0) / 256.0;
    let back = vec2<f32>(snapped.x * 2.0 / size.x - 1.0, 1.0 - snapped.y * 2.0 / size.y);
    return vec4<f32>(back * c.w, c.z, c.w);
}
