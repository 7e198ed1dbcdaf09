//! Writes the meshes of the built-in UR-style arm (`assets/ur_style/meshes/`): each link's
//! housings and tubes as closed, tessellated solids, in the three formats a robot description
//! uses (binary STL, OBJ, COLLADA with its own colour).
//!
//! ```text
//! cargo run --release --example ur_style_meshes                      # the shipped meshes
//! cargo run --release --example ur_style_meshes -- 400 /tmp/dense    # 400 segments a circle
//! ```
//!
//! The shipped files are this program's output at its default 40 segments
//! (`tests/robot.rs` checks that they still are). The benches write a denser copy (about
//! 100 000 triangles) the same way.

use std::io::Write;
use std::path::Path;

type V3 = [f64; 3];

/// Triangles with per-vertex normals, counter-clockwise seen from outside.
#[derive(Default)]
pub struct Solid {
    pub positions: Vec<V3>,
    pub normals: Vec<V3>,
    pub triangles: Vec<[u32; 3]>,
}

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn unit(a: V3) -> V3 {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    [a[0] / n, a[1] / n, a[2] / n]
}

impl Solid {
    fn vertex(&mut self, p: V3, n: V3) -> u32 {
        self.positions.push(p);
        self.normals.push(n);
        self.positions.len() as u32 - 1
    }

    fn append(&mut self, other: Solid) {
        let base = self.positions.len() as u32;
        self.positions.extend(other.positions);
        self.normals.extend(other.normals);
        self.triangles.extend(other.triangles.iter().map(|t| t.map(|i| i + base)));
    }
}

/// A closed cylinder of radius `r` from `p0` to `p1`, `segments` around.
pub fn cylinder(p0: V3, p1: V3, r: f64, segments: usize) -> Solid {
    let w = unit(sub(p1, p0));
    let helper = if w[0].abs() < 0.9 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
    let u = unit(cross(helper, w));
    let v = cross(w, u);
    let mut s = Solid::default();
    let at = |c: V3, k: usize| {
        let a = k as f64 / segments as f64 * std::f64::consts::TAU;
        let (cs, sn) = (a.cos(), a.sin());
        let radial = [u[0] * cs + v[0] * sn, u[1] * cs + v[1] * sn, u[2] * cs + v[2] * sn];
        ([c[0] + r * radial[0], c[1] + r * radial[1], c[2] + r * radial[2]], radial)
    };
    // The side, normals radial.
    let side: Vec<(u32, u32)> = (0..segments)
        .map(|k| {
            let (b, n) = at(p0, k);
            let (t, _) = at(p1, k);
            (s.vertex(b, n), s.vertex(t, n))
        })
        .collect();
    for k in 0..segments {
        let ((b0, t0), (b1, t1)) = (side[k], side[(k + 1) % segments]);
        s.triangles.push([b0, b1, t1]);
        s.triangles.push([b0, t1, t0]);
    }
    // The caps, flat.
    for (c, n, top) in [(p0, [-w[0], -w[1], -w[2]], false), (p1, w, true)] {
        let centre = s.vertex(c, n);
        let ring: Vec<u32> = (0..segments).map(|k| s.vertex(at(c, k).0, n)).collect();
        for k in 0..segments {
            let (a, b) = (ring[k], ring[(k + 1) % segments]);
            s.triangles.push(if top { [centre, a, b] } else { [centre, b, a] });
        }
    }
    s
}

/// A closed box of edge lengths `size` centred on `c`.
pub fn cuboid(c: V3, size: V3) -> Solid {
    let mut s = Solid::default();
    for axis in 0..3 {
        for sign in [-1.0, 1.0] {
            let mut n = [0.0; 3];
            n[axis] = sign;
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(x, y)| {
                let mut p = c;
                p[axis] += sign * size[axis] / 2.0;
                p[a] += x * size[a] / 2.0;
                p[b] += y * size[b] / 2.0;
                s.vertex(p, n)
            });
            let [i0, i1, i2, i3] = corners;
            if sign > 0.0 {
                s.triangles.extend([[i0, i1, i2], [i0, i2, i3]]);
            } else {
                s.triangles.extend([[i0, i2, i1], [i0, i3, i2]]);
            }
        }
    }
    s
}

fn solid(parts: Vec<Solid>) -> Solid {
    let mut s = Solid::default();
    for p in parts {
        s.append(p);
    }
    s
}

/// Each link's solids in its own frame (the arm's DH frames: a joint turns about its link's z).
/// The housings sit along the joint axes where a UR5's do (the upper arm 0.136 m out from the
/// base column, the forearm 0.12 m back, the wrist 0.093 m out again), which the DH frames,
/// all in one plane, do not show.
pub fn links(segments: usize) -> Vec<(&'static str, Solid)> {
    let n = segments;
    let (a2, a3, d1, d4, d5) = (-0.425, -0.39225, 0.089159, 0.10915, 0.09465);
    vec![
        ("base.stl", solid(vec![cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 0.05], 0.076, n)])),
        ("shoulder.obj", solid(vec![cylinder([0.0, 0.0, 0.05], [0.0, 0.0, d1 + 0.06], 0.06, n)])),
        (
            "upper_arm.obj",
            solid(vec![
                cylinder([0.0, 0.0, 0.05], [0.0, 0.0, 0.195], 0.062, n),
                cylinder([-0.05, 0.0, 0.136], [a2 + 0.045, 0.0, 0.136], 0.045, n),
                cylinder([a2, 0.0, -0.02], [a2, 0.0, 0.18], 0.055, n),
            ]),
        ),
        (
            "forearm.dae",
            solid(vec![
                cylinder([-0.045, 0.0, 0.016], [a3 + 0.035, 0.0, 0.016], 0.037, n),
                cylinder([a3, 0.0, -0.03], [a3, 0.0, 0.066], 0.045, n),
            ]),
        ),
        ("wrist_1.stl", solid(vec![cylinder([0.0, 0.05, d4], [0.0, -0.06, d4], 0.045, n)])),
        ("wrist_2.stl", solid(vec![cylinder([0.0, -0.045, d5], [0.0, 0.06, d5], 0.045, n)])),
        ("wrist_3.obj", solid(vec![cylinder([0.0, 0.0, 0.06], [0.0, 0.0, 0.0823], 0.032, n)])),
        ("gripper.dae", cuboid([0.0, 0.0, 0.03], [0.09, 0.05, 0.06])),
    ]
}

/// The colour a COLLADA file carries (the description gives the others theirs).
fn dae_colour(name: &str) -> [f64; 4] {
    match name {
        "gripper.dae" => [0.35, 0.35, 0.38, 1.0],
        _ => [0.62, 0.68, 0.74, 1.0],
    }
}

fn f(x: f64) -> String {
    // Six decimals (a micrometre), and no "-0.000000".
    let s = format!("{x:.6}");
    if s.trim_start_matches('-').trim_matches(|c| c == '0' || c == '.').is_empty() {
        "0".into()
    } else {
        s
    }
}

pub fn write_stl(path: &Path, s: &Solid) -> std::io::Result<()> {
    let mut out = Vec::with_capacity(84 + 50 * s.triangles.len());
    let mut header = [0u8; 80];
    header[..22].copy_from_slice(b"stereo-servo ur_style ");
    out.extend_from_slice(&header);
    out.extend_from_slice(&(s.triangles.len() as u32).to_le_bytes());
    for t in &s.triangles {
        let p = t.map(|i| s.positions[i as usize]);
        let n = unit(cross(sub(p[1], p[0]), sub(p[2], p[0])));
        for v in std::iter::once(n).chain(p) {
            for c in v {
                out.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&[0, 0]);
    }
    std::fs::write(path, out)
}

pub fn write_obj(path: &Path, s: &Solid) -> std::io::Result<()> {
    let mut out = String::from("# stereo-servo ur_style\n");
    for p in &s.positions {
        out.push_str(&format!("v {} {} {}\n", f(p[0]), f(p[1]), f(p[2])));
    }
    for n in &s.normals {
        out.push_str(&format!("vn {} {} {}\n", f(n[0]), f(n[1]), f(n[2])));
    }
    for t in &s.triangles {
        let [a, b, c] = t.map(|i| i + 1);
        out.push_str(&format!("f {a}//{a} {b}//{b} {c}//{c}\n"));
    }
    std::fs::write(path, out)
}

pub fn write_dae(path: &Path, s: &Solid, rgba: [f64; 4]) -> std::io::Result<()> {
    let list = |v: &[V3]| v.iter().flat_map(|p| p.map(f)).collect::<Vec<_>>().join(" ");
    let source = |id: &str, v: &[V3]| {
        format!(
            "<source id=\"{id}\"><float_array id=\"{id}-a\" count=\"{}\">{}</float_array><technique_common>\
             <accessor source=\"#{id}-a\" count=\"{}\" stride=\"3\"><param name=\"X\" type=\"float\"/>\
             <param name=\"Y\" type=\"float\"/><param name=\"Z\" type=\"float\"/></accessor></technique_common></source>\n",
            3 * v.len(),
            list(v),
            v.len()
        )
    };
    let indices: Vec<String> = s.triangles.iter().flatten().map(|i| format!("{i} {i}")).collect();
    let mut out = std::fs::File::create(path)?;
    write!(
        out,
        "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n\
         <COLLADA xmlns=\"http://www.collada.org/2005/11/COLLADASchema\" version=\"1.4.1\">\n\
         <asset><contributor><authoring_tool>stereo-servo ur_style</authoring_tool></contributor>\
         <unit name=\"meter\" meter=\"1\"/><up_axis>Z_UP</up_axis></asset>\n\
         <library_effects><effect id=\"paint\"><profile_COMMON><technique sid=\"common\"><lambert><diffuse>\
         <color>{} {} {} {}</color></diffuse></lambert></technique></profile_COMMON></effect></library_effects>\n\
         <library_materials><material id=\"paint-material\" name=\"paint\"><instance_effect url=\"#paint\"/></material>\
         </library_materials>\n\
         <library_geometries><geometry id=\"shape\" name=\"shape\"><mesh>\n{}{}\
         <vertices id=\"shape-vertices\"><input semantic=\"POSITION\" source=\"#shape-positions\"/></vertices>\n\
         <triangles material=\"paint\" count=\"{}\"><input semantic=\"VERTEX\" source=\"#shape-vertices\" offset=\"0\"/>\
         <input semantic=\"NORMAL\" source=\"#shape-normals\" offset=\"1\"/><p>{}</p></triangles>\n\
         </mesh></geometry></library_geometries>\n\
         <library_visual_scenes><visual_scene id=\"scene\"><node id=\"node\"><instance_geometry url=\"#shape\">\
         <bind_material><technique_common><instance_material symbol=\"paint\" target=\"#paint-material\"/>\
         </technique_common></bind_material></instance_geometry></node></visual_scene></library_visual_scenes>\n\
         <scene><instance_visual_scene url=\"#scene\"/></scene>\n</COLLADA>\n",
        f(rgba[0]),
        f(rgba[1]),
        f(rgba[2]),
        f(rgba[3]),
        source("shape-positions", &s.positions),
        source("shape-normals", &s.normals),
        s.triangles.len(),
        indices.join(" ")
    )
}

/// Writes every link's mesh into `dir`; returns the triangles written.
pub fn write_all(dir: &Path, segments: usize) -> std::io::Result<usize> {
    std::fs::create_dir_all(dir)?;
    let mut triangles = 0;
    for (name, s) in links(segments) {
        let path = dir.join(name);
        triangles += s.triangles.len();
        match name.rsplit('.').next() {
            Some("stl") => write_stl(&path, &s)?,
            Some("obj") => write_obj(&path, &s)?,
            _ => write_dae(&path, &s, dae_colour(name))?,
        }
    }
    Ok(triangles)
}

/// The segments a circle of the shipped meshes.
pub const SEGMENTS: usize = 40;

#[allow(dead_code)]
fn main() -> std::io::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let segments = match args.first() {
        Some(s) => s.parse().map_err(|_| std::io::Error::other(format!("segments: {s:?} is not a count")))?,
        None => SEGMENTS,
    };
    if segments < 3 {
        return Err(std::io::Error::other("a circle needs at least 3 segments"));
    }
    let dir = args.get(1).map_or("assets/ur_style/meshes", String::as_str);
    let n = write_all(Path::new(dir), segments)?;
    println!("wrote {n} triangles into {dir}");
    Ok(())
}
