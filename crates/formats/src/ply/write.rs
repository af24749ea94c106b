use scanforge_geom::{Mesh, PointCloud};
use std::io::{self, Write};

/// Writes a cloud as binary little-endian PLY: `double x y z`, then whichever of `uchar red green
/// blue`, `float intensity`, `float nx ny nz` the cloud carries.
pub fn write_cloud(cloud: &PointCloud, out: &mut impl Write) -> io::Result<()> {
    write!(out, "ply\nformat binary_little_endian 1.0\ncomment scanforge\nelement vertex {}\n", cloud.len())?;
    out.write_all(b"property double x\nproperty double y\nproperty double z\n")?;
    if cloud.colors.is_some() {
        out.write_all(b"property uchar red\nproperty uchar green\nproperty uchar blue\n")?;
    }
    if cloud.intensity.is_some() {
        out.write_all(b"property float intensity\n")?;
    }
    if cloud.normals.is_some() {
        out.write_all(b"property float nx\nproperty float ny\nproperty float nz\n")?;
    }
    if cloud.ring.is_some() {
        out.write_all(b"property ushort ring\n")?;
    }
    if cloud.time.is_some() {
        out.write_all(b"property double time\n")?;
    }
    for (name, _) in &cloud.extras {
        writeln!(out, "property float {name}")?;
    }
    out.write_all(b"end_header\n")?;
    write_vertices(cloud, out)
}

/// Writes a mesh as binary little-endian PLY with `uchar red green blue` per vertex when coloured.
pub fn write_mesh(mesh: &Mesh, out: &mut impl Write) -> io::Result<()> {
    let cloud = PointCloud { positions: mesh.vertices.clone(), colors: mesh.colors.clone(), ..Default::default() };
    write!(out, "ply\nformat binary_little_endian 1.0\ncomment scanforge\nelement vertex {}\n", cloud.len())?;
    out.write_all(b"property double x\nproperty double y\nproperty double z\n")?;
    if cloud.colors.is_some() {
        out.write_all(b"property uchar red\nproperty uchar green\nproperty uchar blue\n")?;
    }
    write!(out, "element face {}\nproperty list uchar uint vertex_indices\nend_header\n", mesh.faces.len())?;
    write_vertices(&cloud, out)?;
    let mut buf = Vec::with_capacity(13 * mesh.faces.len());
    for face in &mesh.faces {
        buf.push(3u8);
        for i in face {
            buf.extend_from_slice(&i.to_le_bytes());
        }
    }
    out.write_all(&buf)
}

fn write_vertices(cloud: &PointCloud, out: &mut impl Write) -> io::Result<()> {
    let mut buf = Vec::with_capacity(64 * 1024);
    for i in 0..cloud.len() {
        for c in cloud.positions[i] {
            buf.extend_from_slice(&c.to_le_bytes());
        }
        if let Some(colors) = &cloud.colors {
            buf.extend_from_slice(&colors[i]);
        }
        if let Some(intensity) = &cloud.intensity {
            buf.extend_from_slice(&intensity[i].to_le_bytes());
        }
        if let Some(normals) = &cloud.normals {
            for c in normals[i] {
                buf.extend_from_slice(&c.to_le_bytes());
            }
        }
        if let Some(ring) = &cloud.ring {
            buf.extend_from_slice(&ring[i].to_le_bytes());
        }
        if let Some(time) = &cloud.time {
            buf.extend_from_slice(&time[i].to_le_bytes());
        }
        for (_, values) in &cloud.extras {
            buf.extend_from_slice(&values[i].to_le_bytes());
        }
        if buf.len() >= 60 * 1024 {
            out.write_all(&buf)?;
            buf.clear();
        }
    }
    out.write_all(&buf)
}

#[cfg(test)]
mod tests {
    use super::super::read_ply;
    use super::*;
    use crate::{FormatError, Limits};

    fn sample_cloud() -> PointCloud {
        PointCloud {
            positions: vec![[1.5, -2.25, 3.0], [1e6 + 0.125, 0.0, -7.5], [0.0, 0.0, 0.0]],
            colors: Some(vec![[255, 0, 10], [1, 2, 3], [40, 50, 60]]),
            intensity: Some(vec![0.5, 1.0, 0.0]),
            normals: Some(vec![[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
            ring: Some(vec![0, 63, 7]),
            time: Some(vec![0.0, 0.05, 1e9 + 0.125]),
            extras: vec![("range".into(), vec![1.5, 2.0, 0.0]), ("incidence_deg".into(), vec![10.0, 80.0, 0.5])],
            ..Default::default()
        }
    }

    #[test]
    fn binary_cloud_round_trips_every_attribute() {
        let cloud = sample_cloud();
        let mut bytes = Vec::new();
        write_cloud(&cloud, &mut bytes).expect("write");
        let back = read_ply(&bytes, &Limits::default()).expect("read");
        assert_eq!(back.cloud, cloud);
        assert!(back.faces.is_empty());
    }

    #[test]
    fn mesh_round_trips() {
        let mesh = Mesh {
            vertices: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]],
            faces: vec![[0, 1, 2], [2, 1, 3]],
            colors: Some(vec![[9, 9, 9]; 4]),
        };
        let mut bytes = Vec::new();
        write_mesh(&mesh, &mut bytes).expect("write");
        let back = read_ply(&bytes, &Limits::default()).expect("read");
        assert_eq!((back.cloud.positions, back.faces, back.cloud.colors), (mesh.vertices, mesh.faces, mesh.colors));
    }

    #[test]
    fn ascii_with_extra_elements_and_quads() {
        let text = b"ply\nformat ascii 1.0\nobj_info x 1\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty float confidence\nelement face 1\nproperty list uchar int vertex_indices\nelement range_grid 3\nproperty list uchar int vertex_indices\nend_header\n0 0 0 1\n1 0 0 1\n1 1 0 1\n\n0 1 0 1\n4 0 1 2 3\n0\n1 2\n0\n";
        let data = read_ply(text, &Limits::default()).expect("read");
        assert_eq!(data.cloud.len(), 4);
        assert_eq!(data.faces, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn big_endian_floats_with_list_element() {
        let mut bytes = b"ply\nformat binary_big_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nelement extra 1\nproperty list uchar int idx\nend_header\n".to_vec();
        for p in [[1.0f32, 2.0, 3.0], [-1.0, -2.0, -3.0]] {
            for c in p {
                bytes.extend_from_slice(&c.to_be_bytes());
            }
            bytes.extend_from_slice(&[10, 20, 30]);
        }
        bytes.push(1);
        bytes.extend_from_slice(&7i32.to_be_bytes());
        let data = read_ply(&bytes, &Limits::default()).expect("read");
        assert_eq!(data.cloud.positions, vec![[1.0, 2.0, 3.0], [-1.0, -2.0, -3.0]]);
        assert_eq!(data.cloud.colors, Some(vec![[10, 20, 30]; 2]));
    }

    #[test]
    fn non_finite_points_are_dropped_and_counted() {
        let text = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\nnan 1 1\n1 inf 1\n";
        let data = read_ply(text, &Limits::default()).expect("read");
        assert_eq!((data.cloud.len(), data.dropped_non_finite), (1, 2));
    }

    #[test]
    fn truncated_and_lying_bodies_are_refused_with_a_position() {
        let mut bytes = Vec::new();
        write_cloud(&sample_cloud(), &mut bytes).expect("write");
        let cut = &bytes[..bytes.len() - 5];
        let err = read_ply(cut, &Limits::default()).expect_err("must be refused");
        assert!(err.to_string().contains("truncated") && err.to_string().contains("byte"), "{err}");

        let liar = b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0";
        let err = read_ply(liar, &Limits::default()).expect_err("must be refused");
        assert!(matches!(err, FormatError::TooLarge(_)), "{err}");
        let liar = b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0";
        let err = read_ply(liar, &Limits::default()).expect_err("must be refused");
        assert!(err.to_string().contains("only 4 bytes follow"), "{err}");

        let text = b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 zwei 1\n";
        let err = read_ply(text, &Limits::default()).expect_err("must be refused");
        assert!(err.to_string().contains("line 9") && err.to_string().contains("zwei"), "{err}");
    }

    #[test]
    fn face_indices_past_the_vertices_are_refused() {
        let text = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n";
        let err = read_ply(text, &Limits::default()).expect_err("must be refused");
        assert!(err.to_string().contains("indexes past"), "{err}");
    }
}
