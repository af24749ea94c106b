//! Writers besides PLY and GLB: LAS/LAZ (the `las` crate), E57 with the cloud's pose (the `e57`
//! crate), and OBJ meshes (text, by hand: `v`/`f` lines with optional vertex colours need no
//! crate).

use scanforge_geom::{Mesh, PointCloud, Pose};
use std::io::{self, Seek, Write};

fn other(e: impl std::fmt::Display) -> io::Error {
    io::Error::other(e.to_string())
}

/// LAS 1.4 point format 2 (with colour) or 0, LAZ-compressed when `compressed`. Coordinates are
/// stored as integers of 0.1 mm around the cloud's minimum, so large world coordinates keep
/// their precision; intensity (0–1) becomes 0–65535.
pub fn write_las(
    cloud: &PointCloud,
    out: impl Write + Seek + Send + Sync + std::fmt::Debug + 'static,
    compressed: bool,
) -> io::Result<()> {
    let mut builder = las::Builder::default();
    builder.version = las::Version::new(1, 4);
    builder.point_format = las::point::Format::new(if cloud.colors.is_some() { 2 } else { 0 }).map_err(other)?;
    builder.point_format.is_compressed = compressed;
    builder.generating_software = "scanforge".into();
    let min = cloud.bounds().map(|b| b.min).unwrap_or([0.0; 3]);
    builder.transforms = las::Vector {
        x: las::Transform { scale: 1e-4, offset: min[0].floor() },
        y: las::Transform { scale: 1e-4, offset: min[1].floor() },
        z: las::Transform { scale: 1e-4, offset: min[2].floor() },
    };
    let header = builder.into_header().map_err(other)?;
    let mut writer = las::Writer::new(out, header).map_err(other)?;
    for i in 0..cloud.len() {
        let [x, y, z] = cloud.positions[i];
        let mut point = las::Point { x, y, z, ..Default::default() };
        if let Some(v) = &cloud.intensity {
            point.intensity = (v[i].clamp(0.0, 1.0) * u16::MAX as f32).round() as u16;
        }
        if let Some(c) = &cloud.colors {
            let [r, g, b] = c[i].map(|v| v as u16 * 257);
            point.color = Some(las::Color { red: r, green: g, blue: b });
        }
        writer.write_point(point).map_err(other)?;
    }
    writer.close().map_err(other)
}

/// One E57 scan holding the cloud (double coordinates, colour and intensity when present) with
/// `pose` as its transform.
pub fn write_e57(cloud: &PointCloud, pose: &Pose, out: impl Write + io::Read + Seek) -> io::Result<()> {
    use e57::{Record, RecordValue};
    let mut writer = e57::E57Writer::new(out, &uuid_like("file")).map_err(other)?;
    let mut prototype = vec![Record::CARTESIAN_X_F64, Record::CARTESIAN_Y_F64, Record::CARTESIAN_Z_F64];
    if cloud.colors.is_some() {
        prototype.extend([Record::COLOR_RED_U8, Record::COLOR_GREEN_U8, Record::COLOR_BLUE_U8]);
    }
    if cloud.intensity.is_some() {
        prototype.push(Record::INTENSITY_UNIT_F32);
    }
    let mut pc = writer.add_pointcloud(&uuid_like("scan"), prototype).map_err(other)?;
    pc.set_name(Some("fused".into()));
    let [w, x, y, z] = pose.rotation_wxyz();
    let [tx, ty, tz] = pose.translation();
    pc.set_transform(Some(e57::Transform {
        rotation: e57::Quaternion { w, x, y, z },
        translation: e57::Translation { x: tx, y: ty, z: tz },
    }));
    for i in 0..cloud.len() {
        let mut values: Vec<RecordValue> = cloud.positions[i].iter().map(|&v| RecordValue::Double(v)).collect();
        if let Some(c) = &cloud.colors {
            values.extend(c[i].iter().map(|&v| RecordValue::Integer(v as i64)));
        }
        if let Some(v) = &cloud.intensity {
            values.push(RecordValue::Single(v[i].clamp(0.0, 1.0)));
        }
        pc.add_point(values).map_err(other)?;
    }
    pc.finalize().map_err(other)?;
    writer.finalize().map_err(other)
}

/// A stable GUID-shaped id (E57 wants one per file and per scan).
fn uuid_like(what: &str) -> String {
    format!("{{scanforge-{what}-0000-0000-000000000000}}")
}

/// Wavefront OBJ: `v x y z [r g b]` (colours 0–1, the common extension) and 1-based `f` lines.
pub fn write_obj(mesh: &Mesh, out: &mut impl Write) -> io::Result<()> {
    writeln!(out, "# scanforge mesh: {} vertices, {} faces", mesh.vertices.len(), mesh.faces.len())?;
    for (i, v) in mesh.vertices.iter().enumerate() {
        match mesh.colors.as_ref().and_then(|c| c.get(i)) {
            Some(c) => writeln!(
                out,
                "v {} {} {} {:.4} {:.4} {:.4}",
                v[0],
                v[1],
                v[2],
                c[0] as f32 / 255.0,
                c[1] as f32 / 255.0,
                c[2] as f32 / 255.0
            )?,
            None => writeln!(out, "v {} {} {}", v[0], v[1], v[2])?,
        }
    }
    for f in &mesh.faces {
        writeln!(out, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Limits, load::read_cloud_file};

    fn cloud() -> PointCloud {
        PointCloud {
            positions: vec![
                [500_000.123_4, 4_000_000.567_8, 12.5],
                [500_001.0, 4_000_001.0, 13.0],
                [500_000.5, 4_000_000.25, 12.75],
            ],
            colors: Some(vec![[255, 0, 10], [1, 2, 3], [40, 50, 60]]),
            intensity: Some(vec![0.5, 1.0, 0.0]),
            ..Default::default()
        }
    }

    #[test]
    fn laz_round_trips_at_a_tenth_of_a_millimetre() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("c.laz");
        write_las(&cloud(), std::fs::File::create(&path).expect("create"), true).expect("write");
        let bytes = std::fs::read(&path).expect("read");
        let (back, _) = read_cloud_file(&bytes, "c.laz", &Limits::default()).expect("read back");
        for (a, b) in back.positions.iter().zip(&cloud().positions) {
            assert!((0..3).all(|k| (a[k] - b[k]).abs() <= 5.1e-5), "{a:?} vs {b:?}");
        }
        assert_eq!(back.colors, cloud().colors);
        let i = back.intensity.expect("intensity");
        assert!((i[0] - 0.5).abs() < 1e-4);
    }

    #[test]
    fn e57_round_trips_with_its_pose() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("c.e57");
        let pose = Pose::from_translation_wxyz([1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0]).expect("unit");
        let file =
            std::fs::OpenOptions::new().read(true).write(true).create(true).truncate(true).open(&path).expect("create");
        write_e57(&cloud(), &pose, file).expect("write");
        let bytes = std::fs::read(&path).expect("read");
        let (stations, dropped) = crate::e57::read_e57(&bytes, &Limits::default()).expect("read back");
        assert!(dropped.is_empty());
        assert_eq!(stations.len(), 1);
        assert_eq!(stations[0].cloud.positions, cloud().positions);
        assert_eq!(stations[0].cloud.colors, cloud().colors);
        assert!(stations[0].pose.translation_error(&pose) < 1e-12 && stations[0].pose.rotation_error_deg(&pose) < 1e-9);
    }

    #[test]
    fn obj_lists_vertices_colours_and_one_based_faces() {
        let mesh = Mesh {
            vertices: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            faces: vec![[0, 1, 2]],
            colors: Some(vec![[255, 0, 0]; 3]),
        };
        let mut out = Vec::new();
        write_obj(&mesh, &mut out).expect("write");
        let text = String::from_utf8(out).expect("utf8");
        assert!(text.contains("v 1 0 0 1.0000 0.0000 0.0000") && text.contains("\nf 1 2 3\n"), "{text}");
    }
}
