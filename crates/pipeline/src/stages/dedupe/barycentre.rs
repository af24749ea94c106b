//! The Gaussian-weighted barycentre of one neighbourhood (Li et al. §4 step 3, Eq. 1 as restored
//! in `shared/design/papers.md` A2): from the plain centroid `θ`,
//! `θ' = Σ w_j p_j / Σ w_j` with `w_j = exp(−‖p_j − θ‖² / r²)`, repeated while `θ` moves by more
//! than 1 % of `r` (at most `MAX_ITERATIONS` times). Each `w_j` is also multiplied by the point's
//! measurement precision when that is on, so the barycentre leans to the better measurement.

use scanforge_geom::Point3;

const MAX_ITERATIONS: usize = 5;
const CONVERGED_FRACTION_OF_R: f64 = 0.01;

/// The barycentre of the points `members` (indices into `points`, with `precision` their
/// weights) and the final weight of each member, normalised to sum to 1.
pub fn gaussian_barycentre(points: &[Point3], precision: &[f64], members: &[u32], r: f64) -> (Point3, Vec<f64>) {
    let n = members.len() as f64;
    let mut theta = [0.0; 3];
    for &m in members {
        for a in 0..3 {
            theta[a] += points[m as usize][a] / n;
        }
    }
    let mut weights = vec![1.0 / n; members.len()];
    for _ in 0..MAX_ITERATIONS {
        let mut sum = 0.0;
        for (w, &m) in weights.iter_mut().zip(members) {
            let p = points[m as usize];
            let d2 = (0..3).map(|a| (p[a] - theta[a]).powi(2)).sum::<f64>();
            *w = (-d2 / (r * r)).exp() * precision[m as usize];
            sum += *w;
        }
        if !(sum > 0.0 && sum.is_finite()) {
            // Every weight underflowed (a member far beyond r): fall back to the plain centroid.
            weights.fill(1.0 / n);
            break;
        }
        let mut next = [0.0; 3];
        for (w, &m) in weights.iter_mut().zip(members) {
            *w /= sum;
            for a in 0..3 {
                next[a] += *w * points[m as usize][a];
            }
        }
        let moved = (0..3).map(|a| (next[a] - theta[a]).powi(2)).sum::<f64>().sqrt();
        theta = next;
        if moved <= CONVERGED_FRACTION_OF_R * r {
            break;
        }
    }
    (theta, weights)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_symmetric_neighbourhood_stays_at_its_centre_and_an_outlier_weighs_less() {
        let points = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 1.0, 0.0], [0.5, -1.0, 0.0]];
        let (theta, weights) = gaussian_barycentre(&points, &[1.0; 4], &[0, 1, 2, 3], 1.0);
        assert!((theta[0] - 0.5).abs() < 1e-12 && theta[1].abs() < 1e-12, "{theta:?}");
        assert!((weights.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        // Three points together and one 2 r away: the barycentre stays nearer the three than the
        // plain centroid (0.5) does.
        let points = [[0.0, 0.0, 0.0], [0.0, 0.1, 0.0], [0.1, 0.0, 0.0], [2.0, 0.0, 0.0]];
        let (theta, weights) = gaussian_barycentre(&points, &[1.0; 4], &[0, 1, 2, 3], 1.0);
        assert!(theta[0] < 0.2, "{theta:?}");
        assert!(weights[3] < weights[0] / 10.0, "{weights:?}");
    }

    #[test]
    fn precision_pulls_the_barycentre_to_the_better_measurement() {
        let points = [[0.0, 0.0, 0.0], [0.002, 0.0, 0.0]];
        let (equal, _) = gaussian_barycentre(&points, &[1.0, 1.0], &[0, 1], 0.01);
        let (leaning, _) = gaussian_barycentre(&points, &[4.0, 1.0], &[0, 1], 0.01);
        assert!((equal[0] - 0.001).abs() < 1e-12);
        assert!((leaning[0] - 0.0004).abs() < 2e-5, "{leaning:?}");
    }
}
