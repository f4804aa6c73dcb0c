//! The lab's scene as flat-coloured triangles in clip space: ground, walls (compressed while
//! the pole tip is in contact), cart, pole, tip mass, the force arrows F and u and a fading trail
//! of the tip. Pure geometry (no GPU): the GPU layer only uploads the vertices.

use crate::plant::{Contact, Params};
use glam::Vec2;

/// One vertex: clip-space position and RGBA colour (sRGB-encoded, 0–1).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Vertex {
    pub pos: [f32; 2],
    pub color: [f32; 4],
}

/// The palette. Tests read pixels back and compare with these.
pub mod colors {
    pub const SKY: [f32; 4] = [0.063, 0.086, 0.133, 1.0];
    pub const GROUND: [f32; 4] = [0.20, 0.23, 0.29, 1.0];
    pub const TICK: [f32; 4] = [0.36, 0.40, 0.48, 1.0];
    pub const WALL: [f32; 4] = [0.42, 0.47, 0.55, 1.0];
    pub const WALL_HOT: [f32; 4] = [0.93, 0.33, 0.30, 1.0];
    pub const CART: [f32; 4] = [0.29, 0.56, 0.89, 1.0];
    pub const CART_DRAG: [f32; 4] = [0.48, 0.72, 0.98, 1.0];
    pub const WHEEL: [f32; 4] = [0.12, 0.14, 0.18, 1.0];
    pub const POLE: [f32; 4] = [0.93, 0.90, 0.82, 1.0];
    pub const TIP: [f32; 4] = [0.98, 0.76, 0.25, 1.0];
    pub const ARROW_F: [f32; 4] = [0.98, 0.55, 0.20, 1.0];
    pub const ARROW_U: [f32; 4] = [0.35, 0.85, 0.80, 1.0];
    pub const TRAIL: [f32; 4] = [0.98, 0.76, 0.25, 1.0];
}

/// Cart geometry (m): body width and height, wheel radius; the pivot sits on top of the body.
pub const CART_W: f32 = 0.16;
pub const CART_H: f32 = 0.07;
pub const WHEEL_R: f32 = 0.018;
pub const PIVOT_Y: f32 = 2.0 * WHEEL_R + CART_H;
pub const WALL_THICK: f32 = 0.06;
pub const WALL_TOP: f32 = 0.75;

/// What one frame shows.
#[derive(Clone, Debug)]
pub struct SceneState {
    pub params: Params,
    /// Cart position x (m) and pole angle θ (rad, 0 upright, θ > 0 tilts toward −x).
    pub x: f64,
    pub theta: f64,
    /// Filtered force F and command u (N).
    pub f: f64,
    pub u: f64,
    pub contact: Contact,
    /// Tip positions, oldest first (m, world).
    pub trail: Vec<[f32; 2]>,
    pub dragging: bool,
}

/// Camera: world point at the canvas centre and pixels per metre.
#[derive(Clone, Copy, Debug)]
pub struct View {
    pub center: Vec2,
    pub px_per_m: f32,
    pub width_px: f32,
    pub height_px: f32,
}

impl View {
    /// Fits the vertical range [-0.2, 0.85] m; follows the cart horizontally once it leaves
    /// the middle of the picture.
    pub fn fit(width_px: u32, height_px: u32, cart_x: f64) -> View {
        let (w, h) = (width_px.max(1) as f32, height_px.max(1) as f32);
        let span_y = 1.05f32;
        let mut px_per_m = h / span_y;
        // Keep at least ±0.45 m visible on narrow canvases.
        px_per_m = px_per_m.min(w / 0.9);
        let half_w = w / (2.0 * px_per_m);
        let cx = cart_x as f32;
        let margin = (half_w - 0.25).max(0.05);
        let center_x = if cx.is_finite() && cx.abs() > margin {
            cx - margin * cx.signum()
        } else {
            0.0
        };
        let center_y = -0.2 + 0.5 * h / px_per_m;
        View {
            center: Vec2::new(center_x, center_y),
            px_per_m,
            width_px: w,
            height_px: h,
        }
    }

    /// World (m) → clip space.
    pub fn to_clip(&self, p: Vec2) -> [f32; 2] {
        let d = (p - self.center) * self.px_per_m;
        [2.0 * d.x / self.width_px, 2.0 * d.y / self.height_px]
    }

    /// World (m) → pixel (origin top-left), for tests and hit-testing.
    pub fn to_pixel(&self, p: Vec2) -> (f32, f32) {
        let d = (p - self.center) * self.px_per_m;
        (self.width_px * 0.5 + d.x, self.height_px * 0.5 - d.y)
    }

    /// Pixel → world x (for dragging).
    pub fn pixel_to_world_x(&self, px: f32) -> f32 {
        self.center.x + (px - self.width_px * 0.5) / self.px_per_m
    }

    fn m_per_px(&self) -> f32 {
        1.0 / self.px_per_m
    }
}

/// Triangle list builder in world coordinates.
pub struct Mesh<'v> {
    pub view: &'v View,
    pub out: Vec<Vertex>,
}

impl<'v> Mesh<'v> {
    pub fn new(view: &'v View) -> Self {
        Mesh {
            view,
            out: Vec::with_capacity(4096),
        }
    }

    fn tri(&mut self, a: Vec2, b: Vec2, c: Vec2, color: [f32; 4]) {
        for p in [a, b, c] {
            self.out.push(Vertex {
                pos: self.view.to_clip(p),
                color,
            });
        }
    }

    fn quad(&mut self, a: Vec2, b: Vec2, c: Vec2, d: Vec2, color: [f32; 4]) {
        self.tri(a, b, c, color);
        self.tri(a, c, d, color);
    }

    pub fn rect(&mut self, x0: f32, y0: f32, x1: f32, y1: f32, color: [f32; 4]) {
        self.quad(
            Vec2::new(x0, y0),
            Vec2::new(x1, y0),
            Vec2::new(x1, y1),
            Vec2::new(x0, y1),
            color,
        );
    }

    /// A segment of width `w` metres.
    pub fn line(&mut self, a: Vec2, b: Vec2, w: f32, color: [f32; 4]) {
        let d = b - a;
        let len = d.length();
        if !(len.is_finite() && len > 1e-9) {
            return;
        }
        let n = Vec2::new(-d.y, d.x) / len * (0.5 * w);
        self.quad(a + n, b + n, b - n, a - n, color);
    }

    pub fn disc(&mut self, c: Vec2, r: f32, color: [f32; 4]) {
        let n = 24;
        for i in 0..n {
            let a0 = i as f32 / n as f32 * std::f32::consts::TAU;
            let a1 = (i + 1) as f32 / n as f32 * std::f32::consts::TAU;
            self.tri(
                c,
                c + r * Vec2::new(a0.cos(), a0.sin()),
                c + r * Vec2::new(a1.cos(), a1.sin()),
                color,
            );
        }
    }

    /// A horizontal arrow from `from` of signed length `len` (m).
    pub fn arrow(&mut self, from: Vec2, len: f32, w: f32, color: [f32; 4]) {
        if !(len.is_finite() && len.abs() > 1e-4) {
            return;
        }
        let s = len.signum();
        let head = (2.6 * w).min(len.abs());
        let tip = from + Vec2::new(len, 0.0);
        let base = tip - Vec2::new(s * head, 0.0);
        self.line(from, base, w, color);
        self.tri(
            tip,
            base + Vec2::new(0.0, 1.4 * w),
            base - Vec2::new(0.0, 1.4 * w),
            color,
        );
    }
}

/// Arrow length (m) of a force: linear for small forces, logarithmic beyond, at most 0.45 m,
/// so that the wall-aware controller's 10⁴ N commands still fit on screen.
pub fn arrow_len(force: f64) -> f32 {
    if !force.is_finite() {
        return 0.0;
    }
    let a = force.abs();
    let l = if a <= 2.0 { 0.06 * a } else { 0.12 + 0.06 * (a / 2.0).ln() };
    (l.min(0.45) * force.signum()) as f32
}

/// World position of the pole tip.
pub fn tip(params: &Params, x: f64, theta: f64) -> Vec2 {
    let l = params.l as f32;
    Vec2::new(
        x as f32 - l * (theta as f32).sin(),
        PIVOT_Y + l * (theta as f32).cos(),
    )
}

/// Tessellates a frame.
pub fn build(s: &SceneState, view: &View) -> Vec<Vertex> {
    let mut m = Mesh::new(view);
    let px = view.m_per_px();
    let left = view.center.x - view.width_px * 0.5 * px;
    let right = view.center.x + view.width_px * 0.5 * px;
    let bottom = view.center.y - view.height_px * 0.5 * px;
    // Ground and ticks every 0.1 m.
    m.rect(left, bottom, right, 0.0, colors::GROUND);
    let first = (left / 0.1).floor() as i32;
    let last = (right / 0.1).ceil() as i32;
    for i in first..=last.min(first + 400) {
        let x = i as f32 * 0.1;
        let h = if i % 5 == 0 { 0.03 } else { 0.015 };
        m.rect(x - px, -h, x + px, 0.0, colors::TICK);
    }
    let (x, th) = if s.x.is_finite() && s.theta.is_finite() {
        (s.x, s.theta)
    } else {
        (0.0, 0.0)
    };
    let tip_w = tip(&s.params, x, th);
    // Walls: the inner face follows the tip while it compresses the wall.
    if s.params.walls_enabled() {
        let xl = s.params.x_left as f32;
        let xr = s.params.x_right as f32;
        let hot = |force: f64| {
            let k = (force / 1.0).clamp(0.0, 1.0) as f32;
            let mut c = colors::WALL;
            for i in 0..3 {
                c[i] += k * (colors::WALL_HOT[i] - colors::WALL[i]);
            }
            c
        };
        let face_l = if s.contact.left > 0.0 { tip_w.x.min(xl) } else { xl };
        let face_r = if s.contact.right > 0.0 { tip_w.x.max(xr) } else { xr };
        let face_l = face_l.max(xl - 0.9 * WALL_THICK);
        let face_r = face_r.min(xr + 0.9 * WALL_THICK);
        m.rect(xl - WALL_THICK, 0.0, face_l, WALL_TOP, hot(s.contact.left));
        m.rect(face_r, 0.0, xr + WALL_THICK, WALL_TOP, hot(s.contact.right));
    }
    // Trail of the tip, fading with age.
    let n = s.trail.len();
    for i in 1..n {
        let a = Vec2::from(s.trail[i - 1]);
        let b = Vec2::from(s.trail[i]);
        let age = i as f32 / n as f32;
        let mut c = colors::TRAIL;
        c[3] = 0.55 * age * age;
        m.line(a, b, 2.0 * px, c);
    }
    // Cart, wheels, pole, tip mass.
    let xf = x as f32;
    let body = if s.dragging { colors::CART_DRAG } else { colors::CART };
    m.rect(xf - 0.5 * CART_W, 2.0 * WHEEL_R, xf + 0.5 * CART_W, PIVOT_Y, body);
    m.disc(Vec2::new(xf - 0.05, WHEEL_R), WHEEL_R, colors::WHEEL);
    m.disc(Vec2::new(xf + 0.05, WHEEL_R), WHEEL_R, colors::WHEEL);
    let pivot = Vec2::new(xf, PIVOT_Y);
    m.line(pivot, tip_w, 0.014, colors::POLE);
    m.disc(pivot, 0.012, colors::WHEEL);
    m.disc(tip_w, 0.028, colors::TIP);
    // Arrows: the filtered force F on the body, the command u below it.
    let w = (3.0 * px).max(0.006);
    m.arrow(Vec2::new(xf, 2.0 * WHEEL_R + 0.65 * CART_H), arrow_len(s.f), w, colors::ARROW_F);
    m.arrow(Vec2::new(xf, -0.07), arrow_len(s.u), w, colors::ARROW_U);
    m.out
}
