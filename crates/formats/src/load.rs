//! From an archive on disk to a `Survey`: the manifest, every station's cloud and images, and the
//! ground truth, in metres.

use crate::manifest::{Manifest, PoseEntry};
use crate::{Archive, CloudFormat, FormatError, Limits, Problem, detect_cloud_format, ply};
use scanforge_geom::{GroundTruth, Mesh, PixelSource, Pixels, PointCloud, Pose, Station, StationImage, Survey};
use std::path::Path;
use std::sync::Arc;

/// How much of the archive to read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoadMode {
    /// Manifest, file existence and cloud headers only: what an upload is checked against
    /// before it is queued (cheap, seconds for gigabytes).
    Validate,
    /// Every cloud and the ground truth, decoded; images are checked but not decoded.
    Full,
    /// `Full`, and every station image's pixels too (what image-guided stages need).
    WithImages,
}

/// What loading noticed without failing.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct LoadReport {
    /// Points dropped for NaN or infinite coordinates, per station id.
    pub dropped_non_finite: Vec<(String, usize)>,
    /// Points each cloud header declares, per station id (what `Validate` can know).
    pub declared_points: Vec<(String, u64)>,
}

/// Reads (or, with `LoadMode::Validate`, checks) a scan archive. Every problem found is listed.
pub fn load_survey(path: &Path, limits: &Limits, mode: LoadMode) -> Result<(Survey, LoadReport), FormatError> {
    if is_e57(path)? {
        return load_bare_e57(path, limits, mode);
    }
    let archive = Archive::open(path, limits)?;
    if !archive.contains("manifest.json") {
        return Err(FormatError::invalid(Problem::new(
            "the archive has no manifest.json at its root (see the archive format in the README)",
        )));
    }
    let manifest_bytes = archive.read_prefix("manifest.json", limits.max_manifest_bytes + 1)?;
    if manifest_bytes.len() as u64 > limits.max_manifest_bytes {
        return Err(FormatError::TooLarge(Problem::in_file(
            "manifest.json",
            format!("larger than {} bytes", limits.max_manifest_bytes),
        )));
    }
    let manifest = Manifest::parse(&manifest_bytes)?;
    let scale = manifest.units.to_metres();
    let mut problems = Vec::new();
    let mut report = LoadReport::default();
    let mut stations = Vec::with_capacity(manifest.stations.len());

    for (i, entry) in manifest.stations.iter().enumerate() {
        let at = format!("stations[{i}]");
        let pose = resolve_pose(entry.pose.as_ref(), scale, &format!("{at}.pose"), &mut problems);
        let mut images = Vec::new();
        for (j, image) in entry.images.iter().enumerate() {
            let image_at = format!("{at}.images[{j}]");
            if !archive.contains(&image.file) {
                problems.push(Problem::in_file(&image.file, format!("listed in {image_at} but not in the archive")));
            } else if let Err(p) = check_image(&archive, &image.file, &image.camera, limits) {
                problems.extend(p.in_file(&image.file).problems());
            }
            let camera_pose = resolve_pose(image.pose.as_ref(), scale, &format!("{image_at}.pose"), &mut problems);
            let pixels = match mode {
                // Decoded when the upsampling stage reaches the image, so one picture is in memory at a time.
                LoadMode::WithImages if archive.contains(&image.file) => {
                    Some(Pixels::Deferred(Arc::new(ArchiveImage {
                        archive: path.to_path_buf(),
                        name: image.file.clone(),
                        limits: *limits,
                    })))
                }
                _ => None,
            };
            if let Ok(camera) = image.camera.to_camera() {
                images.push(StationImage { file: image.file.clone(), camera, pose: camera_pose, pixels });
            }
        }
        if !archive.contains(&entry.cloud) {
            problems.push(Problem::in_file(
                &entry.cloud,
                format!("listed as the cloud of station {:?} but not in the archive", entry.id),
            ));
            continue;
        }
        let cloud = match mode {
            LoadMode::Validate => match check_cloud_header(&archive, &entry.cloud, limits) {
                Ok(declared) => {
                    report.declared_points.push((entry.id.clone(), declared));
                    PointCloud::default()
                }
                Err(e) => {
                    problems.extend(e.in_file(&entry.cloud).problems());
                    continue;
                }
            },
            LoadMode::Full | LoadMode::WithImages => match read_station_cloud(&archive, &entry.cloud, limits, scale) {
                Ok((cloud, dropped)) => {
                    report.declared_points.push((entry.id.clone(), (cloud.len() + dropped) as u64));
                    if dropped > 0 {
                        report.dropped_non_finite.push((entry.id.clone(), dropped));
                    }
                    cloud
                }
                Err(e @ FormatError::Io { .. }) => return Err(e),
                Err(e) => {
                    problems.extend(e.in_file(&entry.cloud).problems());
                    continue;
                }
            },
        };
        stations.push(Station { id: entry.id.clone(), cloud, pose, images, metadata: entry.metadata.clone() });
    }

    let ground_truth = match &manifest.ground_truth {
        None => GroundTruth::default(),
        Some(gt) => {
            let mut out = GroundTruth::default();
            for (id, pose) in &gt.poses {
                out.poses.insert(
                    id.clone(),
                    resolve_pose(Some(pose), scale, &format!("ground_truth.poses.{id}"), &mut problems),
                );
            }
            for (key, file) in [("mesh", &gt.mesh), ("points", &gt.points)] {
                let Some(file) = file else { continue };
                if !archive.contains(file) {
                    problems
                        .push(Problem::in_file(file, format!("listed as ground_truth.{key} but not in the archive")));
                    continue;
                }
                let loaded = match mode {
                    LoadMode::Validate => check_cloud_header(&archive, file, limits).map(|_| None),
                    LoadMode::Full | LoadMode::WithImages => read_reference(&archive, file, limits, scale).map(Some),
                };
                match loaded {
                    Ok(Some(mesh)) if key == "mesh" => out.mesh = Some(mesh),
                    Ok(Some(mesh)) => out.points = Some(mesh.vertices),
                    Ok(None) => {}
                    Err(e) => problems.extend(e.in_file(file).problems()),
                }
            }
            out
        }
    };

    if !problems.is_empty() {
        return Err(FormatError::Invalid(problems));
    }
    Ok((Survey { name: manifest.name.clone(), stations, ground_truth }, report))
}

/// A photo inside an archive on disk, read and decoded on demand.
struct ArchiveImage {
    archive: std::path::PathBuf,
    name: String,
    limits: Limits,
}

impl PixelSource for ArchiveImage {
    fn decode(&self) -> Result<scanforge_geom::RgbImage, String> {
        let archive = Archive::open(&self.archive, &self.limits).map_err(|e| e.to_string())?;
        let bytes = archive.read(&self.name).map_err(|e| e.to_string())?;
        crate::images::decode_rgb(&bytes).map_err(|e| e.to_string())
    }
}

fn resolve_pose(entry: Option<&PoseEntry>, scale: f64, at: &str, problems: &mut Vec<Problem>) -> Pose {
    match entry.map(|p| p.to_pose(scale)) {
        None => Pose::identity(),
        Some(Ok(pose)) => pose,
        Some(Err(e)) => {
            problems.push(Problem::in_file("manifest.json", e.to_string()).at(at.to_string()));
            Pose::identity()
        }
    }
}

/// An image must be a JPEG or PNG whose size matches its pinhole camera's (the header suffices).
fn check_image(
    archive: &Archive,
    name: &str,
    camera: &crate::manifest::CameraEntry,
    limits: &Limits,
) -> Result<(), FormatError> {
    let prefix = archive.read_prefix(name, limits.max_header_bytes as u64 * 16)?;
    let (w, h) = match crate::images::image_size(&prefix) {
        Ok(size) => size,
        // Some JPEGs put their size after a long metadata block: read the whole file then.
        Err(_) => crate::images::image_size(&archive.read(name)?)?,
    };
    if let (Some(cw), Some(ch)) = (camera.width, camera.height)
        && (cw, ch) != (w, h)
    {
        return Err(FormatError::invalid(Problem::new(format!(
            "the image is {w} × {h} pixels but its camera says {cw} × {ch}"
        ))));
    }
    Ok(())
}

/// Checks a cloud's header against its entry, returning the declared point count.
fn check_cloud_header(archive: &Archive, name: &str, limits: &Limits) -> Result<u64, FormatError> {
    let prefix = archive.read_prefix(name, limits.max_header_bytes as u64 + 1)?;
    match detect_cloud_format(&prefix, name)? {
        // Formats whose headers this version does not check cheaply are decoded in full.
        CloudFormat::Las | CloudFormat::E57 | CloudFormat::Xyz | CloudFormat::Kitti | CloudFormat::Pcd => {
            let bytes = archive.read(name)?;
            let (cloud, dropped) = read_cloud_file(&bytes, name, limits)?;
            Ok((cloud.len() + dropped) as u64)
        }
        CloudFormat::Ply => {
            let header = ply::parse_header(&prefix, limits)?;
            let vertices = header
                .element("vertex")
                .ok_or_else(|| FormatError::invalid(Problem::new("PLY file has no vertex element").at("header")))?;
            if vertices.count > limits.max_points_per_cloud {
                return Err(FormatError::TooLarge(Problem::new(format!(
                    "header declares {} vertices; the limit is {}",
                    vertices.count, limits.max_points_per_cloud
                ))));
            }
            // The body must at least hold what the header declares (a cheap truncation check).
            let needed: u128 = header.body_offset as u128
                + header
                    .elements
                    .iter()
                    .map(|e| e.count as u128 * e.min_item_bytes(header.encoding) as u128)
                    .sum::<u128>();
            let size = archive.declared_size(name).unwrap_or(0);
            if needed > size as u128 {
                return Err(FormatError::invalid(Problem::new(format!(
                    "header declares {} vertices needing at least {needed} bytes, but the file has {size} (truncated file?)",
                    vertices.count
                ))));
            }
            Ok(vertices.count)
        }
    }
}

fn read_station_cloud(
    archive: &Archive,
    name: &str,
    limits: &Limits,
    scale: f64,
) -> Result<(PointCloud, usize), FormatError> {
    let bytes = archive.read(name)?;
    let (mut cloud, dropped) = read_cloud_file(&bytes, name, limits)?;
    if cloud.is_empty() {
        let why = if dropped > 0 {
            format!("all {dropped} points have NaN or infinite coordinates")
        } else {
            "the cloud has no points".into()
        };
        return Err(FormatError::invalid(Problem::new(why)));
    }
    if scale != 1.0 {
        cloud.scale(scale);
    }
    Ok((cloud, dropped))
}

fn read_reference(archive: &Archive, name: &str, limits: &Limits, scale: f64) -> Result<Mesh, FormatError> {
    let bytes = archive.read(name)?;
    if detect_cloud_format(&bytes, name)? != CloudFormat::Ply {
        // Reference points may be any cloud format; a reference mesh must be PLY.
        let (cloud, _) = read_cloud_file(&bytes, name, limits)?;
        let mut positions = cloud.positions;
        positions.iter_mut().for_each(|p| p.iter_mut().for_each(|c| *c *= scale));
        return Ok(Mesh { vertices: positions, faces: Vec::new(), colors: None });
    }
    let data = ply::read_ply(&bytes, limits)?;
    let mut cloud = data.cloud;
    cloud.scale(scale);
    Ok(Mesh { vertices: cloud.positions, faces: data.faces, colors: cloud.colors })
}

/// Decodes one cloud file of any supported format (`name` only helps recognise KITTI `.bin`);
/// returns the cloud and how many non-finite or invalid points were dropped. A multi-scan E57
/// gives its scans posed into the file frame and merged.
pub fn read_cloud_file(bytes: &[u8], name: &str, limits: &Limits) -> Result<(PointCloud, usize), FormatError> {
    match detect_cloud_format(bytes, name)? {
        CloudFormat::Ply => {
            let data = ply::read_ply(bytes, limits)?;
            Ok((data.cloud, data.dropped_non_finite))
        }
        CloudFormat::Las => finite(crate::las::read_las(bytes, limits)?),
        CloudFormat::Kitti => finite(crate::kitti::read_kitti(bytes, limits)?),
        CloudFormat::Xyz => crate::xyz::read_xyz(bytes, limits),
        CloudFormat::Pcd => crate::pcd::read_pcd(bytes, limits),
        CloudFormat::E57 => {
            let (stations, dropped) = crate::e57::read_e57(bytes, limits)?;
            let mut cloud = PointCloud::default();
            for s in &stations {
                cloud.append(&s.cloud.transformed(&s.pose));
            }
            Ok((cloud, dropped.iter().map(|(_, n)| n).sum()))
        }
    }
}

/// Drops points with a NaN or infinite coordinate; returns how many.
fn finite(cloud: PointCloud) -> Result<(PointCloud, usize), FormatError> {
    let keep: Vec<usize> = (0..cloud.len()).filter(|&i| cloud.positions[i].iter().all(|c| c.is_finite())).collect();
    let dropped = cloud.len() - keep.len();
    Ok((if dropped > 0 { cloud.select(&keep) } else { cloud }, dropped))
}

fn is_e57(path: &Path) -> Result<bool, FormatError> {
    use std::io::Read;
    let mut magic = [0u8; 8];
    let mut f = std::fs::File::open(path).map_err(|e| FormatError::io(format!("opening {}", path.display()), e))?;
    Ok(f.read_exact(&mut magic).is_ok() && &magic == b"ASTM-E57")
}

/// A bare `.e57` upload is a whole survey: one station per scan, images as cameras.
fn load_bare_e57(path: &Path, limits: &Limits, mode: LoadMode) -> Result<(Survey, LoadReport), FormatError> {
    let open = || {
        std::fs::File::open(path)
            .map(std::io::BufReader::new)
            .map_err(|e| FormatError::io(format!("opening {}", path.display()), e))
    };
    let mut report = LoadReport::default();
    match mode {
        LoadMode::Validate => {
            report.declared_points = crate::e57::e57_summary(open()?, limits)?;
            Ok((Survey::default(), report))
        }
        LoadMode::Full | LoadMode::WithImages => {
            let size =
                std::fs::metadata(path).map_err(|e| FormatError::io(format!("reading {}", path.display()), e))?.len();
            if size > limits.max_total_bytes {
                return Err(FormatError::TooLarge(Problem::new(format!(
                    "the E57 file is {size} bytes; the limit is {}",
                    limits.max_total_bytes
                ))));
            }
            let bytes = std::fs::read(path).map_err(|e| FormatError::io(format!("reading {}", path.display()), e))?;
            let (stations, dropped) = crate::e57::read_e57(&bytes, limits)?;
            if let Some(empty) = stations.iter().find(|s| s.cloud.is_empty()) {
                return Err(FormatError::invalid(Problem::new(format!("scan {:?} has no valid points", empty.id))));
            }
            report.declared_points = stations.iter().map(|s| (s.id.clone(), s.cloud.len() as u64)).collect();
            for (id, n) in dropped {
                if let Some(entry) = report.declared_points.iter_mut().find(|(s, _)| *s == id) {
                    entry.1 += n as u64;
                }
                report.dropped_non_finite.push((id, n));
            }
            let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
            Ok((Survey { name, stations, ground_truth: Default::default() }, report))
        }
    }
}
