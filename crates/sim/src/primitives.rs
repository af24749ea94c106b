//! Triangle meshes of the scene primitives: boxes (optionally tessellated, so large scenes reach
//! realistic triangle counts), vertical cylinders, and a ring (torus) standing off a wall.

use scanforge_geom::{Mesh, Point3};

/// An axis-aligned box; each face split into `n × n` quads (n ≥ 1).
pub fn tessellated_box(min: Point3, max: Point3, n: usize) -> Mesh {
    let n = n.max(1);
    let mut mesh = Mesh::default();
    // Each face: an origin corner and two edge vectors, wound to face outwards.
    let e = [max[0] - min[0], max[1] - min[1], max[2] - min[2]];
    let faces: [(Point3, Point3, Point3); 6] = [
        (min, [0.0, e[1], 0.0], [e[0], 0.0, 0.0]),                      // bottom (−z)
        ([min[0], min[1], max[2]], [e[0], 0.0, 0.0], [0.0, e[1], 0.0]), // top (+z)
        (min, [e[0], 0.0, 0.0], [0.0, 0.0, e[2]]),                      // front (−y)
        ([min[0], max[1], min[2]], [0.0, 0.0, e[2]], [e[0], 0.0, 0.0]), // back (+y)
        (min, [0.0, 0.0, e[2]], [0.0, e[1], 0.0]),                      // left (−x)
        ([max[0], min[1], min[2]], [0.0, e[1], 0.0], [0.0, 0.0, e[2]]), // right (+x)
    ];
    for (o, u, v) in faces {
        let base = mesh.vertices.len() as u32;
        for j in 0..=n {
            for i in 0..=n {
                let (a, b) = (i as f64 / n as f64, j as f64 / n as f64);
                mesh.vertices.push(std::array::from_fn(|k| o[k] + a * u[k] + b * v[k]));
            }
        }
        let idx = |i: usize, j: usize| base + (j * (n + 1) + i) as u32;
        for j in 0..n {
            for i in 0..n {
                mesh.faces.push([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)]);
                mesh.faces.push([idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)]);
            }
        }
    }
    mesh
}

/// A vertical cylinder (with caps) of `segments` sides.
pub fn cylinder(center: [f64; 2], radius: f64, z0: f64, z1: f64, segments: usize) -> Mesh {
    let s = segments.max(3);
    let mut mesh = Mesh::default();
    for k in 0..s {
        let a = k as f64 / s as f64 * std::f64::consts::TAU;
        let (x, y) = (center[0] + radius * a.cos(), center[1] + radius * a.sin());
        mesh.vertices.push([x, y, z0]);
        mesh.vertices.push([x, y, z1]);
    }
    let (bottom, top) = (mesh.vertices.len() as u32, mesh.vertices.len() as u32 + 1);
    mesh.vertices.push([center[0], center[1], z0]);
    mesh.vertices.push([center[0], center[1], z1]);
    for k in 0..s as u32 {
        let (a0, a1, b0, b1) = (2 * k, 2 * k + 1, 2 * ((k + 1) % s as u32), 2 * ((k + 1) % s as u32) + 1);
        mesh.faces.push([a0, b0, b1]);
        mesh.faces.push([a0, b1, a1]);
        mesh.faces.push([bottom, b0, a0]);
        mesh.faces.push([top, a1, b1]);
    }
    mesh
}

/// A ring (torus) of major radius `big` and tube radius `small`, its axis along `axis` (0 = x,
/// 1 = y), centred at `center`: a convex object standing off a wall (Li et al., Fig. 1).
pub fn ring(center: Point3, axis: usize, big: f64, small: f64, segments: usize) -> Mesh {
    let (n, m) = (segments.max(8), (segments / 2).max(6));
    let mut mesh = Mesh::default();
    for i in 0..n {
        let u = i as f64 / n as f64 * std::f64::consts::TAU;
        for j in 0..m {
            let v = j as f64 / m as f64 * std::f64::consts::TAU;
            let r = big + small * v.cos();
            // In the ring's plane (p, q) and along its axis (a).
            let (p, q, a) = (r * u.cos(), r * u.sin(), small * v.sin());
            mesh.vertices.push(match axis {
                0 => [center[0] + a, center[1] + p, center[2] + q],
                _ => [center[0] + p, center[1] + a, center[2] + q],
            });
        }
    }
    let idx = |i: usize, j: usize| ((i % n) * m + (j % m)) as u32;
    for i in 0..n {
        for j in 0..m {
            mesh.faces.push([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)]);
            mesh.faces.push([idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)]);
        }
    }
    mesh
}
