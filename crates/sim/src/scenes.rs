//! Indoor scenes built from primitives, deterministic from a seed: walls with a door and windows,
//! floor and ceiling, desks, shelves, columns, and wall-mounted convex objects (boxes, cylinders,
//! a ring, lettering relief) like the objects of Li et al. Fig. 1 and Fig. 3, whose shadows only
//! a height-adjusted scan fills.

use crate::primitives::{cylinder, ring, tessellated_box};
use crate::scene::{Material, Scene};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scanforge_geom::Mesh;

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SceneKind {
    Office,
    Corridor,
    Warehouse,
}

impl std::str::FromStr for SceneKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "office" => Ok(SceneKind::Office),
            "corridor" => Ok(SceneKind::Corridor),
            "warehouse" => Ok(SceneKind::Warehouse),
            other => Err(format!("unknown scene {other:?}; expected office, corridor or warehouse")),
        }
    }
}

/// A scene and the path the robot drives through it (waypoints on the floor, metres).
pub struct Site {
    pub scene: Scene,
    pub path: Vec<[f64; 2]>,
    pub kind: SceneKind,
}

const WALL: Material = Material { base: [214, 206, 190], checker: Some(([200, 192, 176], 0.5)) };
const FLOOR: Material = Material { base: [120, 110, 100], checker: Some(([95, 88, 80], 0.6)) };
const CEILING: Material = Material { base: [235, 235, 230], checker: None };
const WOOD: Material = Material { base: [140, 95, 55], checker: None };
const METAL: Material = Material { base: [90, 110, 140], checker: None };
const COLUMN: Material = Material { base: [170, 170, 175], checker: None };
const ACCENT: [Material; 4] = [
    Material { base: [200, 60, 50], checker: None },
    Material { base: [50, 150, 80], checker: None },
    Material { base: [230, 180, 40], checker: None },
    Material { base: [60, 90, 190], checker: None },
];
const THICK: f64 = 0.1;

/// A room's shell: floor, ceiling and four walls, the −y wall with a door opening and the +y
/// wall with windows (openings through which rays leave the scene).
fn shell(parts: &mut Vec<(Mesh, Material)>, w: f64, d: f64, h: f64, tess: usize) {
    parts.push((tessellated_box([0.0, 0.0, -THICK], [w, d, 0.0], tess), FLOOR));
    parts.push((tessellated_box([0.0, 0.0, h], [w, d, h + THICK], tess), CEILING));
    parts.push((tessellated_box([-THICK, 0.0, 0.0], [0.0, d, h], tess), WALL));
    parts.push((tessellated_box([w, 0.0, 0.0], [w + THICK, d, h], tess), WALL));
    // −y wall with a 1 m × 2.1 m door at x ∈ [1, 2].
    parts.push((tessellated_box([0.0, -THICK, 0.0], [1.0, 0.0, h], tess), WALL));
    parts.push((tessellated_box([2.0, -THICK, 0.0], [w, 0.0, h], tess), WALL));
    parts.push((tessellated_box([1.0, -THICK, 2.1], [2.0, 0.0, h], 1), WALL));
    // +y wall with windows (0.9 – 2.0 m high) every 3 m.
    let mut x = 0.0;
    while x < w {
        let (a, b) = ((x + 1.0).min(w), (x + 2.2).min(w));
        parts.push((tessellated_box([x, d, 0.0], [a, d + THICK, h], tess), WALL));
        if a < w {
            parts.push((tessellated_box([a, d, 0.0], [b, d + THICK, 0.9], 1), WALL));
            parts.push((tessellated_box([a, d, 2.0], [b, d + THICK, h], 1), WALL));
        }
        x = b;
    }
}

fn desk(parts: &mut Vec<(Mesh, Material)>, x: f64, y: f64) {
    parts.push((tessellated_box([x, y, 0.72], [x + 1.4, y + 0.7, 0.75], 2), WOOD));
    for (dx, dy) in [(0.05, 0.05), (1.3, 0.05), (0.05, 0.6), (1.3, 0.6)] {
        parts.push((tessellated_box([x + dx, y + dy, 0.0], [x + dx + 0.05, y + dy + 0.05, 0.72], 1), METAL));
    }
}

fn shelf(parts: &mut Vec<(Mesh, Material)>, x: f64, y: f64, levels: usize, w: f64, h: f64, tess: usize) {
    for k in 0..=levels {
        let z = k as f64 * h / levels as f64;
        parts.push((tessellated_box([x, y, z], [x + w, y + 0.5, z + 0.03], tess), METAL));
    }
    parts.push((tessellated_box([x, y, 0.0], [x + 0.04, y + 0.5, h], 1), METAL));
    parts.push((tessellated_box([x + w - 0.04, y, 0.0], [x + w, y + 0.5, h], 1), METAL));
}

/// Convex objects on the wall x = 0 (a box, a cylinder, a ring, relief letters), 0.3–1.6 m up:
/// their undersides and the wall right below them are what a 1.90 m scanner cannot see.
fn wall_objects(parts: &mut Vec<(Mesh, Material)>, y0: f64, rng: &mut ChaCha8Rng) {
    let z = 0.3 + rng.random::<f64>() * 0.3;
    parts.push((tessellated_box([0.0, y0, z], [0.35, y0 + 0.6, z + 0.25], 2), ACCENT[0]));
    parts.push((cylinder([0.2, y0 + 1.3], 0.18, z + 0.1, z + 0.5, 24), ACCENT[1]));
    parts.push((ring([0.12, y0 + 2.2, z + 0.6], 0, 0.3, 0.08, 32), ACCENT[2]));
    // Relief lettering "LI": raised bars 4 cm off the wall.
    let (lz, ly) = (z + 1.0, y0 + 2.9);
    for (a, b) in [
        ([0.0, ly, lz], [0.04, ly + 0.05, lz + 0.4]),
        ([0.0, ly, lz], [0.04, ly + 0.25, lz + 0.05]),
        ([0.0, ly + 0.4, lz], [0.04, ly + 0.45, lz + 0.4]),
    ] {
        parts.push((tessellated_box(a, b, 1), ACCENT[3]));
    }
}

/// The scene of `kind`, with furniture placed from `seed`.
pub fn build(kind: SceneKind, seed: u64) -> Site {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut parts = Vec::new();
    let path = match kind {
        SceneKind::Office => {
            let (w, d, h) = (8.0, 6.0, 3.0);
            shell(&mut parts, w, d, h, 8);
            for (i, (x, y)) in [(3.0, 1.0), (5.5, 1.0), (3.0, 4.2), (5.5, 4.2)].into_iter().enumerate() {
                let j = rng.random::<f64>() * 0.3;
                desk(&mut parts, x + j, y + if i % 2 == 0 { 0.0 } else { j });
            }
            shelf(&mut parts, w - 0.6, 1.0, 4, 0.5, 2.0, 2);
            parts.push((cylinder([4.6, 3.0], 0.2, 0.0, h, 32), COLUMN));
            wall_objects(&mut parts, 1.0, &mut rng);
            vec![[1.5, 2.8], [6.5, 2.8], [6.5, 3.4], [1.5, 3.4]]
        }
        SceneKind::Corridor => {
            let (w, d, h) = (20.0, 2.4, 2.8);
            shell(&mut parts, w, d, h, 10);
            wall_objects(&mut parts, 0.4, &mut rng);
            for k in 0..4 {
                parts.push((
                    tessellated_box([3.0 + 4.5 * k as f64, d - 0.35, 0.0], [3.6 + 4.5 * k as f64, d, 1.2], 2),
                    ACCENT[k % 4],
                ));
            }
            vec![[1.0, 1.2], [19.0, 1.2]]
        }
        SceneKind::Warehouse => {
            let (w, d, h) = (24.0, 16.0, 7.0);
            shell(&mut parts, w, d, h, 24);
            for row in 0..4 {
                for bay in 0..5 {
                    shelf(&mut parts, 3.0 + bay as f64 * 3.8, 2.5 + row as f64 * 3.2, 5, 3.5, 4.5, 12);
                }
            }
            for k in 0..4 {
                parts.push((cylinder([1.5 + k as f64 * 7.0, 1.0], 0.25, 0.0, h, 48), COLUMN));
            }
            wall_objects(&mut parts, 3.0, &mut rng);
            vec![[1.5, 1.8], [22.5, 1.8], [22.5, 14.5], [1.5, 14.5]]
        }
    };
    Site { scene: Scene::from_parts(&parts), path, kind }
}
