//! The camera's picture for the `image` observation: a small software rasteriser of what
//! the UAV's forward camera sees — sky, sea, hull, superstructure, pad and marker —
//! flat-shaded in grey levels, depth-tested per pixel.
//!
//! The camera frame: x along the view, y to the right, z down the image. The sea is the
//! mean surface, an infinite plane: a pixel whose ray points below the horizon sees it
//! unless a nearer face covers it, so the sea needs no polygons. Everything else is a
//! convex polygon in the ship's frame, clipped at the near plane and filled with depth
//! interpolated as 1/x (linear in the image, so perspective-correct).

use nalgebra::Vector3;

use crate::fdm::sea::{ShipParams, ShipPose};

/// Grey levels: distinct for each surface, as a segmentation a small CNN separates
/// without colour.
const SKY: f32 = 0.85;
const SEA: f32 = 0.2;
const HULL_SIDE: f32 = 0.35;
const DECK: f32 = 0.5;
const SUPERSTRUCTURE_SIDE: f32 = 0.3;
const SUPERSTRUCTURE_TOP: f32 = 0.42;
const PAD: f32 = 0.68;
const MARKER: f32 = 1.0;
/// The marker's centre square, a third of its side: the pattern that tells it apart.
const MARKER_CENTRE: f32 = 0.05;
/// Nothing nearer than this along the view is drawn (m).
const NEAR_M: f64 = 0.05;
/// The pad's disc, as a polygon of this many sides.
const PAD_SIDES: usize = 16;

/// Where the camera is and how it looks.
#[derive(Clone, Copy, Debug)]
pub struct View {
    pub position_ned: Vector3<f64>,
    pub yaw_rad: f64,
    pub pitch_down_rad: f64,
    pub fov_rad: f64,
    /// The square image's side, px.
    pub pixels: usize,
}

impl View {
    /// A world point in the camera frame (x along the view, y right, z down the image).
    fn to_camera(&self, p: Vector3<f64>) -> Vector3<f64> {
        let d = p - self.position_ned;
        let (ys, yc) = self.yaw_rad.sin_cos();
        let (ps, pc) = self.pitch_down_rad.sin_cos();
        let (f, r, down) = (yc * d.x + ys * d.y, -ys * d.x + yc * d.y, d.z);
        Vector3::new(pc * f + ps * down, r, -ps * f + pc * down)
    }

    fn focal_px(&self) -> f64 {
        self.pixels as f64 / 2.0 / (self.fov_rad / 2.0).tan()
    }
}

/// One flat-shaded face: a convex polygon in the ship's frame.
struct Face {
    corners: Vec<Vector3<f64>>,
    shade: f32,
}

/// The faces of an axis-aligned box in the ship's frame (z down: `lo.z` is its top): its
/// top and four sides; its bottom is never seen.
fn box_faces(lo: Vector3<f64>, hi: Vector3<f64>, top: f32, side: f32, faces: &mut Vec<Face>) {
    let c = |x: f64, y: f64, z: f64| Vector3::new(x, y, z);
    let (t, b) = (lo.z, hi.z);
    faces.push(Face { corners: vec![c(lo.x, lo.y, t), c(hi.x, lo.y, t), c(hi.x, hi.y, t), c(lo.x, hi.y, t)], shade: top });
    for (a, bb) in [((lo.x, lo.y), (hi.x, lo.y)), ((hi.x, lo.y), (hi.x, hi.y)), ((hi.x, hi.y), (lo.x, hi.y)), ((lo.x, hi.y), (lo.x, lo.y))] {
        faces.push(Face { corners: vec![c(a.0, a.1, t), c(bb.0, bb.1, t), c(bb.0, bb.1, b), c(a.0, a.1, b)], shade: side });
    }
}

/// The ship as faces: the hull above the waterline, the superstructure, the pad and its
/// marker raised a few centimetres so that they win the depth test against the deck.
fn ship_faces(ship: &ShipParams) -> Vec<Face> {
    let mut faces = Vec::with_capacity(16);
    let deck = -ship.freeboard_m;
    box_faces(Vector3::new(-ship.length_m / 2.0, -ship.beam_m / 2.0, deck), Vector3::new(ship.length_m / 2.0, ship.beam_m / 2.0, 0.0), DECK, HULL_SIDE, &mut faces);
    let half_w = ship.beam_m / 2.0 - 0.5;
    box_faces(
        Vector3::new(ship.superstructure_aft_m, -half_w, deck - ship.superstructure_height_m),
        Vector3::new(ship.superstructure_fore_m, half_w, deck),
        SUPERSTRUCTURE_TOP,
        SUPERSTRUCTURE_SIDE,
        &mut faces,
    );
    let disc = (0..PAD_SIDES)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / PAD_SIDES as f64;
            Vector3::new(ship.pad_x_m + ship.pad_radius_m * a.cos(), ship.pad_radius_m * a.sin(), deck - 0.02)
        })
        .collect();
    faces.push(Face { corners: disc, shade: PAD });
    let square = |half: f64, z: f64| vec![Vector3::new(ship.pad_x_m - half, -half, z), Vector3::new(ship.pad_x_m + half, -half, z), Vector3::new(ship.pad_x_m + half, half, z), Vector3::new(ship.pad_x_m - half, half, z)];
    faces.push(Face { corners: square(ship.marker_side_m / 2.0, deck - 0.04), shade: MARKER });
    faces.push(Face { corners: square(ship.marker_side_m / 6.0, deck - 0.06), shade: MARKER_CENTRE });
    faces
}

/// Draw the view of the ship at `pose` into `image` (row-major, `pixels`², values in
/// [0, 1]); `depth` is scratch of the same size.
pub fn render(view: &View, pose: &ShipPose, ship: &ShipParams, image: &mut [f32], depth: &mut [f64]) {
    let n = view.pixels;
    debug_assert!(image.len() == n * n && depth.len() == n * n);
    let focal = view.focal_px();
    let centre = n as f64 / 2.0;
    let (ps, pc) = view.pitch_down_rad.sin_cos();
    // The background: sea below the horizon, sky above — a ray's downward component in
    // the heading frame is ps·x + pc·z for the camera ray (1, ·, z).
    for row in 0..n {
        let z = (row as f64 + 0.5 - centre) / focal;
        let shade = if ps + pc * z > 0.0 { SEA } else { SKY };
        image[row * n..(row + 1) * n].fill(shade);
    }
    depth.fill(0.0);
    for face in ship_faces(ship) {
        let corners: Vec<Vector3<f64>> = face.corners.iter().map(|c| view.to_camera(pose.to_world(*c))).collect();
        let clipped = clip_near(&corners);
        if clipped.len() < 3 {
            continue;
        }
        // Screen position (u right, v down) and 1/x of each corner.
        let screen: Vec<(f64, f64, f64)> = clipped.iter().map(|p| (centre + focal * p.y / p.x, centre + focal * p.z / p.x, 1.0 / p.x)).collect();
        for i in 1..screen.len() - 1 {
            fill_triangle([screen[0], screen[i], screen[i + 1]], face.shade, n, image, depth);
        }
    }
}

/// Sutherland–Hodgman against the near plane x = NEAR_M.
fn clip_near(polygon: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
    let mut out = Vec::with_capacity(polygon.len() + 2);
    for (i, a) in polygon.iter().enumerate() {
        let b = polygon[(i + 1) % polygon.len()];
        let (a_in, b_in) = (a.x >= NEAR_M, b.x >= NEAR_M);
        if a_in {
            out.push(*a);
        }
        if a_in != b_in {
            let t = (NEAR_M - a.x) / (b.x - a.x);
            out.push(a + (b - a) * t);
        }
    }
    out
}

/// Fill the pixels whose centres lie inside the triangle (u, v, 1/x corners) where it is
/// nearer than what is drawn there.
fn fill_triangle(t: [(f64, f64, f64); 3], shade: f32, n: usize, image: &mut [f32], depth: &mut [f64]) {
    let [(u0, v0, w0), (u1, v1, w1), (u2, v2, w2)] = t;
    let area = (u1 - u0) * (v2 - v0) - (u2 - u0) * (v1 - v0);
    if area.abs() < 1e-12 {
        return;
    }
    let clamp = |x: f64| x.clamp(0.0, n as f64 - 1.0);
    let (c0, c1) = (clamp(u0.min(u1).min(u2).floor()) as usize, clamp(u0.max(u1).max(u2).ceil()) as usize);
    let (r0, r1) = (clamp(v0.min(v1).min(v2).floor()) as usize, clamp(v0.max(v1).max(v2).ceil()) as usize);
    for row in r0..=r1 {
        let v = row as f64 + 0.5;
        for col in c0..=c1 {
            let u = col as f64 + 0.5;
            // Barycentric weights from edge functions; all of one sign inside.
            let b0 = ((u1 - u) * (v2 - v) - (u2 - u) * (v1 - v)) / area;
            let b1 = ((u2 - u) * (v0 - v) - (u0 - u) * (v2 - v)) / area;
            let b2 = 1.0 - b0 - b1;
            if b0 < 0.0 || b1 < 0.0 || b2 < 0.0 {
                continue;
            }
            let w = b0 * w0 + b1 * w1 + b2 * w2;
            let i = row * n + col;
            if w > depth[i] {
                depth[i] = w;
                image[i] = shade;
            }
        }
    }
}
