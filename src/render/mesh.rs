//! Unit meshes: a cube of edge 1, a cylinder of radius 1 and length 1 along z, a sphere of radius 1.

#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Vertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
}

pub struct MeshData {
    pub vertices: Vec<Vertex>,
    pub indices: Vec<u32>,
}

pub fn unit_box() -> MeshData {
    let mut vertices = Vec::with_capacity(24);
    let mut indices = Vec::with_capacity(36);
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let mut n = [0.0f32; 3];
            n[axis] = sign;
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let base = vertices.len() as u32;
            for (a, b) in [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)] {
                let mut p = [0.0f32; 3];
                p[axis] = 0.5 * sign;
                p[u] = a;
                p[v] = b;
                vertices.push(Vertex { position: p, normal: n });
            }
            // Counter-clockwise seen from outside (back faces are culled).
            if sign > 0.0 {
                indices.extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
            } else {
                indices.extend_from_slice(&[base, base + 2, base + 1, base, base + 3, base + 2]);
            }
        }
    }
    MeshData { vertices, indices }
}

pub fn unit_cylinder(segments: u32) -> MeshData {
    let mut vertices = Vec::new();
    let mut indices = Vec::new();
    let ring = |k: u32| {
        let a = k as f32 / segments as f32 * std::f32::consts::TAU;
        (a.cos(), a.sin())
    };
    for k in 0..segments {
        let (c0, s0) = ring(k);
        let (c1, s1) = ring(k + 1);
        let base = vertices.len() as u32;
        for (c, s, z) in [(c0, s0, -0.5), (c1, s1, -0.5), (c1, s1, 0.5), (c0, s0, 0.5)] {
            vertices.push(Vertex { position: [c, s, z], normal: [c, s, 0.0] });
        }
        indices.extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
        for z in [-0.5f32, 0.5] {
            let base = vertices.len() as u32;
            let n = [0.0, 0.0, 2.0 * z];
            vertices.push(Vertex { position: [0.0, 0.0, z], normal: n });
            vertices.push(Vertex { position: [c0, s0, z], normal: n });
            vertices.push(Vertex { position: [c1, s1, z], normal: n });
            if z > 0.0 {
                indices.extend_from_slice(&[base, base + 1, base + 2]);
            } else {
                indices.extend_from_slice(&[base, base + 2, base + 1]);
            }
        }
    }
    MeshData { vertices, indices }
}

pub fn unit_sphere(rings: u32, segments: u32) -> MeshData {
    let mut vertices = Vec::new();
    let mut indices = Vec::new();
    for r in 0..=rings {
        let phi = r as f32 / rings as f32 * std::f32::consts::PI;
        for s in 0..=segments {
            let th = s as f32 / segments as f32 * std::f32::consts::TAU;
            let p = [phi.sin() * th.cos(), phi.sin() * th.sin(), phi.cos()];
            vertices.push(Vertex { position: p, normal: p });
        }
    }
    let w = segments + 1;
    for r in 0..rings {
        for s in 0..segments {
            let a = r * w + s;
            indices.extend_from_slice(&[a, a + w, a + 1, a + 1, a + w, a + w + 1]);
        }
    }
    MeshData { vertices, indices }
}
