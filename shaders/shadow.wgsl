// The shadow maps' depth pass: every instanced shape and mesh, from one light, depth only.

struct ShadowView {
    clip_from_world: mat4x4<f32>,
};

@group(0) @binding(0) var<uniform> shadow_view: ShadowView;

struct ShadowIn {
    @location(0) position: vec3<f32>,
    @location(2) m0: vec4<f32>,
    @location(3) m1: vec4<f32>,
    @location(4) m2: vec4<f32>,
    @location(5) m3: vec4<f32>,
};

@vertex
fn vs_shadow(in: ShadowIn) -> @builtin(position) vec4<f32> {
    let model = mat4x4<f32>(in.m0, in.m1, in.m2, in.m3);
    return shadow_view.clip_from_world * (model * vec4<f32>(in.position, 1.0));
}
