//! Which points lie in the overlap between stations (Li et al. §4, steps 1–2). Two tests:
//! - `Boxes`, the paper's: the points of each station inside another station's axis-aligned
//!   bounding box (step 2's `Z_max > X' > Z_min` read as `Z'`);
//! - `Voxels`, finer (`shared/design/papers.md` A2): the points in voxels of edge `r` that more than
//!   one station occupies. A room-sized scan's box covers almost the whole room, so the box test
//!   calls nearly everything overlap; the voxel test finds where two stations really saw the same
//!   surface.

use super::eliminate::Merged;
use foldhash::{HashMap, HashMapExt};
use scanforge_geom::Aabb;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Overlap {
    /// Voxels of edge `r` occupied by more than one station.
    Voxels,
    /// The paper's test: inside another station's bounding box.
    Boxes,
}

impl Overlap {
    pub fn label(self) -> &'static str {
        match self {
            Overlap::Voxels => "voxel overlap",
            Overlap::Boxes => "box overlap (paper)",
        }
    }
}

/// `true` for each point of `merged` that lies in the overlap.
pub fn overlap_mask(merged: &Merged, test: Overlap, r: f64) -> Vec<bool> {
    match test {
        Overlap::Boxes => inside_another_box(merged),
        Overlap::Voxels => in_shared_voxel(merged, r),
    }
}

fn inside_another_box(merged: &Merged) -> Vec<bool> {
    let mut boxes: Vec<Option<Aabb>> = vec![None; merged.stations()];
    for (p, s) in merged.cloud.positions.iter().zip(&merged.station) {
        match &mut boxes[*s as usize] {
            Some(b) => b.include(p),
            empty => *empty = Some(Aabb { min: *p, max: *p }),
        }
    }
    merged
        .cloud
        .positions
        .iter()
        .zip(&merged.station)
        .map(|(p, s)| {
            boxes.iter().enumerate().any(|(t, b)| t != *s as usize && b.as_ref().is_some_and(|b| b.contains(p)))
        })
        .collect()
}

/// A voxel's occupants: the first station seen there, and whether another one was too.
#[derive(Clone, Copy)]
struct Occupancy {
    first: u32,
    shared: bool,
}

fn in_shared_voxel(merged: &Merged, r: f64) -> Vec<bool> {
    let mut voxels: HashMap<[i64; 3], Occupancy> = HashMap::with_capacity(merged.cloud.positions.len() / 2);
    let keys: Vec<[i64; 3]> = merged.cloud.positions.iter().map(|p| merged.voxel(p, r)).collect();
    for (key, s) in keys.iter().zip(&merged.station) {
        voxels.entry(*key).and_modify(|o| o.shared |= o.first != *s).or_insert(Occupancy { first: *s, shared: false });
    }
    keys.iter().map(|k| voxels.get(k).is_some_and(|o| o.shared)).collect()
}
