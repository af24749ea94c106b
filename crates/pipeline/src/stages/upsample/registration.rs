//! LiDAR-to-image registration by mutual information (Wang et al. §3.1, papers.md B2): the
//! camera's pose is refined by maximising the mutual information between the image's grey level
//! and the LiDAR intensity (or, without intensity, the range) of the points projected into it,
//! with the downhill simplex method of Nelder and Mead. Written by hand: a 6-parameter simplex is a
//! few dozen lines, and the optimisation crates (`argmin`) bring far more than this needs.

use nalgebra::{Isometry3, Vector3};
use scanforge_geom::{Camera, Point3, Pose, RgbImage};

/// Histogram bins per axis of the joint distribution.
const BINS: usize = 32;

/// What a refinement found.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Refinement {
    pub mi_before: f64,
    pub mi_after: f64,
    /// The rotation and translation of the correction, degrees and metres.
    pub rotation_deg: f64,
    pub translation_m: f64,
    pub evaluations: usize,
    /// `intensity` or `range`: what the image was compared with.
    pub lidar_value: &'static str,
    #[serde(skip)]
    pub correction: Pose,
}

/// The points of one station in the camera frame and the value each is compared with.
pub struct Scan<'a> {
    pub points: &'a [Point3],
    pub values: &'a [f64],
}

/// The mutual information (nats) between the grey level where each point projects, after the
/// camera frame is moved by `correction`, and the point's value. Points off the picture are left
/// out; fewer than 100 points in view give 0.
pub fn mutual_information(scan: &Scan<'_>, camera: &Camera, grey: &Grey, correction: &Pose) -> f64 {
    let (lo, hi) = value_range(scan.values);
    // Each sample is spread bilinearly over the four nearest cells (a first-order Parzen window),
    // so the information changes smoothly with the pose and the simplex does not stall on steps.
    let mut joint = vec![0f64; BINS * BINS];
    let mut n = 0u32;
    let cell = |t: f64| {
        let x = (t.clamp(0.0, 1.0) * (BINS - 1) as f64).min((BINS - 1) as f64 - 1e-9);
        (x as usize, x - x.floor())
    };
    for (p, v) in scan.points.iter().zip(scan.values) {
        let Some(px) = camera.project(&correction.apply(p), grey.width, grey.height) else { continue };
        let (a, fa) = cell((v - lo) / (hi - lo));
        let (b, fb) = cell(grey.at(px) / 255.0);
        joint[a * BINS + b] += (1.0 - fa) * (1.0 - fb);
        joint[(a + 1) * BINS + b] += fa * (1.0 - fb);
        joint[a * BINS + b + 1] += (1.0 - fa) * fb;
        joint[(a + 1) * BINS + b + 1] += fa * fb;
        n += 1;
    }
    if n < 100 {
        return 0.0;
    }
    let total = n as f64;
    let (mut pa, mut pb) = ([0.0f64; BINS], [0.0f64; BINS]);
    for a in 0..BINS {
        for b in 0..BINS {
            let p = joint[a * BINS + b] / total;
            pa[a] += p;
            pb[b] += p;
        }
    }
    let mut mi = 0.0;
    for a in 0..BINS {
        for b in 0..BINS {
            let p = joint[a * BINS + b] / total;
            if p > 0.0 {
                mi += p * (p / (pa[a] * pb[b])).ln();
            }
        }
    }
    mi
}

/// The 1st–99th percentile range of the values (so a few bright returns do not squash the rest).
fn value_range(values: &[f64]) -> (f64, f64) {
    let mut sorted: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if sorted.is_empty() {
        return (0.0, 1.0);
    }
    sorted.sort_by(f64::total_cmp);
    let (lo, hi) = (sorted[sorted.len() / 100], sorted[sorted.len() * 99 / 100]);
    (lo, if hi > lo { hi } else { lo + 1.0 })
}

/// The picture as grey levels (Rec. 601 luma), sampled bilinearly.
pub struct Grey {
    pub width: u32,
    pub height: u32,
    luma: Vec<f32>,
}

impl Grey {
    pub fn of(image: &RgbImage) -> Grey {
        let luma =
            image.pixels.iter().map(|p| 0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32).collect();
        Grey { width: image.width, height: image.height, luma }
    }

    fn at(&self, px: [f64; 2]) -> f64 {
        let (w, h) = (self.width as usize, self.height as usize);
        let (x, y) = ((px[0] - 0.5).max(0.0), (px[1] - 0.5).max(0.0));
        let (x0, y0) = ((x as usize).min(w - 1), (y as usize).min(h - 1));
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
        let l = |x: usize, y: usize| self.luma[y * w + x];
        let top = l(x0, y0) * (1.0 - fx) + l(x1, y0) * fx;
        let bottom = l(x0, y1) * (1.0 - fx) + l(x1, y1) * fx;
        (top * (1.0 - fy) + bottom * fy) as f64
    }
}

/// A small motion of the camera frame: rotation vector (radians) and translation (metres).
fn correction(x: &[f64; 6]) -> Pose {
    Pose(Isometry3::new(Vector3::new(x[3], x[4], x[5]), Vector3::new(x[0], x[1], x[2])))
}

/// Maximises the mutual information over a 6-DoF correction of the camera frame, starting from
/// none, with initial simplex steps of `step_deg` and `step_m`.
pub fn refine(
    scan: &Scan<'_>,
    camera: &Camera,
    grey: &Grey,
    step_deg: f64,
    step_m: f64,
    lidar_value: &'static str,
) -> Refinement {
    let cost = |x: &[f64; 6]| -mutual_information(scan, camera, grey, &correction(x));
    let r = step_deg.to_radians();
    let (first, used) = nelder_mead(&cost, [0.0; 6], [r, r, r, step_m, step_m, step_m], 300);
    // One restart from there with half the steps: a simplex that collapsed early gets a second look.
    let (best, more) =
        nelder_mead(&cost, first, [r / 2.0, r / 2.0, r / 2.0, step_m / 2.0, step_m / 2.0, step_m / 2.0], 300);
    let evaluations = used + more;
    let mi_before = -cost(&[0.0; 6]);
    let mi_after = -cost(&best);
    // Keep the start when the search found nothing better.
    let best = if mi_after > mi_before { best } else { [0.0; 6] };
    let c = correction(&best);
    Refinement {
        mi_before,
        mi_after: mi_after.max(mi_before),
        rotation_deg: c.rotation_error_deg(&Pose::identity()),
        translation_m: c.translation_error(&Pose::identity()),
        evaluations,
        lidar_value,
        correction: c,
    }
}

/// The downhill simplex of Nelder and Mead (standard coefficients 1, 2, ½, ½) from `start` with
/// per-axis `steps`; stops after `max_evaluations` or when the simplex's values agree to 1e-7.
fn nelder_mead(
    f: &impl Fn(&[f64; 6]) -> f64,
    start: [f64; 6],
    steps: [f64; 6],
    max_evaluations: usize,
) -> ([f64; 6], usize) {
    let mut simplex: Vec<([f64; 6], f64)> = Vec::with_capacity(7);
    simplex.push((start, f(&start)));
    for k in 0..6 {
        let mut x = start;
        x[k] += steps[k];
        simplex.push((x, f(&x)));
    }
    let mut evaluations = 7;
    let lerp = |a: &[f64; 6], b: &[f64; 6], t: f64| -> [f64; 6] { std::array::from_fn(|k| a[k] + t * (b[k] - a[k])) };
    while evaluations < max_evaluations {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        if (simplex[6].1 - simplex[0].1).abs() < 1e-7 {
            break;
        }
        let centroid: [f64; 6] = std::array::from_fn(|k| simplex[..6].iter().map(|(x, _)| x[k]).sum::<f64>() / 6.0);
        let worst = simplex[6];
        let reflected = lerp(&centroid, &worst.0, -1.0);
        let fr = f(&reflected);
        evaluations += 1;
        if fr < simplex[0].1 {
            let expanded = lerp(&centroid, &worst.0, -2.0);
            let fe = f(&expanded);
            evaluations += 1;
            simplex[6] = if fe < fr { (expanded, fe) } else { (reflected, fr) };
        } else if fr < simplex[5].1 {
            simplex[6] = (reflected, fr);
        } else {
            let contracted =
                if fr < worst.1 { lerp(&centroid, &reflected, 0.5) } else { lerp(&centroid, &worst.0, 0.5) };
            let fc = f(&contracted);
            evaluations += 1;
            if fc < worst.1.min(fr) {
                simplex[6] = (contracted, fc);
            } else {
                let best = simplex[0].0;
                for entry in simplex.iter_mut().skip(1) {
                    let x = lerp(&best, &entry.0, 0.5);
                    *entry = (x, f(&x));
                    evaluations += 1;
                }
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    (simplex[0].0, evaluations)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_simplex_finds_the_minimum_of_a_shifted_bowl() {
        let target = [0.1, -0.2, 0.05, 1.0, -2.0, 0.5];
        let f = |x: &[f64; 6]| (0..6).map(|k| (k + 1) as f64 * (x[k] - target[k]).powi(2)).sum::<f64>();
        let (x, evaluations) = nelder_mead(&f, [0.0; 6], [0.5; 6], 3000);
        assert!((0..6).all(|k| (x[k] - target[k]).abs() < 1e-3), "{x:?} after {evaluations}");
    }
}
