//! The static lab around the robot, ray-cast once per camera at start-up.
//!
//! A flat or random background would make vision too easy (or too hard in the wrong way):
//! a lab has edges, corners and texture that give the marker detector candidate quads to
//! reject, and a real stereo pair sees the same wall at a consistent disparity. So the
//! background is a small 3D room (floor tiles, walls, a table, a cabinet) cast through each
//! camera's model, with 2x2 supersampling. It never contains orange, the cork's colour.

use glam::{DVec2, DVec3};

use myoflow_camera_model::PinholeCamera;

/// BGR colour with components in 0..=255.
type Bgr = DVec3;

const FRONT_WALL_X_M: f64 = 3.2;
const SIDE_WALL_Y_M: f64 = 2.6;
const CEILING_Z_M: f64 = 3.0;
const TILE_M: f64 = 0.6;
const GROUT_M: f64 = 0.006;

/// Axis-aligned box with a base colour (furniture).
struct Block {
    min: DVec3,
    max: DVec3,
    colour: Bgr,
}

/// What a ray hit.
enum Surface {
    Floor,
    FrontWall,
    RightWall,
    OtherWall,
    /// Furniture block index and the face normal's axis (0 = x, 1 = y, 2 = z) and sign.
    Block(usize, usize, f64),
}

struct Room {
    seed: u64,
    blocks: Vec<Block>,
}

fn bgr(b: f64, g: f64, r: f64) -> Bgr {
    DVec3::new(b, g, r)
}

impl Room {
    fn new(seed: u64) -> Self {
        let mut blocks = Vec::new();
        // Lab table to the front right, with four legs.
        let (tx0, tx1, ty0, ty1) = (1.5, 2.3, -1.9, -0.5);
        blocks.push(Block {
            min: DVec3::new(tx0, ty0, 0.72),
            max: DVec3::new(tx1, ty1, 0.76),
            colour: bgr(200.0, 205.0, 205.0),
        });
        for (x, y) in [(tx0, ty0), (tx0, ty1), (tx1, ty0), (tx1, ty1)] {
            let (x0, y0) = (x.min(tx1 - 0.05), y.min(ty1 - 0.05));
            blocks.push(Block {
                min: DVec3::new(x0, y0, 0.0),
                max: DVec3::new(x0 + 0.05, y0 + 0.05, 0.72),
                colour: bgr(70.0, 70.0, 75.0),
            });
        }
        // A dark instrument box on the table.
        blocks.push(Block {
            min: DVec3::new(1.8, -1.5, 0.76),
            max: DVec3::new(2.1, -1.1, 0.98),
            colour: bgr(60.0, 55.0, 50.0),
        });
        // Grey-blue cabinets along the front wall and a rack against the right wall.
        blocks.push(Block {
            min: DVec3::new(FRONT_WALL_X_M - 0.5, -0.2, 0.0),
            max: DVec3::new(FRONT_WALL_X_M, 1.4, 0.9),
            colour: bgr(150.0, 135.0, 120.0),
        });
        blocks.push(Block {
            min: DVec3::new(0.4, -SIDE_WALL_Y_M, 0.0),
            max: DVec3::new(1.1, -SIDE_WALL_Y_M + 0.45, 1.9),
            colour: bgr(95.0, 100.0, 100.0),
        });
        Self { seed, blocks }
    }

    /// Nearest surface along a ray, with the hit distance.
    fn cast(&self, origin: DVec3, dir: DVec3) -> Option<(f64, Surface)> {
        let mut best: Option<(f64, Surface)> = None;
        let mut consider = |t: f64, s: Surface| {
            if t > 0.0 && best.as_ref().is_none_or(|(bt, _)| t < *bt) {
                best = Some((t, s));
            }
        };
        if dir.z < 0.0 {
            consider(-origin.z / dir.z, Surface::Floor);
        }
        if dir.z > 0.0 {
            consider((CEILING_Z_M - origin.z) / dir.z, Surface::OtherWall);
        }
        if dir.x > 0.0 {
            consider((FRONT_WALL_X_M - origin.x) / dir.x, Surface::FrontWall);
        }
        if dir.x < 0.0 {
            consider((-2.0 - origin.x) / dir.x, Surface::OtherWall);
        }
        if dir.y < 0.0 {
            consider((-SIDE_WALL_Y_M - origin.y) / dir.y, Surface::RightWall);
        }
        if dir.y > 0.0 {
            consider((SIDE_WALL_Y_M - origin.y) / dir.y, Surface::OtherWall);
        }
        for (i, b) in self.blocks.iter().enumerate() {
            if let Some((t, axis, sign)) = slab(origin, dir, b) {
                consider(t, Surface::Block(i, axis, sign));
            }
        }
        best
    }

    fn shade(&self, origin: DVec3, dir: DVec3) -> Bgr {
        let Some((t, surface)) = self.cast(origin, dir) else {
            return bgr(128.0, 128.0, 128.0);
        };
        let p = origin + dir * t;
        let base = match surface {
            Surface::Floor => self.floor(p),
            Surface::FrontWall => self.front_wall(p),
            Surface::RightWall => self.right_wall(p),
            Surface::OtherWall => {
                bgr(190.0, 195.0, 195.0) * (0.9 + 0.1 * self.noise(p.x + p.y, p.z, 0.5, 11))
            }
            Surface::Block(i, axis, sign) => self.block(i, axis, sign, p),
        };
        // Light from the ceiling: farther surfaces are a little darker.
        let falloff = 1.0 / (1.0 + 0.025 * t * t);
        base * (0.75 + 0.25 * falloff)
    }

    fn floor(&self, p: DVec3) -> Bgr {
        let (tx, ty) = ((p.x / TILE_M).floor(), (p.y / TILE_M).floor());
        let (fx, fy) = (p.x - tx * TILE_M, p.y - ty * TILE_M);
        let grout = fx < GROUT_M || fy < GROUT_M;
        let tint = hash01(self.seed, tx as i64, ty as i64, 1) - 0.5;
        let dirt = self.noise(p.x, p.y, 0.35, 2);
        let fine = self.noise(p.x, p.y, 0.04, 3);
        let mut c = bgr(150.0, 152.0, 146.0)
            * (1.0 + 0.06 * tint)
            * (0.88 + 0.12 * dirt)
            * (0.95 + 0.05 * fine);
        if grout {
            c *= 0.62;
        }
        // A blue tape line on the floor, as labs mark safety zones.
        if (p.x - 1.25).abs() < 0.025 && p.y < 1.0 {
            c = bgr(150.0, 95.0, 45.0) * (0.9 + 0.1 * dirt);
        }
        // Walls and furniture shade the floor near them (cheap ambient occlusion).
        let d_wall = (FRONT_WALL_X_M - p.x).min(SIDE_WALL_Y_M - p.y.abs());
        c * (0.8 + 0.2 * (d_wall / 0.4).clamp(0.0, 1.0))
    }

    fn front_wall(&self, p: DVec3) -> Bgr {
        let stain = self.noise(p.y, p.z, 0.6, 4);
        if p.z < 0.1 {
            return bgr(70.0, 72.0, 75.0);
        }
        // Posters: muted blue/green rectangles with a light frame.
        for (y0, y1, z0, z1, colour) in [
            (-1.9, -1.2, 0.9, 1.8, bgr(120.0, 110.0, 70.0)),
            (-2.4, -2.05, 0.5, 1.2, bgr(95.0, 130.0, 90.0)),
        ] {
            if p.y > y0 && p.y < y1 && p.z > z0 && p.z < z1 {
                let inner =
                    p.y > y0 + 0.03 && p.y < y1 - 0.03 && p.z > z0 + 0.03 && p.z < z1 - 0.03;
                return if inner {
                    colour * (0.9 + 0.1 * self.noise(p.y, p.z, 0.05, 5))
                } else {
                    bgr(225.0, 228.0, 228.0)
                };
            }
        }
        // A grey socket strip.
        if (0.3..0.36).contains(&p.z) && p.y < -0.4 {
            return bgr(170.0, 170.0, 168.0);
        }
        bgr(178.0, 196.0, 206.0) * (0.93 + 0.07 * stain)
    }

    fn right_wall(&self, p: DVec3) -> Bgr {
        if p.z < 0.1 {
            return bgr(70.0, 72.0, 75.0);
        }
        // Door with a frame and a handle.
        if p.x > 1.5 && p.x < 2.4 && p.z < 2.05 {
            if p.x < 1.55 || p.x > 2.35 || p.z > 2.0 {
                return bgr(90.0, 92.0, 95.0);
            }
            if (p.x - 2.25).abs() < 0.06 && (p.z - 1.0).abs() < 0.015 {
                return bgr(200.0, 200.0, 205.0);
            }
            return bgr(135.0, 125.0, 115.0) * (0.95 + 0.05 * self.noise(p.x, p.z, 0.2, 6));
        }
        bgr(196.0, 200.0, 200.0) * (0.93 + 0.07 * self.noise(p.x, p.z, 0.6, 7))
    }

    fn block(&self, i: usize, axis: usize, sign: f64, p: DVec3) -> Bgr {
        let b = &self.blocks[i];
        let light = match (axis, sign > 0.0) {
            (2, true) => 1.0,
            (2, false) => 0.5,
            (0, false) => 0.85,
            _ => 0.7,
        };
        let mut c = b.colour * light * (0.95 + 0.05 * self.noise(p.x + p.z, p.y + p.z, 0.1, 8));
        // Cabinet doors: dark seams every 0.4 m and a handle.
        if b.max.z - b.min.z > 0.5 && axis != 2 {
            let along = if axis == 0 {
                p.y - b.min.y
            } else {
                p.x - b.min.x
            };
            let seam = along.rem_euclid(0.4);
            if seam < 0.008 {
                c *= 0.5;
            } else if (seam - 0.35).abs() < 0.01 && (p.z - (b.max.z - 0.15)).abs() < 0.04 {
                c = bgr(205.0, 205.0, 210.0);
            }
        }
        c
    }

    /// Smooth value noise in 0..1 with feature size `scale` (m).
    fn noise(&self, x: f64, y: f64, scale: f64, channel: u64) -> f64 {
        let (x, y) = (x / scale, y / scale);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (smooth(x - x0), smooth(y - y0));
        let (ix, iy) = (x0 as i64, y0 as i64);
        let h = |dx: i64, dy: i64| hash01(self.seed, ix + dx, iy + dy, channel);
        let top = h(0, 0) + (h(1, 0) - h(0, 0)) * fx;
        let bottom = h(0, 1) + (h(1, 1) - h(0, 1)) * fx;
        top + (bottom - top) * fy
    }
}

fn smooth(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// Deterministic hash of a lattice cell to 0..1 (splitmix64 finaliser).
fn hash01(seed: u64, x: i64, y: i64, channel: u64) -> f64 {
    let mut z = seed
        ^ (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ channel.wrapping_mul(0x1656_67B1_9E37_79F9);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// Ray-box intersection: entry distance and the entered face (axis, outward normal sign).
fn slab(o: DVec3, d: DVec3, b: &Block) -> Option<(f64, usize, f64)> {
    let mut t_near = f64::NEG_INFINITY;
    let mut t_far = f64::INFINITY;
    let mut axis = 0;
    let mut sign = 0.0;
    for a in 0..3 {
        if d[a].abs() < 1e-12 {
            if o[a] < b.min[a] || o[a] > b.max[a] {
                return None;
            }
            continue;
        }
        let (t0, t1) = ((b.min[a] - o[a]) / d[a], (b.max[a] - o[a]) / d[a]);
        let (t_in, t_out, s) = if t0 < t1 {
            (t0, t1, -1.0)
        } else {
            (t1, t0, 1.0)
        };
        if t_in > t_near {
            t_near = t_in;
            axis = a;
            sign = s;
        }
        t_far = t_far.min(t_out);
    }
    (t_near <= t_far && t_near > 0.0).then_some((t_near, axis, sign))
}

/// Fills `out` (BGR8, `width * 3` bytes per row) with the lab as `cam` sees it.
pub(crate) fn render_background(cam: &PinholeCamera, seed: u64, out: &mut [u8]) {
    let room = Room::new(seed);
    let origin = cam.centre();
    let (w, h) = (cam.width as usize, cam.height as usize);
    const SUB: [f64; 2] = [-0.25, 0.25];
    for v in 0..h {
        for u in 0..w {
            let mut acc = DVec3::ZERO;
            for sy in SUB {
                for sx in SUB {
                    let px = DVec2::new(u as f64 + sx, v as f64 + sy);
                    acc += room.shade(origin, cam.pixel_ray(px));
                }
            }
            // Mild lens vignetting.
            let r = (DVec2::new(u as f64, v as f64) - DVec2::new(w as f64, h as f64) / 2.0)
                .length()
                / (w as f64 / 2.0);
            let c = acc / 4.0 * (1.0 - 0.18 * r * r);
            let i = (v * w + u) * 3;
            if let Some(px) = out.get_mut(i..i + 3) {
                px[0] = c.x.clamp(0.0, 255.0) as u8;
                px[1] = c.y.clamp(0.0, 255.0) as u8;
                px[2] = c.z.clamp(0.0, 255.0) as u8;
            }
        }
    }
}
