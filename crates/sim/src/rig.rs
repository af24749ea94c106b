//! The height-adjustable mobile LiDAR (Li et al. §3.1–3.2): a robot drives the path and scans
//! from stations along it at 1.90 m. With adaptive heights, where consecutive samples of a scan
//! jump by more than the reference distance (10 mm in the paper: convex parts of the surface),
//! the platform stops and adds a lowered and a raised acquisition, tilted ±20° (Fig. 1).

use crate::scene::Scene;
use rayon::prelude::*;
use scanforge_geom::{PointCloud, Pose};

/// A spinning LiDAR: `h_steps` azimuths over 360°, `v_steps` elevations over [v_min, v_max].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Lidar {
    pub h_steps: usize,
    pub v_steps: usize,
    pub v_min_deg: f64,
    pub v_max_deg: f64,
    /// Measured ranges outside this interval are dropped (§3.1: 0.3–50 m).
    pub min_range_m: f64,
    pub max_range_m: f64,
    /// Range noise, 1 σ.
    pub noise_m: f64,
}

impl Lidar {
    /// The paper's scanner: 360° × 270° (everything but a 90° cone below).
    pub fn paper(points: usize) -> Lidar {
        let v = ((points as f64 / 2.0).sqrt()).round().max(8.0) as usize;
        Lidar {
            h_steps: 2 * v,
            v_steps: v,
            v_min_deg: -45.0,
            v_max_deg: 90.0,
            min_range_m: 0.3,
            max_range_m: 50.0,
            noise_m: 0.003,
        }
    }

    /// A multi-ring spinning sensor (VLP-16, HDL-32E, HDL-64E fields of view).
    pub fn rings(rings: usize, points: usize) -> Lidar {
        let (lo, hi) = match rings {
            16 => (-15.0, 15.0),
            32 => (-30.67, 10.67),
            _ => (-24.9, 2.0),
        };
        Lidar {
            h_steps: (points / rings.max(1)).max(16),
            v_steps: rings,
            v_min_deg: lo,
            v_max_deg: hi,
            min_range_m: 0.3,
            max_range_m: 50.0,
            noise_m: 0.003,
        }
    }

    pub fn rays(&self) -> usize {
        self.h_steps * self.v_steps
    }
}

/// One return: sensor-frame position, ring, time, intensity, range (m), incidence angle (°).
type Sample = ([f64; 3], u16, f64, f32, f32, f32);

/// A deterministic normal sample per (seed, station, ray): the same archive whatever the thread
/// schedule (splitmix64 into Box–Muller).
fn gaussian(seed: u64, station: u64, ray: u64) -> f64 {
    let mut x = seed ^ station.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ ray.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    let mut next = || {
        x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = x;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let (u1, u2) = (next().max(1e-12), next());
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Azimuth sectors the adaptive rule looks at separately (30° each).
pub const SECTORS: usize = 12;

/// One scan from `pose` (sensor → world): points in the sensor frame with ring, time (s, at
/// 10 Hz), intensity from the incidence angle, range and incidence angle; plus, for the adaptive
/// rule, the number of range jumps larger than `reference_m` between vertically consecutive
/// samples.
pub fn scan(
    scene: &Scene,
    pose: &Pose,
    lidar: &Lidar,
    seed: u64,
    station: u64,
    reference_m: f64,
) -> (PointCloud, usize) {
    let (cloud, per_sector) = scan_sectors(scene, pose, lidar, seed, station, reference_m, None);
    (cloud, per_sector.iter().sum())
}

/// The same, limited to the azimuth sectors set in `sectors` (all when `None`), with the jumps
/// counted per sector: the rig's extra acquisitions only scan toward the convex parts.
pub fn scan_sectors(
    scene: &Scene,
    pose: &Pose,
    lidar: &Lidar,
    seed: u64,
    station: u64,
    reference_m: f64,
    sectors: Option<&[bool; SECTORS]>,
) -> (PointCloud, [usize; SECTORS]) {
    let origin = pose.translation();
    let v_step = (lidar.v_max_deg - lidar.v_min_deg) / (lidar.v_steps.max(2) - 1) as f64;
    // Column by column (one azimuth, all elevations), in parallel.
    let columns: Vec<(Vec<Sample>, usize, usize)> = (0..lidar.h_steps)
        .into_par_iter()
        .map(|a| {
            let sector = a * SECTORS / lidar.h_steps.max(1);
            if sectors.is_some_and(|mask| !mask[sector]) {
                return (Vec::new(), 0, sector);
            }
            let azimuth = a as f64 / lidar.h_steps as f64 * std::f64::consts::TAU;
            let mut out = Vec::with_capacity(lidar.v_steps);
            let mut jumps = 0;
            // The last two ranges of this column: a jump is where the range departs from the
            // straight continuation of the two before it (second difference), so a plane seen
            // at a grazing angle, whose range grows steadily, is not one.
            let mut previous: Option<(f64, Option<f64>)> = None;
            for e in 0..lidar.v_steps {
                let elevation = (lidar.v_min_deg + e as f64 * v_step).to_radians();
                let local = [elevation.cos() * azimuth.cos(), elevation.cos() * azimuth.sin(), elevation.sin()];
                let world = pose.rotate(&local);
                let ray = (a * lidar.v_steps + e) as u64;
                let Some(hit) = scene.hit(origin, world, lidar.max_range_m) else {
                    previous = None;
                    continue;
                };
                let range = hit.distance + lidar.noise_m * gaussian(seed, station, ray);
                if range < lidar.min_range_m || range > lidar.max_range_m {
                    previous = None;
                    continue;
                }
                // Consecutive samples on nearby surfaces that jump: a convex part (§3.2).
                if let Some((p1, Some(p2))) = previous
                    && (range - 2.0 * p1 + p2).abs() > reference_m
                    && range.min(p1) < 5.0
                {
                    jumps += 1;
                }
                previous = Some((range, previous.map(|(p1, _)| p1)));
                let cos = -(hit.normal[0] * world[0] + hit.normal[1] * world[1] + hit.normal[2] * world[2]);
                let cos = cos.clamp(0.0, 1.0);
                let time = a as f64 / lidar.h_steps as f64 * 0.1;
                out.push((
                    local.map(|v| v * range),
                    e as u16,
                    time,
                    cos as f32,
                    range as f32,
                    cos.acos().to_degrees() as f32,
                ));
            }
            (out, jumps, sector)
        })
        .collect();
    let n: usize = columns.iter().map(|(c, _, _)| c.len()).sum();
    let mut cloud = PointCloud {
        ring: Some(Vec::with_capacity(n)),
        time: Some(Vec::with_capacity(n)),
        intensity: Some(Vec::with_capacity(n)),
        extras: vec![("range".into(), Vec::with_capacity(n)), ("incidence_deg".into(), Vec::with_capacity(n))],
        ..Default::default()
    };
    cloud.positions.reserve(n);
    let mut jumps = [0usize; SECTORS];
    for (column, j, sector) in columns {
        jumps[sector] += j;
        for (p, ring, time, intensity, range, incidence) in column {
            cloud.positions.push(p);
            if let (Some(r), Some(t), Some(i)) = (cloud.ring.as_mut(), cloud.time.as_mut(), cloud.intensity.as_mut()) {
                r.push(ring);
                t.push(time);
                i.push(intensity);
            }
            cloud.extras[0].1.push(range);
            cloud.extras[1].1.push(incidence);
        }
    }
    (cloud, jumps)
}

/// How heights are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Heights {
    Fixed,
    Adaptive,
}

/// The rig's platform heights: the upper scene once at 1.90 m, extra acquisitions lowered and
/// raised (and tilted ±20°) where the surface has convex parts.
pub const MAIN_HEIGHT_M: f64 = 1.90;
pub const LOW_HEIGHT_M: f64 = 0.60;
pub const HIGH_HEIGHT_M: f64 = 2.40;
pub const TILT_DEG: f64 = 20.0;
/// Jumps per thousand rays that make a station "convex" enough to trigger extra acquisitions.
pub const JUMPS_PER_MILLE: f64 = 20.0;

/// Stations every `spacing_m` along the path (waypoints in order, closed if it loops), with
/// headings along the path.
pub fn stations_along(path: &[[f64; 2]], spacing_m: f64) -> Vec<([f64; 2], f64)> {
    let mut out = Vec::new();
    for w in path.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let heading = (b[1] - a[1]).atan2(b[0] - a[0]);
        let n = (len / spacing_m).floor().max(1.0) as usize;
        for k in 0..n {
            let t = k as f64 / n as f64;
            out.push(([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])], heading));
        }
    }
    if let Some(&last) = path.last() {
        let heading = out.last().map(|s| s.1).unwrap_or(0.0);
        out.push((last, heading));
    }
    out
}

/// A sensor pose at `xy`, `height`, heading `yaw`, pitched by `pitch_deg` (positive looks up).
pub fn sensor_pose(xy: [f64; 2], height: f64, yaw: f64, pitch_deg: f64) -> Pose {
    let (hy, hp) = (yaw / 2.0, -pitch_deg.to_radians() / 2.0);
    // q = q_yaw(z) · q_pitch(y)
    let (cy, sy, cp, sp) = (hy.cos(), hy.sin(), hp.cos(), hp.sin());
    let q = [cy * cp, -sy * sp, cy * sp, sy * cp];
    Pose::from_translation_wxyz([xy[0], xy[1], height], q).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stations_follow_the_path_and_pitch_looks_up() {
        let s = stations_along(&[[0.0, 0.0], [4.0, 0.0], [4.0, 2.0]], 2.0);
        assert_eq!(s.iter().map(|(p, _)| *p).collect::<Vec<_>>(), vec![[0.0, 0.0], [2.0, 0.0], [4.0, 0.0], [4.0, 2.0]]);
        assert!((s[2].1 - std::f64::consts::FRAC_PI_2).abs() < 1e-12, "heading along the second leg");
        let up = sensor_pose([0.0, 0.0], 1.0, 0.0, 20.0).rotate(&[1.0, 0.0, 0.0]);
        assert!(up[2] > 0.3 && up[0] > 0.9, "+20° pitch tilts the forward axis up: {up:?}");
        let turned = sensor_pose([0.0, 0.0], 1.0, std::f64::consts::FRAC_PI_2, 0.0).rotate(&[1.0, 0.0, 0.0]);
        assert!((turned[1] - 1.0).abs() < 1e-6, "yaw 90° turns x into y: {turned:?}");
    }

    #[test]
    fn every_point_carries_its_range_and_incidence_angle() {
        let scene = crate::sample::room();
        let lidar = Lidar { noise_m: 0.0, ..Lidar::rings(16, 4000) };
        let (cloud, _) = scan(&scene, &sensor_pose([2.0, 2.0], 1.2, 0.3, 0.0), &lidar, 1, 0, 0.01);
        assert!(cloud.len() > 3000, "{}", cloud.len());
        let (range, incidence) = (&cloud.extras[0], &cloud.extras[1]);
        assert_eq!((range.0.as_str(), incidence.0.as_str()), ("range", "incidence_deg"));
        for (i, p) in cloud.positions.iter().enumerate() {
            let norm = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            assert!((norm - range.1[i] as f64).abs() < 1e-4, "point {i}: |p| = {norm}, range {}", range.1[i]);
            assert!((0.0..=90.0).contains(&incidence.1[i]));
        }
        assert_eq!(cloud.ring.as_ref().map(|r| r.iter().max().copied()), Some(Some(15)), "16 rings");
    }

    #[test]
    fn noise_is_deterministic_and_standard_normal() {
        let samples: Vec<f64> = (0..20_000).map(|i| gaussian(7, 1, i)).collect();
        assert_eq!(samples[123], gaussian(7, 1, 123));
        let mean = samples.iter().sum::<f64>() / samples.len() as f64;
        let var = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / samples.len() as f64;
        assert!(mean.abs() < 0.03 && (var - 1.0).abs() < 0.05, "mean {mean}, variance {var}");
    }
}
