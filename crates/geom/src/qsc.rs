//! The quadrilateralized spherical cube (QSC) of O'Neill and Laubscher (1976), as in Calabretta
//! and Greisen (2002, §5.6.3): an equal-area division of the sphere of directions into
//! `6 · 4^level` bins, which Wang et al. §3.2–3.3 (Eq. 3–4) use for their depth maps. The forward
//! equations are those of `shared/design/papers.md` B3 (the paper's Eq. 4 is garbled there).
//! Written by hand: no crate implements the QSC.

use crate::Point3;
use std::f64::consts::{FRAC_1_SQRT_2, PI};

/// The bins of one subdivision level.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qsc {
    level: u32,
}

impl Qsc {
    /// Levels above 12 (100 M bins) are refused: no depth map needs them.
    pub fn new(level: u32) -> Option<Self> {
        (level <= 12).then_some(Qsc { level })
    }

    pub fn level(&self) -> u32 {
        self.level
    }

    /// Bins along a face's edge, `2^level`.
    pub fn side(&self) -> usize {
        1 << self.level
    }

    /// All bins, `6 · 4^level`.
    pub fn bins(&self) -> usize {
        6 * self.side() * self.side()
    }

    /// A bin's angular width `w_N = sqrt(4π / (6 · 4^N))` in radians (papers.md B3).
    pub fn bin_width(&self) -> f64 {
        (4.0 * PI / self.bins() as f64).sqrt()
    }

    /// The bin a direction (any non-zero length) falls in: `face · 4^N + row · 2^N + col`.
    pub fn bin_of(&self, d: &Point3) -> usize {
        let (face, [u, v]) = face_uv(d);
        let side = self.side();
        let cell = |t: f64| (((t + 1.0) * 0.5 * side as f64) as usize).min(side - 1);
        face * side * side + cell(v) * side + cell(u)
    }
}

/// The face (0..6: +z, +x, +y, −x, −y, −z) and its `(u, v) ∈ [−1, 1]²` for a direction.
pub fn face_uv(d: &Point3) -> (usize, [f64; 2]) {
    let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if n == 0.0 || !n.is_finite() {
        return (0, [0.0, 0.0]);
    }
    let [x, y, z] = [d[0] / n, d[1] / n, d[2] / n];
    let (ax, ay, az) = (x.abs(), y.abs(), z.abs());
    // ζ along the face's centre, (ξ, η) along its two axes, each face a right-handed frame.
    let (face, zeta, xi, eta) = if az >= ax && az >= ay {
        if z > 0.0 { (0, z, y, -x) } else { (5, -z, y, x) }
    } else if ax >= ay {
        if x > 0.0 { (1, x, y, z) } else { (3, -x, -y, z) }
    } else if y > 0.0 {
        (2, y, -x, z)
    } else {
        (4, -y, x, z)
    };
    (face, forward(zeta, xi, eta))
}

/// Calabretta and Greisen's forward QSC equations for one face, with `|ξ| ≥ |η|` by symmetry.
fn forward(zeta: f64, xi: f64, eta: f64) -> [f64; 2] {
    if xi.abs() < eta.abs() {
        let [u, v] = forward(zeta, eta, xi);
        return [v, u];
    }
    if xi == 0.0 {
        return [0.0, 0.0];
    }
    let omega = eta / xi;
    let denominator = 1.0 - 1.0 / (2.0 + omega * omega).sqrt();
    let u = xi.signum() * ((1.0 - zeta).max(0.0) / denominator).sqrt();
    let v = u * (12.0 / PI) * (omega.atan() - (omega * FRAC_1_SQRT_2 / (1.0 + omega * omega).sqrt()).asin());
    [u.clamp(-1.0, 1.0), v.clamp(-1.0, 1.0)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::unit_hash;

    /// Uniformly random unit directions (normalised Gaussians, from a seeded hash).
    fn directions(n: usize) -> Vec<Point3> {
        let gauss = |k: u64| {
            let (a, b) = (unit_hash(k).max(1e-300), unit_hash(k ^ 0x9e37_79b9_7f4a_7c15));
            (-2.0 * a.ln()).sqrt() * (2.0 * PI * b).cos()
        };
        (0..n as u64).map(|i| [gauss(3 * i), gauss(3 * i + 1), gauss(3 * i + 2)]).collect()
    }

    /// Pearson's χ² per degree of freedom of the bin counts against a uniform fill.
    fn chi2_per_dof(counts: &[u64]) -> f64 {
        let total: u64 = counts.iter().sum();
        let expected = total as f64 / counts.len() as f64;
        let chi2: f64 = counts.iter().map(|&c| (c as f64 - expected).powi(2) / expected).sum();
        chi2 / (counts.len() - 1) as f64
    }

    #[test]
    fn uniform_directions_fill_every_bin_evenly() {
        // Equal area means a uniform sphere gives Poisson counts: χ²/dof ≈ 1 (± 0.06 at 6144 bins).
        let qsc = Qsc::new(5).expect("level");
        let mut counts = vec![0u64; qsc.bins()];
        let dirs = directions(600_000);
        for d in &dirs {
            counts[qsc.bin_of(d)] += 1;
        }
        let ours = chi2_per_dof(&counts);
        assert!((0.9..1.1).contains(&ours), "QSC χ²/dof {ours}");
        assert!(counts.iter().all(|&c| c > 40), "a starved bin: min {:?}", counts.iter().min());
        // The negative control: the plain (gnomonic) cube is not equal-area and fails the same test.
        let side = qsc.side();
        let mut gnomonic = vec![0u64; qsc.bins()];
        for d in &dirs {
            let (face, _) = face_uv(d);
            let [x, y, z] = *d;
            let m = x.abs().max(y.abs()).max(z.abs());
            let (a, b) = match face {
                0 | 5 => (y / m, x / m),
                1 | 3 => (y / m, z / m),
                _ => (x / m, z / m),
            };
            let cell = |t: f64| (((t + 1.0) * 0.5 * side as f64) as usize).min(side - 1);
            gnomonic[face * side * side + cell(b) * side + cell(a)] += 1;
        }
        assert!(chi2_per_dof(&gnomonic) > 5.0, "gnomonic χ²/dof {}", chi2_per_dof(&gnomonic));
    }

    #[test]
    fn the_face_corner_maps_to_the_corner_and_the_centre_to_the_centre() {
        let (_, uv) = face_uv(&[1.0, 1.0, 1.0]);
        assert!((uv[0].abs() - 1.0).abs() < 1e-9 && (uv[1].abs() - 1.0).abs() < 1e-9, "{uv:?}");
        for (d, face) in [([0.0, 0.0, 2.0], 0), ([3.0, 0.0, 0.0], 1), ([0.0, -1.0, 0.0], 4), ([0.0, 0.0, -1.0], 5)] {
            let (f, uv) = face_uv(&d);
            assert_eq!(f, face, "{d:?}");
            assert!(uv[0].abs() < 1e-12 && uv[1].abs() < 1e-12, "{d:?}: {uv:?}");
        }
        let qsc = Qsc::new(8).expect("level");
        assert_eq!(qsc.bins(), 393_216);
        assert!((qsc.bin_width() - (4.0 * PI / 393_216.0).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn neighbouring_directions_share_a_bin_and_distant_ones_do_not() {
        let qsc = Qsc::new(5).expect("level");
        let a = qsc.bin_of(&[0.3, 0.2, 0.9]);
        assert_eq!(a, qsc.bin_of(&[0.3001, 0.2001, 0.9]));
        assert_ne!(a, qsc.bin_of(&[0.35, 0.2, 0.9]));
    }
}
