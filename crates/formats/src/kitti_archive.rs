//! A KITTI frame (`velodyne.bin`, `image_2.png`, `calib.txt`) as a scan archive, optionally with
//! the upsampling paper's hold-out (Wang et al. §4): keep every k-th laser ring (or a random share
//! of the points) as the station's cloud and store the others as `ground_truth.points`, so the job scores each interpolated point
//! by its distance to the nearest held-out real point.

use crate::kitti::{KittiCalib, read_kitti};
use crate::{FormatError, Limits, Problem};
use std::io::{Cursor, Write};
use std::path::Path;
use zip::write::SimpleFileOptions;

/// Which points of the frame are the input; the others are held out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Hold {
    /// Every k-th laser ring (the "16 of 64 beams" set-up; 1 keeps everything).
    EveryRing(u16),
    /// A seeded random share of the points (the paper's "10 % of the data").
    Share(f64),
}

/// The archive's bytes. Keeping every ring (or a share of 1) writes no ground truth.
pub fn kitti_archive(frame: &Path, hold: Hold) -> Result<Vec<u8>, FormatError> {
    match hold {
        Hold::EveryRing(0) => {
            return Err(FormatError::invalid(Problem::new("keep every 0th ring: use 1 to keep them all")));
        }
        Hold::Share(f) if !(f > 0.0 && f <= 1.0) => {
            return Err(FormatError::invalid(Problem::new(format!("keep a share of {f}: expected (0, 1]"))));
        }
        _ => {}
    }
    let read = |name: &str| {
        std::fs::read(frame.join(name))
            .map_err(|e| FormatError::io(format!("reading {}", frame.join(name).display()), e))
    };
    let cloud = read_kitti(&read("velodyne.bin")?, &Limits::default()).map_err(|e| e.in_file("velodyne.bin"))?;
    let calib_text = read("calib.txt")?;
    let calib = KittiCalib::parse(&String::from_utf8_lossy(&calib_text)).map_err(|e| e.in_file("calib.txt"))?;
    let png = read("image_2.png")?;
    let (width, height) = crate::images::image_size(&png).map_err(|e| e.in_file("image_2.png"))?;
    let ring = cloud.ring.as_ref().ok_or_else(|| {
        FormatError::invalid(Problem::in_file("velodyne.bin", "the points are not stored ring by ring"))
    })?;
    let (kept, held): (Vec<usize>, Vec<usize>) = (0..cloud.len()).partition(|&i| match hold {
        Hold::EveryRing(k) => ring[i] % k == 0,
        Hold::Share(f) => scanforge_geom::unit_hash(i as u64) < f,
    });
    let what = match hold {
        Hold::EveryRing(k) => format!("every {k} of 64 rings"),
        Hold::Share(f) => format!("{:.1} % of the points", f * 100.0),
    };

    let io = |e: std::io::Error| FormatError::io("writing the archive", e);
    let zip_err = |e: zip::result::ZipError| io(std::io::Error::other(e));
    let mut zip = zip::ZipWriter::new(Cursor::new(Vec::new()));
    let stored = SimpleFileOptions::default().last_modified_time(zip::DateTime::default());
    zip.start_file("velodyne.ply", stored).map_err(zip_err)?;
    crate::ply::write_cloud(&cloud.select(&kept), &mut zip).map_err(io)?;
    zip.start_file("image_2.png", stored).map_err(zip_err)?;
    zip.write_all(&png).map_err(io)?;
    let mut manifest = serde_json::json!({
        "version": 1,
        "name": format!("KITTI {}, {what}", frame.file_name().map(|n| n.to_string_lossy()).unwrap_or_default()),
        "units": "m",
        "stations": [{
            "id": "velodyne",
            "cloud": "velodyne.ply",
            "images": [{
                "file": "image_2.png",
                "camera": {"model": "pinhole", "fx": calib.fx, "fy": calib.fy, "cx": calib.cx, "cy": calib.cy, "width": width, "height": height},
                "pose": {"matrix": calib.camera_to_velodyne.to_matrix()},
            }],
        }],
    });
    if !held.is_empty() {
        zip.start_file("held_out.ply", stored).map_err(zip_err)?;
        crate::ply::write_cloud(&cloud.select(&held), &mut zip).map_err(io)?;
        manifest["ground_truth"] = serde_json::json!({"points": "held_out.ply"});
    }
    zip.start_file("manifest.json", stored).map_err(zip_err)?;
    zip.write_all(manifest.to_string().as_bytes()).map_err(io)?;
    Ok(zip.finish().map_err(zip_err)?.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{LoadMode, load_survey};

    #[test]
    fn a_share_or_every_kth_ring_is_kept_and_the_rest_held_out() {
        let frame = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/kitti/000000");
        let tmp = tempfile::tempdir().expect("tempdir");
        for (hold, share) in [(Hold::Share(0.1), 0.1), (Hold::EveryRing(4), 0.25)] {
            let path = tmp.path().join("k.zip");
            std::fs::write(&path, kitti_archive(&frame, hold).expect("archive")).expect("write");
            let (survey, _) = load_survey(&path, &Limits::default(), LoadMode::Full).expect("loads");
            let (kept, held) = (survey.point_count(), survey.ground_truth.points.as_ref().map_or(0, Vec::len));
            assert_eq!(kept + held, 115_384, "{hold:?}");
            let measured = kept as f64 / 115_384.0;
            assert!((measured - share).abs() < 0.02, "{hold:?}: kept {measured}");
        }
        assert!(kitti_archive(&frame, Hold::Share(1.5)).is_err() && kitti_archive(&frame, Hold::EveryRing(0)).is_err());
    }
}
