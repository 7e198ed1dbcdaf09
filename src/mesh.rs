//! Triangle meshes: the geometry of a robot description's mesh visuals, shared by the robot
//! model that carries them, the renderer that keeps each one on the device once, and the ray
//! caster that gives depth and occlusion truth. Pure data and geometry: reading mesh files is
//! the robot module's (`robot::urdf`), drawing them the renderer's.
//!
//! A mesh is immutable once built and shared behind an [`Arc`](std::sync::Arc); its
//! [`TriMesh::id`] is unique for the life of the process, so a renderer can tell a mesh it has
//! already uploaded from a new one without comparing triangles.

use std::sync::atomic::{AtomicU64, Ordering};

use nalgebra::{Point3, Vector3};
use thiserror::Error;

/// Why triangles do not make a mesh.
#[derive(Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum MeshError {
    #[error("the mesh has no triangles of non-zero area")]
    Empty,
    #[error("triangle {triangle} names vertex {index}, but the mesh has {vertices} vertices")]
    IndexOutOfRange { triangle: usize, index: u32, vertices: usize },
    #[error("vertex {0} has a coordinate that is not a finite number")]
    NotFinite(usize),
    #[error("{got} texture coordinates for {vertices} vertices")]
    TexCoordCount { got: usize, vertices: usize },
    #[error("a {width}×{height} texture needs {expected} bytes of RGBA, got {got}")]
    TextureSize { width: u32, height: u32, expected: usize, got: usize },
}

/// An RGBA8 image (rows top to bottom, sRGB as stored) that a mesh's texture coordinates
/// index: u across, v up from the image's bottom row (the convention of OBJ and COLLADA).
#[derive(Debug)]
pub struct Texture {
    id: u64,
    width: u32,
    height: u32,
    rgba: Vec<u8>,
}

impl Texture {
    pub fn new(width: u32, height: u32, rgba: Vec<u8>) -> Result<Texture, MeshError> {
        let expected = 4 * width as usize * height as usize;
        if width == 0 || height == 0 || rgba.len() != expected {
            return Err(MeshError::TextureSize { width, height, expected, got: rgba.len() });
        }
        Ok(Texture { id: NEXT_ID.fetch_add(1, Ordering::Relaxed), width, height, rgba })
    }

    /// Unique for the life of the process (shared with the meshes' ids).
    pub fn id(&self) -> u64 {
        self.id
    }

    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    pub fn rgba(&self) -> &[u8] {
        &self.rgba
    }
}

/// Textures are equal when they are the same texture (the same [`Texture::id`]).
impl PartialEq for Texture {
    fn eq(&self, other: &Self) -> bool {
        self.id == other.id
    }
}

/// A triangle mesh in its own frame (metres), triangles counter-clockwise seen from outside.
#[derive(Debug)]
pub struct TriMesh {
    id: u64,
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    /// Texture coordinates, one per position, or none.
    uvs: Vec<[f32; 2]>,
    triangles: Vec<[u32; 3]>,
    lower: [f32; 3],
    upper: [f32; 3],
    closed: bool,
    bvh: Bvh,
}

/// Meshes are equal when they are the same mesh (the same [`TriMesh::id`]).
impl PartialEq for TriMesh {
    fn eq(&self, other: &Self) -> bool {
        self.id == other.id
    }
}

static NEXT_ID: AtomicU64 = AtomicU64::new(1);

impl TriMesh {
    /// A mesh from vertex positions, optional per-vertex normals and triangles (indices into
    /// the positions). Triangles of zero area are dropped (they cover no pixel). Normals that
    /// are missing, of the wrong count or not all of non-zero length are replaced by each
    /// triangle's own (flat) normal, which splits the vertices per triangle.
    pub fn new(
        positions: Vec<[f32; 3]>,
        normals: Option<Vec<[f32; 3]>>,
        triangles: Vec<[u32; 3]>,
    ) -> Result<TriMesh, MeshError> {
        TriMesh::textured(positions, normals, None, triangles)
    }

    /// [`TriMesh::new`] with texture coordinates, one per position (u, v: see [`Texture`]).
    pub fn textured(
        positions: Vec<[f32; 3]>,
        normals: Option<Vec<[f32; 3]>>,
        uvs: Option<Vec<[f32; 2]>>,
        triangles: Vec<[u32; 3]>,
    ) -> Result<TriMesh, MeshError> {
        let uvs = uvs.unwrap_or_default();
        if !uvs.is_empty() && uvs.len() != positions.len() {
            return Err(MeshError::TexCoordCount { got: uvs.len(), vertices: positions.len() });
        }
        if let Some(i) = positions.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
            return Err(MeshError::NotFinite(i));
        }
        for (t, tri) in triangles.iter().enumerate() {
            if let Some(&index) = tri.iter().find(|&&i| i as usize >= positions.len()) {
                return Err(MeshError::IndexOutOfRange { triangle: t, index, vertices: positions.len() });
            }
        }
        let p = |i: u32| Vector3::from(positions[i as usize]).cast::<f64>();
        let face_normal = |t: &[u32; 3]| (p(t[1]) - p(t[0])).cross(&(p(t[2]) - p(t[0])));
        let triangles: Vec<[u32; 3]> = triangles.into_iter().filter(|t| face_normal(t).norm() > 0.0).collect();
        if triangles.is_empty() {
            return Err(MeshError::Empty);
        }
        let usable = |n: &Vec<[f32; 3]>| {
            n.len() == positions.len()
                && n.iter().all(|v| v.iter().all(|c| c.is_finite()) && Vector3::from(*v).norm() > 1e-12)
        };
        let (positions, normals, uvs, triangles) = match normals {
            Some(n) if usable(&n) => {
                let n = n.iter().map(|v| Vector3::from(*v).normalize().into()).collect();
                (positions, n, uvs, triangles)
            }
            _ => {
                let mut flat_positions = Vec::with_capacity(3 * triangles.len());
                let mut flat_normals = Vec::with_capacity(3 * triangles.len());
                let mut flat_uvs = Vec::with_capacity(if uvs.is_empty() { 0 } else { 3 * triangles.len() });
                for t in &triangles {
                    let n: [f32; 3] = face_normal(t).normalize().cast::<f32>().into();
                    for &i in t {
                        flat_positions.push(positions[i as usize]);
                        flat_normals.push(n);
                        if !uvs.is_empty() {
                            flat_uvs.push(uvs[i as usize]);
                        }
                    }
                }
                let flat = (0..triangles.len() as u32).map(|k| [3 * k, 3 * k + 1, 3 * k + 2]).collect();
                (flat_positions, flat_normals, flat_uvs, flat)
            }
        };
        let mut lower = [f32::INFINITY; 3];
        let mut upper = [f32::NEG_INFINITY; 3];
        for t in &triangles {
            for &i in t {
                for a in 0..3 {
                    lower[a] = lower[a].min(positions[i as usize][a]);
                    upper[a] = upper[a].max(positions[i as usize][a]);
                }
            }
        }
        let closed = is_closed(&positions, &triangles);
        let bvh = Bvh::build(&positions, &triangles);
        Ok(TriMesh {
            id: NEXT_ID.fetch_add(1, Ordering::Relaxed),
            positions,
            normals,
            uvs,
            triangles,
            lower,
            upper,
            closed,
            bvh,
        })
    }

    /// An axis-aligned box of edge lengths `size`, centred on the origin: 12 triangles.
    #[expect(clippy::expect_used, reason = "a unit box has eight distinct corners and twelve non-degenerate triangles")]
    pub fn cuboid(size: Vector3<f64>) -> TriMesh {
        let h = (size / 2.0).cast::<f32>();
        let positions = (0..8)
            .map(|i| {
                [
                    if i & 1 == 0 { -h.x } else { h.x },
                    if i & 2 == 0 { -h.y } else { h.y },
                    if i & 4 == 0 { -h.z } else { h.z },
                ]
            })
            .collect();
        // Two triangles per face, counter-clockwise seen from outside.
        let triangles = vec![
            [0, 2, 3],
            [0, 3, 1], // −z
            [4, 5, 7],
            [4, 7, 6], // +z
            [0, 1, 5],
            [0, 5, 4], // −y
            [2, 6, 7],
            [2, 7, 3], // +y
            [0, 4, 6],
            [0, 6, 2], // −x
            [1, 3, 7],
            [1, 7, 5], // +x
        ];
        TriMesh::new(positions, None, triangles).expect("a box with non-zero edges is a mesh")
    }

    /// The mesh mirrored in the planes whose axes `flip` names (x, y, z): positions and normals
    /// negated there, and, for an odd number of flips, each triangle's winding reversed so that
    /// it stays counter-clockwise from outside. A new mesh (its own id).
    #[expect(clippy::expect_used, reason = "a unit box has eight distinct corners and twelve non-degenerate triangles")]
    pub fn mirrored(&self, flip: [bool; 3]) -> TriMesh {
        let sign = flip.map(|f| if f { -1.0f32 } else { 1.0 });
        let apply = |v: &[f32; 3]| [v[0] * sign[0], v[1] * sign[1], v[2] * sign[2]];
        let odd = flip.iter().filter(|f| **f).count() % 2 == 1;
        let triangles = self.triangles.iter().map(|&[a, b, c]| if odd { [a, c, b] } else { [a, b, c] }).collect();
        let uvs = (!self.uvs.is_empty()).then(|| self.uvs.clone());
        TriMesh::textured(
            self.positions.iter().map(apply).collect(),
            Some(self.normals.iter().map(apply).collect()),
            uvs,
            triangles,
        )
        .expect("a mirror image of a mesh is a mesh")
    }

    /// Unique for the life of the process.
    pub fn id(&self) -> u64 {
        self.id
    }

    pub fn positions(&self) -> &[[f32; 3]] {
        &self.positions
    }

    /// Unit normals, one per position.
    pub fn normals(&self) -> &[[f32; 3]] {
        &self.normals
    }

    /// Texture coordinates, one per position; empty when the mesh has none.
    pub fn uvs(&self) -> &[[f32; 2]] {
        &self.uvs
    }

    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The corners of the axis-aligned bounding box, lower and upper.
    pub fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        (Point3::from(self.lower).cast(), Point3::from(self.upper).cast())
    }

    /// Whether every edge joins exactly two triangles that run it in opposite directions (a
    /// closed, consistently wound surface): then its back faces never show and need not be
    /// drawn; an open mesh is drawn from both sides.
    pub fn is_closed(&self) -> bool {
        self.closed
    }

    /// The smallest t > 0 at which `origin + t·dir` meets a triangle (either side), in the
    /// mesh's frame.
    pub fn ray_hit(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        self.bvh.first_hit(&self.positions, &self.triangles, origin, dir)
    }
}

/// Whether each directed edge occurs once and its reverse once, vertices taken by position
/// (files often repeat a vertex per triangle).
fn is_closed(positions: &[[f32; 3]], triangles: &[[u32; 3]]) -> bool {
    use std::collections::HashMap;
    let mut welded: HashMap<[u32; 3], u32> = HashMap::with_capacity(positions.len());
    let id: Vec<u32> = positions
        .iter()
        .map(|p| {
            let key = p.map(|c| (c + 0.0).to_bits());
            let next = welded.len() as u32;
            *welded.entry(key).or_insert(next)
        })
        .collect();
    let mut edges: HashMap<(u32, u32), u32> = HashMap::with_capacity(3 * triangles.len());
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (id[t[k] as usize], id[t[(k + 1) % 3] as usize]);
            if a == b {
                return false;
            }
            *edges.entry((a, b)).or_insert(0) += 1;
        }
    }
    edges.iter().all(|(&(a, b), &n)| n == 1 && edges.get(&(b, a)) == Some(&1))
}

/// A bounding volume hierarchy over a mesh's triangles: boxes split at the median centroid
/// along their longest axis, at most `LEAF` triangles a leaf.
#[derive(Debug)]
struct Bvh {
    nodes: Vec<Node>,
    /// Triangle indices, each leaf a contiguous run.
    order: Vec<u32>,
}

#[derive(Debug, Clone, Copy)]
struct Node {
    lower: [f32; 3],
    upper: [f32; 3],
    /// A leaf: its first entry in `order` and its count; an inner node: the index of its
    /// first child (the second follows it) and count 0.
    start: u32,
    count: u32,
}

const LEAF: usize = 4;

impl Bvh {
    fn build(positions: &[[f32; 3]], triangles: &[[u32; 3]]) -> Bvh {
        let centroid = |t: u32| {
            let tri = triangles[t as usize];
            let mut c = [0f32; 3];
            for i in tri {
                for a in 0..3 {
                    c[a] += positions[i as usize][a] / 3.0;
                }
            }
            c
        };
        let mut order: Vec<u32> = (0..triangles.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * triangles.len() / LEAF + 1);
        // (node index, range of `order`) still to split.
        let mut todo = vec![(0usize, 0usize, order.len())];
        nodes.push(Node { lower: [0.0; 3], upper: [0.0; 3], start: 0, count: 0 });
        while let Some((n, lo, hi)) = todo.pop() {
            let (mut lower, mut upper) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
            let (mut clower, mut cupper) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
            for &t in &order[lo..hi] {
                for i in triangles[t as usize] {
                    for a in 0..3 {
                        lower[a] = lower[a].min(positions[i as usize][a]);
                        upper[a] = upper[a].max(positions[i as usize][a]);
                    }
                }
                let c = centroid(t);
                for a in 0..3 {
                    clower[a] = clower[a].min(c[a]);
                    cupper[a] = cupper[a].max(c[a]);
                }
            }
            nodes[n].lower = lower;
            nodes[n].upper = upper;
            #[expect(clippy::unwrap_used, reason = "max_by over 0..3 always has an element")]
            let axis = (0..3).max_by(|&a, &b| (cupper[a] - clower[a]).total_cmp(&(cupper[b] - clower[b]))).unwrap();
            if hi - lo <= LEAF || !(cupper[axis] > clower[axis]) {
                nodes[n].start = lo as u32;
                nodes[n].count = (hi - lo) as u32;
                continue;
            }
            let mid = (lo + hi) / 2;
            order[lo..hi].select_nth_unstable_by(mid - lo, |&a, &b| centroid(a)[axis].total_cmp(&centroid(b)[axis]));
            let first = nodes.len();
            nodes.push(Node { lower, upper, start: 0, count: 0 });
            nodes.push(Node { lower, upper, start: 0, count: 0 });
            nodes[n].start = first as u32;
            todo.push((first + 1, mid, hi));
            todo.push((first, lo, mid));
        }
        Bvh { nodes, order }
    }

    fn first_hit(
        &self,
        positions: &[[f32; 3]],
        triangles: &[[u32; 3]],
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
    ) -> Option<f64> {
        let inv = dir.map(|d| 1.0 / d);
        let mut best = f64::INFINITY;
        let mut stack = Vec::with_capacity(64);
        stack.push(0usize);
        while let Some(n) = stack.pop() {
            let node = self.nodes[n];
            // Slab test against the node's box, within (0, best).
            let (mut t0, mut t1) = (0.0f64, best);
            for a in 0..3 {
                let lo = (node.lower[a] as f64 - origin[a]) * inv[a];
                let hi = (node.upper[a] as f64 - origin[a]) * inv[a];
                let (near, far) = if lo <= hi { (lo, hi) } else { (hi, lo) };
                // NaN (a ray in the slab's plane, 0·∞) leaves the bound as it was.
                t0 = if near > t0 { near } else { t0 };
                t1 = if far < t1 { far } else { t1 };
            }
            if t0 > t1 {
                continue;
            }
            if node.count == 0 {
                stack.push(node.start as usize + 1);
                stack.push(node.start as usize);
                continue;
            }
            for &t in &self.order[node.start as usize..(node.start + node.count) as usize] {
                let [a, b, c] = triangles[t as usize].map(|i| Vector3::from(positions[i as usize]).cast::<f64>());
                if let Some(t) = ray_triangle(origin, dir, &a, &b, &c) {
                    best = best.min(t);
                }
            }
        }
        best.is_finite().then_some(best)
    }
}

/// Möller–Trumbore: where the ray meets the triangle (either side), t > 0.
fn ray_triangle(
    origin: &Point3<f64>,
    dir: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    c: &Vector3<f64>,
) -> Option<f64> {
    let (e1, e2) = (b - a, c - a);
    let p = dir.cross(&e2);
    let det = e1.dot(&p);
    if det.abs() < 1e-300 {
        return None;
    }
    let s = origin.coords - a;
    let u = s.dot(&p) / det;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(&e1);
    let v = dir.dot(&q) / det;
    if !(v >= 0.0 && u + v <= 1.0) {
        return None;
    }
    let t = e2.dot(&q) / det;
    (t > 0.0).then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_is_closed_and_rays_meet_its_faces() {
        let m = TriMesh::cuboid(Vector3::new(0.2, 0.4, 0.1));
        assert!(m.is_closed());
        assert_eq!(m.triangles().len(), 12);
        let (lo, hi) = m.bounds();
        assert!(
            (lo - Point3::new(-0.1, -0.2, -0.05)).norm() < 1e-7 && (hi - Point3::new(0.1, 0.2, 0.05)).norm() < 1e-7
        );
        let t = m.ray_hit(&Point3::new(0.03, 0.07, 1.0), &-Vector3::z()).unwrap();
        assert!((t - 0.95).abs() < 1e-7, "{t}");
        // From inside, the far wall; along a diagonal, the face it meets first.
        let t = m.ray_hit(&Point3::origin(), &Vector3::x()).unwrap();
        assert!((t - 0.1).abs() < 1e-7, "{t}");
        let d = Vector3::new(1.0, 1.0, 1.0);
        let t = m.ray_hit(&Point3::origin(), &d).unwrap();
        assert!((t - 0.05).abs() < 1e-7, "{t}");
        assert_eq!(m.ray_hit(&Point3::new(0.5, 0.0, 1.0), &-Vector3::z()), None);
        assert_eq!(m.ray_hit(&Point3::new(0.0, 0.0, 1.0), &Vector3::z()), None, "behind the ray's origin");
    }

    #[test]
    fn a_mirrored_mesh_stays_closed_and_wound_from_outside() {
        let m = TriMesh::new(
            TriMesh::cuboid(Vector3::new(0.2, 0.1, 0.1)).positions().iter().map(|p| [p[0] + 0.3, p[1], p[2]]).collect(),
            None,
            (0..12u32).map(|k| [3 * k, 3 * k + 1, 3 * k + 2]).collect(),
        )
        .unwrap();
        for flip in [[true, false, false], [true, true, false], [true, true, true]] {
            let r = m.mirrored(flip);
            assert!(r.is_closed() && r.id() != m.id());
            let (lo, hi) = r.bounds();
            let x = if flip[0] { (-0.4, -0.2) } else { (0.2, 0.4) };
            assert!((lo.x - x.0).abs() < 1e-6 && (hi.x - x.1).abs() < 1e-6, "{lo} {hi}");
            // Every triangle's winding agrees with its normal: outward.
            for t in r.triangles() {
                let p = t.map(|i| Vector3::from(r.positions()[i as usize]).cast::<f64>());
                let n = Vector3::from(r.normals()[t[0] as usize]).cast::<f64>();
                assert!((p[1] - p[0]).cross(&(p[2] - p[0])).dot(&n) > 0.0, "{flip:?}");
            }
        }
    }

    #[test]
    fn an_open_or_inconsistent_mesh_is_not_closed() {
        let quad = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]];
        let m = TriMesh::new(quad.clone(), None, vec![[0, 1, 2], [0, 2, 3]]).unwrap();
        assert!(!m.is_closed());
        // Two copies of a triangle with the same winding: every edge twice the same way.
        let m = TriMesh::new(quad, None, vec![[0, 1, 2], [0, 1, 2]]).unwrap();
        assert!(!m.is_closed());
    }

    #[test]
    fn bad_triangles_are_refused_or_dropped() {
        let p = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
        assert_eq!(TriMesh::new(p.clone(), None, vec![[0, 1, 2]]).unwrap_err(), MeshError::Empty);
        assert_eq!(
            TriMesh::new(p.clone(), None, vec![[0, 1, 3]]).unwrap_err(),
            MeshError::IndexOutOfRange { triangle: 0, index: 3, vertices: 3 }
        );
        let mut q = p;
        q[1][2] = f32::NAN;
        assert_eq!(TriMesh::new(q, None, vec![[0, 1, 2]]).unwrap_err(), MeshError::NotFinite(1));
    }

    #[test]
    fn normals_are_kept_when_usable_and_flat_otherwise() {
        let p = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let smooth = vec![[0.0, 0.0, 2.0], [0.0, 0.6, 0.8], [0.6, 0.0, 0.8]];
        let m = TriMesh::new(p.clone(), Some(smooth), vec![[0, 1, 2]]).unwrap();
        assert_eq!(m.normals(), &[[0.0, 0.0, 1.0], [0.0, 0.6, 0.8], [0.6, 0.0, 0.8]]);
        let m = TriMesh::new(p.clone(), Some(vec![[0.0; 3]; 3]), vec![[0, 1, 2]]).unwrap();
        assert_eq!(m.normals(), &[[0.0, 0.0, 1.0]; 3], "zero normals: the face's own");
        // Clockwise seen from +z: the flat normal follows the winding.
        let m = TriMesh::new(p, None, vec![[0, 2, 1]]).unwrap();
        assert_eq!(m.normals(), &[[0.0, 0.0, -1.0]; 3]);
    }

    #[test]
    fn the_hierarchy_finds_what_every_triangle_tried_finds() {
        // A bumpy sheet of 2 × 40 × 40 triangles, rays from above at random points.
        use rand::{Rng, SeedableRng};
        let n = 41;
        let height = |i: usize, j: usize| (0.3 * i as f32).sin() * (0.2 * j as f32).cos() * 0.1;
        let positions: Vec<[f32; 3]> =
            (0..n * n).map(|k| [(k % n) as f32 * 0.025, (k / n) as f32 * 0.025, height(k % n, k / n)]).collect();
        let mut triangles = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let k = (j * n + i) as u32;
                triangles.push([k, k + 1, k + n as u32 + 1]);
                triangles.push([k, k + n as u32 + 1, k + n as u32]);
            }
        }
        let m = TriMesh::new(positions, None, triangles).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..300 {
            let o = Point3::new(rng.random_range(-0.1..1.1), rng.random_range(-0.1..1.1), 0.5);
            let d = Vector3::new(rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3), -1.0);
            let brute = m
                .triangles()
                .iter()
                .filter_map(|t| {
                    let [a, b, c] = t.map(|i| Vector3::from(m.positions()[i as usize]).cast::<f64>());
                    ray_triangle(&o, &d, &a, &b, &c)
                })
                .min_by(f64::total_cmp);
            assert_eq!(m.ray_hit(&o, &d), brute);
        }
    }
}
