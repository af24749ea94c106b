//! `scanforge inspect`: what is inside an archive or a cloud file, in the spirit of `pdal info`.

use crate::{FormatError, Limits, LoadMode, load_survey, read_cloud_file};
use scanforge_geom::{Aabb, PointCloud, Survey};
use serde::Serialize;
use std::path::Path;

#[derive(Debug, Clone, Serialize)]
pub struct Inspection {
    /// `archive` or `cloud`.
    pub kind: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    pub points: usize,
    pub stations: Vec<StationSummary>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bounds: Option<Aabb>,
    pub ground_truth: GroundTruthSummary,
    pub dropped_non_finite: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct StationSummary {
    pub id: String,
    pub points: usize,
    /// In the station's sensor frame, metres.
    pub bounds: Option<Aabb>,
    pub attributes: Vec<String>,
    pub images: Vec<ImageSummary>,
    /// Sensor → world, row-major 4×4.
    pub pose: [[f64; 4]; 4],
}

#[derive(Debug, Clone, Serialize)]
pub struct ImageSummary {
    pub file: String,
    pub camera: &'static str,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct GroundTruthSummary {
    pub mesh_vertices: Option<usize>,
    pub mesh_faces: Option<usize>,
    pub points: Option<usize>,
    pub poses: usize,
}

/// Inspects a zip scan archive, or a single cloud file when the bytes are not a zip.
pub fn inspect(path: &Path, limits: &Limits) -> Result<Inspection, FormatError> {
    let mut magic = [0u8; 4];
    {
        use std::io::Read;
        let mut f = std::fs::File::open(path).map_err(|e| FormatError::io(format!("opening {}", path.display()), e))?;
        let _ = f.read(&mut magic).map_err(|e| FormatError::io(format!("reading {}", path.display()), e))?;
    }
    let is_archive = &magic == b"PK\x03\x04"
        || &magic == b"PK\x05\x06"
        || magic.starts_with(&[0x1f, 0x8b])
        || &magic == b"ASTM"
        || crate::archive::is_tar(path);
    if is_archive {
        let (survey, report) = load_survey(path, limits, LoadMode::Full)?;
        Ok(of_survey(&survey, report.dropped_non_finite.iter().map(|(_, n)| n).sum()))
    } else {
        let bytes = std::fs::read(path).map_err(|e| FormatError::io(format!("reading {}", path.display()), e))?;
        let (cloud, dropped) = read_cloud_file(&bytes, &path.to_string_lossy(), limits)?;
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        let station =
            summary_of_cloud(name.clone().unwrap_or_default(), &cloud, scanforge_geom::Pose::identity(), Vec::new());
        Ok(Inspection {
            kind: "cloud",
            name,
            points: cloud.len(),
            bounds: cloud.bounds(),
            stations: vec![station],
            ground_truth: GroundTruthSummary::default(),
            dropped_non_finite: dropped,
        })
    }
}

fn summary_of_cloud(
    id: String,
    cloud: &PointCloud,
    pose: scanforge_geom::Pose,
    images: Vec<ImageSummary>,
) -> StationSummary {
    StationSummary {
        id,
        points: cloud.len(),
        bounds: cloud.bounds(),
        attributes: cloud.attributes(),
        images,
        pose: pose.to_matrix(),
    }
}

fn of_survey(survey: &Survey, dropped_non_finite: usize) -> Inspection {
    let stations: Vec<StationSummary> = survey
        .stations
        .iter()
        .map(|s| {
            let images =
                s.images.iter().map(|i| ImageSummary { file: i.file.clone(), camera: i.camera.kind() }).collect();
            summary_of_cloud(s.id.clone(), &s.cloud, s.pose, images)
        })
        .collect();
    // World-frame bounds of the whole survey.
    let bounds = survey
        .stations
        .iter()
        .filter_map(|s| Aabb::of_points(&s.cloud.positions.iter().map(|p| s.pose.apply(p)).collect::<Vec<_>>()))
        .reduce(|a, b| a.union(&b));
    let gt = &survey.ground_truth;
    Inspection {
        kind: "archive",
        name: survey.name.clone(),
        points: survey.point_count(),
        stations,
        bounds,
        ground_truth: GroundTruthSummary {
            mesh_vertices: gt.mesh.as_ref().map(|m| m.vertices.len()),
            mesh_faces: gt.mesh.as_ref().map(|m| m.faces.len()),
            points: gt.points.as_ref().map(Vec::len),
            poses: gt.poses.len(),
        },
        dropped_non_finite,
    }
}
