//! E57 (ASTM E2807): every `data3D` scan becomes a station (points in the scan's own frame, its
//! pose as the station pose; see `scan.rs` for what a point keeps), and `images2D` become the
//! cameras of the station they belong to (`associatedData3DGuid`, else the nearest pose).
//! The `e57` crate parses the XML; `paged.rs` and `columns.rs` decode the binary sections.

mod columns;
mod paged;
#[doc(hidden)]
pub use paged::reseal;
mod scan;

use crate::{FormatError, Limits, Problem};
use e57::{E57Reader, Projection};
use paged::Pages;
use scan::read_scan;
use scanforge_geom::{Camera, Pose, Station, StationImage};

/// Stations, one per scan, and the invalid points dropped per station id.
pub type E57Scans = (Vec<Station>, Vec<(String, usize)>);

/// The scans of an E57 file held in memory, as stations, with the invalid points dropped per station.
/// The XML section is parsed by the `e57` crate; the binary sections are decoded column by column
/// (`columns.rs`), the scans in parallel.
pub fn read_e57(bytes: &[u8], limits: &Limits) -> Result<E57Scans, FormatError> {
    // Contain a panic of the third-party XML parser as a data error (see `las::read_las`).
    std::panic::catch_unwind(|| read_scans(bytes, limits))
        .unwrap_or_else(|_| Err(FormatError::invalid(Problem::new("the E57 file is corrupt (the decoder gave up)"))))
}

fn read_scans(bytes: &[u8], limits: &Limits) -> Result<E57Scans, FormatError> {
    use rayon::prelude::*;
    let reader = E57Reader::new(std::io::Cursor::new(bytes)).map_err(unreadable)?;
    let clouds = checked_scans(&reader, limits)?;
    let page_size = reader.header().page_size;
    let scans = clouds
        .par_iter()
        .enumerate()
        .map(|(i, pc)| read_scan(&mut Pages::new(bytes, page_size)?, pc, i))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(assemble(scans, &reader.images(), &clouds))
}

fn unreadable(e: e57::Error) -> FormatError {
    FormatError::invalid(Problem::new(format!("unreadable E57: {e}")))
}

fn assemble(scans: Vec<(Station, usize)>, images: &[e57::Image], clouds: &[e57::PointCloud]) -> E57Scans {
    let mut dropped = Vec::new();
    let mut stations = Vec::with_capacity(scans.len());
    for (station, invalid) in scans {
        if invalid > 0 {
            dropped.push((station.id.clone(), invalid));
        }
        stations.push(station);
    }
    unique_ids(&mut stations);
    attach_images(images, clouds, &mut stations);
    (stations, dropped)
}

/// Scans named alike get `-2`, `-3` … so station ids stay unique.
fn unique_ids(stations: &mut [Station]) {
    let mut seen = std::collections::BTreeMap::<String, usize>::new();
    for s in stations.iter_mut() {
        let n = seen.entry(s.id.clone()).or_insert(0);
        *n += 1;
        if *n > 1 {
            s.id = format!("{}-{n}", s.id);
        }
    }
}

fn attach_images(images: &[e57::Image], clouds: &[e57::PointCloud], stations: &mut [Station]) {
    for (i, image) in images.iter().enumerate() {
        let camera = match (&image.projection, &image.visual_reference) {
            (Some(Projection::Pinhole(p)), _) => {
                let q = &p.properties;
                let f = q.focal_length;
                Camera::Pinhole {
                    fx: f / q.pixel_width,
                    fy: f / q.pixel_height,
                    cx: q.principal_x,
                    cy: q.principal_y,
                    width: q.width,
                    height: q.height,
                    distortion: [0.0; 5],
                }
            }
            (Some(Projection::Spherical(s)), _) => Camera::Spherical {
                width: s.properties.width,
                height: s.properties.height,
                pixel_width: s.properties.pixel_width,
                pixel_height: s.properties.pixel_height,
            },
            (Some(Projection::Cylindrical(c)), _) => Camera::Cylindrical {
                width: c.properties.width,
                height: c.properties.height,
                radius: c.properties.radius,
                principal_y: c.properties.principal_y,
                pixel_width: c.properties.pixel_width,
                pixel_height: c.properties.pixel_height,
            },
            (None, Some(v)) => Camera::VisualReference { width: v.properties.width, height: v.properties.height },
            (None, None) => continue,
        };
        // The image's pose is in the file frame; the station's camera pose is relative to it.
        let world = image.transform.as_ref().and_then(|t| {
            Pose::from_translation_wxyz(
                [t.translation.x, t.translation.y, t.translation.z],
                [t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z],
            )
            .ok()
        });
        let by_guid = image
            .pointcloud_guid
            .as_ref()
            .and_then(|g| clouds.iter().position(|c| c.guid.as_deref() == Some(g.as_str())));
        let nearest = || {
            let w = world?;
            (0..stations.len()).min_by(|&a, &b| {
                stations[a].pose.translation_error(&w).total_cmp(&stations[b].pose.translation_error(&w))
            })
        };
        let Some(index) = by_guid.or_else(nearest).or(if stations.is_empty() { None } else { Some(0) }) else {
            continue;
        };
        let station = &mut stations[index];
        let pose = world.map(|w| station.pose.inverse().compose(&w)).unwrap_or_default();
        let file = format!("e57:images2D[{i}]{}", image.name.as_ref().map(|n| format!(" {n}")).unwrap_or_default());
        station.images.push(StationImage { file, camera, pose, pixels: None });
    }
}

/// Scan names and declared point counts, from the XML section only (cheap validation).
pub fn e57_summary<R: std::io::Read + std::io::Seek>(
    source: R,
    limits: &Limits,
) -> Result<Vec<(String, u64)>, FormatError> {
    let reader = E57Reader::new(source).map_err(unreadable)?;
    let clouds = checked_scans(&reader, limits)?;
    Ok(clouds.iter().enumerate().map(|(i, pc)| (scan_name(pc, i), pc.records)).collect())
}

/// The file's `data3D` scans, refused when there are none or one declares more points than the
/// limit (before anything is decoded).
fn checked_scans<R: std::io::Read + std::io::Seek>(
    reader: &E57Reader<R>,
    limits: &Limits,
) -> Result<Vec<e57::PointCloud>, FormatError> {
    let clouds = reader.pointclouds();
    if clouds.is_empty() {
        return Err(FormatError::invalid(Problem::new("the E57 file has no data3D scans")));
    }
    if let Some((i, pc)) = clouds.iter().enumerate().find(|(_, pc)| pc.records > limits.max_points_per_cloud) {
        return Err(FormatError::TooLarge(Problem::new(format!(
            "data3D[{i}] declares {} points; the limit is {}",
            pc.records, limits.max_points_per_cloud
        ))));
    }
    Ok(clouds)
}

/// A scan's station id: its name, else `scanNNN` by its place in the file.
fn scan_name(pc: &e57::PointCloud, index: usize) -> String {
    pc.name.clone().filter(|n| !n.trim().is_empty()).unwrap_or_else(|| format!("scan{index:03}"))
}
