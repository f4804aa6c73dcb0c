//! The lab's scene as flat-coloured triangles in clip space, drawn as the paper's Fig. 1: ground
//! with a metre ruler, the compliant walls at the height where the pole tip meets them (a pad on
//! a spring of stiffness k_w that compresses with the penetration, docs/method.md §2), cart, pole,
//! tip mass, the torsional spring k_t at the pivot, the force arrows F and u and a fading trail of
//! the tip. Pure geometry (no GPU): the GPU layer only uploads the vertices. [`summary`] says
//! where things were drawn, for the page's labels and the browser tests.

use crate::plant::{Contact, Params};
use glam::Vec2;

/// One vertex: clip-space position and RGBA colour (sRGB-encoded, 0–1).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Vertex {
    pub pos: [f32; 2],
    pub color: [f32; 4],
}

/// The dark theme's palette ([`Palette::DARK`]). Tests read pixels back and compare with these.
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
    pub const SPRING: [f32; 4] = [0.62, 0.68, 0.76, 1.0];
    pub const MOUNT: [f32; 4] = [0.27, 0.31, 0.38, 1.0];
    pub const TORSION: [f32; 4] = [0.78, 0.60, 0.98, 1.0];
}

/// The scene's colours in one theme (sRGB-encoded RGBA, 0–1): [`Palette::DARK`] ([`colors`]) or
/// [`Palette::LIGHT`], picked by the page's light or dark theme. Each part keeps at least 3:1
/// contrast (WCAG 2.1 §1.4.11, graphical objects) against what it is drawn on; see the tests.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Palette {
    /// The background (the render pass's clear colour).
    pub sky: [f32; 4],
    pub ground: [f32; 4],
    pub tick: [f32; 4],
    pub wall: [f32; 4],
    pub wall_hot: [f32; 4],
    pub cart: [f32; 4],
    pub cart_drag: [f32; 4],
    pub wheel: [f32; 4],
    pub pole: [f32; 4],
    pub tip: [f32; 4],
    pub arrow_f: [f32; 4],
    pub arrow_u: [f32; 4],
    pub trail: [f32; 4],
    pub spring: [f32; 4],
    pub mount: [f32; 4],
    pub torsion: [f32; 4],
}

impl Palette {
    pub const DARK: Palette = Palette {
        sky: colors::SKY,
        ground: colors::GROUND,
        tick: colors::TICK,
        wall: colors::WALL,
        wall_hot: colors::WALL_HOT,
        cart: colors::CART,
        cart_drag: colors::CART_DRAG,
        wheel: colors::WHEEL,
        pole: colors::POLE,
        tip: colors::TIP,
        arrow_f: colors::ARROW_F,
        arrow_u: colors::ARROW_U,
        trail: colors::TRAIL,
        spring: colors::SPRING,
        mount: colors::MOUNT,
        torsion: colors::TORSION,
    };
    /// Dark parts on a pale sky: the same hues as [`Palette::DARK`], darkened until they keep
    /// their contrast on white.
    pub const LIGHT: Palette = Palette {
        sky: [0.945, 0.957, 0.973, 1.0],
        ground: [0.78, 0.81, 0.86, 1.0],
        tick: [0.36, 0.40, 0.47, 1.0],
        wall: [0.40, 0.45, 0.53, 1.0],
        wall_hot: [0.84, 0.19, 0.16, 1.0],
        cart: [0.15, 0.42, 0.78, 1.0],
        cart_drag: [0.27, 0.52, 0.88, 1.0],
        wheel: [0.17, 0.19, 0.23, 1.0],
        pole: [0.20, 0.22, 0.27, 1.0],
        tip: [0.76, 0.45, 0.0, 1.0],
        arrow_f: [0.86, 0.36, 0.02, 1.0],
        arrow_u: [0.02, 0.46, 0.43, 1.0],
        trail: [0.80, 0.50, 0.02, 1.0],
        spring: [0.38, 0.43, 0.51, 1.0],
        mount: [0.58, 0.63, 0.70, 1.0],
        torsion: [0.49, 0.27, 0.83, 1.0],
    };

    /// The palette of a theme by its name, as the page's `theme` attribute spells it.
    pub fn named(theme: &str) -> Result<Palette, String> {
        match theme {
            "dark" => Ok(Palette::DARK),
            "light" => Ok(Palette::LIGHT),
            other => Err(format!("unknown theme {other:?}: use \"light\" or \"dark\"")),
        }
    }

    /// The colours as CSS hex strings by part ("sky": "#f1f4f8", …), for the page's legend
    /// swatches and the browser tests.
    pub fn css(&self) -> serde_json::Value {
        let hex = |c: [f32; 4]| {
            let b = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
            format!("#{:02x}{:02x}{:02x}", b(c[0]), b(c[1]), b(c[2]))
        };
        serde_json::json!({
            "sky": hex(self.sky), "ground": hex(self.ground), "tick": hex(self.tick), "wall": hex(self.wall),
            "wall_hot": hex(self.wall_hot), "cart": hex(self.cart), "cart_drag": hex(self.cart_drag),
            "wheel": hex(self.wheel), "pole": hex(self.pole), "tip": hex(self.tip), "arrow_f": hex(self.arrow_f),
            "arrow_u": hex(self.arrow_u), "trail": hex(self.trail), "spring": hex(self.spring),
            "mount": hex(self.mount), "torsion": hex(self.torsion),
        })
    }
}

/// Cart geometry (m): body width and height, wheel radius; the pivot sits on top of the body.
pub const CART_W: f32 = 0.16;
pub const CART_H: f32 = 0.07;
pub const WHEEL_R: f32 = 0.018;
pub const PIVOT_Y: f32 = 2.0 * WHEEL_R + CART_H;
/// Wall drawing (m): the pad the tip presses (thickness), the spring behind it (rest length),
/// the fixed mount, and the pad's vertical extent: the tip heights of contacts with |θ| < 60°.
pub const WALL_THICK: f32 = 0.025;
pub const WALL_SPRING: f32 = 0.07;
pub const WALL_MOUNT: f32 = 0.02;
pub const WALL_Y0: f32 = PIVOT_Y + 0.25;
pub const WALL_Y1: f32 = PIVOT_Y + 0.56;
/// The most compression drawn (m): the spring keeps a little length.
pub const WALL_MAX_COMPRESS: f32 = 0.8 * WALL_SPRING;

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
    /// The run left the finite range: the pole is drawn faded, never through the floor.
    pub diverged: bool,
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

/// Tessellates a frame in the colours of `pal`.
pub fn build(s: &SceneState, view: &View, pal: &Palette) -> Vec<Vertex> {
    let mut m = Mesh::new(view);
    let px = view.m_per_px();
    let left = view.center.x - view.width_px * 0.5 * px;
    let right = view.center.x + view.width_px * 0.5 * px;
    let bottom = view.center.y - view.height_px * 0.5 * px;
    // Ground and ticks every 0.1 m.
    m.rect(left, bottom, right, 0.0, pal.ground);
    let first = (left / 0.1).floor() as i32;
    let last = (right / 0.1).ceil() as i32;
    for i in first..=last.min(first + 400) {
        let x = i as f32 * 0.1;
        let h = if i % 5 == 0 { 0.03 } else { 0.015 };
        m.rect(x - px, -h, x + px, 0.0, pal.tick);
    }
    let (x, th) = if s.x.is_finite() && s.theta.is_finite() {
        (s.x, s.theta)
    } else {
        (0.0, 0.0)
    };
    let th = drawn_theta(&s.params, th);
    let tip_w = tip(&s.params, x, th);
    if s.params.walls_enabled() {
        for w in walls(s, tip_w) {
            draw_wall(&mut m, &w, top_of(view), pal);
        }
    }
    // Trail of the tip, fading with age.
    let n = s.trail.len();
    for i in 1..n {
        let a = Vec2::from(s.trail[i - 1]);
        let b = Vec2::from(s.trail[i]);
        let age = i as f32 / n as f32;
        let mut c = pal.trail;
        c[3] = 0.55 * age * age;
        m.line(a, b, 2.0 * px, c);
    }
    // Cart, wheels, pole, tip mass.
    let xf = x as f32;
    let body = if s.dragging { pal.cart_drag } else { pal.cart };
    m.rect(xf - 0.5 * CART_W, 2.0 * WHEEL_R, xf + 0.5 * CART_W, PIVOT_Y, body);
    m.disc(Vec2::new(xf - 0.05, WHEEL_R), WHEEL_R, pal.wheel);
    m.disc(Vec2::new(xf + 0.05, WHEEL_R), WHEEL_R, pal.wheel);
    let pivot = Vec2::new(xf, PIVOT_Y);
    if s.params.k_t > 0.0 {
        torsion_spring(&mut m, pivot, th as f32, px, pal);
    }
    let fade = |mut c: [f32; 4]| {
        if s.diverged {
            c[3] = 0.45;
        }
        c
    };
    m.line(pivot, tip_w, 0.014, fade(pal.pole));
    m.disc(pivot, 0.012, pal.wheel);
    m.disc(tip_w, 0.028, fade(pal.tip));
    // Arrows: the filtered force F on the body, the command u below it.
    let w = (3.0 * px).max(0.006);
    m.arrow(Vec2::new(xf, 2.0 * WHEEL_R + 0.65 * CART_H), arrow_len(s.f), w, pal.arrow_f);
    m.arrow(Vec2::new(xf, -0.09), arrow_len(s.u), w, pal.arrow_u);
    m.out
}

/// The angle drawn for θ: the pole may swing below the horizontal (the model has no floor), but
/// it is never drawn through the ground: past the angle where the tip touches it, it lies there.
pub fn drawn_theta(params: &Params, theta: f64) -> f64 {
    let l = params.l;
    let c_min = (-(PIVOT_Y as f64) / l).clamp(-1.0, 1.0);
    // Wrap to (−π, π] so that a pole that went round many times is drawn where it is.
    use std::f64::consts::{PI, TAU};
    let t = if theta.abs() <= PI { theta } else { (theta + PI).rem_euclid(TAU) - PI };
    if t.cos() >= c_min {
        t
    } else {
        c_min.acos() * t.signum()
    }
}

/// Top of the visible world (m).
fn top_of(view: &View) -> f32 {
    view.center.y + 0.5 * view.height_px / view.px_per_m
}

/// One drawn wall: which side, its rest face x_w, the pad's face now (moved by the penetration),
/// its vertical extent and the contact force F_C = k_w·max(penetration, 0) (paper eq. 27).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallDrawn {
    /// −1 for the left wall, +1 for the right one.
    pub side: f32,
    pub rest_x: f32,
    pub face_x: f32,
    pub y0: f32,
    pub y1: f32,
    pub force: f64,
}

impl WallDrawn {
    /// How far the pad is pushed in (m, ≥ 0).
    pub fn compression(&self) -> f32 {
        (self.face_x - self.rest_x) * self.side
    }
}

/// The two walls as drawn for this frame.
pub fn walls(s: &SceneState, tip_w: Vec2) -> [WallDrawn; 2] {
    let xl = s.params.x_left as f32;
    let xr = s.params.x_right as f32;
    let face_l = if s.contact.left > 0.0 { tip_w.x.clamp(xl - WALL_MAX_COMPRESS, xl) } else { xl };
    let face_r = if s.contact.right > 0.0 { tip_w.x.clamp(xr, xr + WALL_MAX_COMPRESS) } else { xr };
    [
        WallDrawn { side: -1.0, rest_x: xl, face_x: face_l, y0: WALL_Y0, y1: WALL_Y1, force: s.contact.left },
        WallDrawn { side: 1.0, rest_x: xr, face_x: face_r, y0: WALL_Y0, y1: WALL_Y1, force: s.contact.right },
    ]
}

/// A wall: the mount hanging from above, the spring (a zigzag that shortens as the pad is pushed
/// in) and the pad, reddening with the contact force.
fn draw_wall(m: &mut Mesh, w: &WallDrawn, top: f32, pal: &Palette) {
    let s = w.side;
    let back = w.rest_x + s * (WALL_THICK + WALL_SPRING);
    let hot = {
        let k = w.force.clamp(0.0, 1.0) as f32;
        let mut c = pal.wall;
        for i in 0..3 {
            c[i] += k * (pal.wall_hot[i] - pal.wall[i]);
        }
        c
    };
    let mid = 0.5 * (w.y0 + w.y1);
    // Mount: a plate behind the spring and a rod up out of the picture.
    let (mx0, mx1) = (back, back + s * WALL_MOUNT);
    m.rect(mx0.min(mx1), w.y0 - 0.02, mx0.max(mx1), w.y1 + 0.02, pal.mount);
    m.rect(back + s * 0.4 * WALL_MOUNT - 0.004, w.y1, back + s * 0.4 * WALL_MOUNT + 0.004, top + 0.1, pal.mount);
    // Spring from the mount to the pad's back.
    let pad_back = w.face_x + s * WALL_THICK;
    let n = 4;
    let amp = 0.016;
    let mut prev = Vec2::new(back, mid);
    for i in 1..=2 * n {
        let f = i as f32 / (2 * n) as f32;
        let x = back + (pad_back - back) * f;
        let y = if i == 2 * n { mid } else if i % 2 == 1 { mid + amp } else { mid - amp };
        let p = Vec2::new(x, y);
        m.line(prev, p, 0.004, pal.spring);
        prev = p;
    }
    let (px0, px1) = (w.face_x, pad_back);
    m.rect(px0.min(px1), w.y0, px0.max(px1), w.y1, hot);
}

/// The torsional spring k_t at the pivot: a coil whose outer end turns with the pole.
fn torsion_spring(m: &mut Mesh, pivot: Vec2, theta: f32, px: f32, pal: &Palette) {
    let turns = 1.75;
    let n = 48;
    let (r0, r1) = (0.016, 0.045);
    let start = std::f32::consts::FRAC_PI_2 + theta; // the pole's direction
    let mut prev = None;
    for i in 0..=n {
        let f = i as f32 / n as f32;
        let a = start - f * turns * std::f32::consts::TAU;
        let r = r0 + (r1 - r0) * f;
        let p = pivot + r * Vec2::new(a.cos(), a.sin());
        if let Some(q) = prev {
            m.line(q, p, (2.5 * px).max(0.004), pal.torsion);
        }
        prev = Some(p);
    }
}

/// Where the ruler's numbered ticks are: (metres, pixel x), every 0.1 m, 0.2 m, 0.5 m, … so
/// that labels stay apart: at least 36 px, more where the numbers are long (a cart far away).
pub fn ruler_labels(view: &View) -> Vec<(f32, f32)> {
    let left = view.pixel_to_world_x(0.0);
    let right = view.pixel_to_world_x(view.width_px);
    // Characters of the longest label ("−4872.5 m": sign and unit included), about 7 px each
    // at the page's 10 px font.
    let chars = format!("{:.1}", left.abs().max(right.abs())).len() as f32 + 3.0;
    let min_px = (7.0 * chars + 8.0).max(36.0);
    let step = [0.1f32, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0]
        .into_iter()
        .find(|s| s * view.px_per_m >= min_px)
        .unwrap_or(100.0);
    let first = (left / step).ceil() as i64;
    let last = (right / step).floor() as i64;
    (first..=last.min(first + 200))
        .map(|i| {
            let x = i as f32 * step;
            (x, view.to_pixel(Vec2::new(x, 0.0)).0)
        })
        .collect()
}

/// Where this frame's parts are (world metres and pixels): for the page's labels (ruler numbers,
/// contact force) and the browser tests (the walls at tip height).
pub fn summary(s: &SceneState, view: &View) -> serde_json::Value {
    let (x, th) = if s.x.is_finite() && s.theta.is_finite() { (s.x, s.theta) } else { (0.0, 0.0) };
    let th = drawn_theta(&s.params, th);
    let tip_w = tip(&s.params, x, th);
    let walls: Vec<serde_json::Value> = if s.params.walls_enabled() {
        walls(s, tip_w)
            .iter()
            .map(|w| {
                let (fx, fy) = view.to_pixel(Vec2::new(w.face_x, 0.5 * (w.y0 + w.y1)));
                serde_json::json!({
                    "side": if w.side < 0.0 { "left" } else { "right" },
                    "rest_x": w.rest_x, "face_x": w.face_x, "y0": w.y0, "y1": w.y1,
                    "compression": w.compression(), "force": w.force, "face_px": [fx, fy],
                })
            })
            .collect()
    } else {
        vec![]
    };
    let (tx, ty) = view.to_pixel(tip_w);
    let (_, gy) = view.to_pixel(Vec2::ZERO);
    serde_json::json!({
        "tip": [tip_w.x, tip_w.y], "tip_px": [tx, ty], "pivot_y": PIVOT_Y, "ground_px": gy,
        "upright_tip_y": PIVOT_Y + s.params.l as f32,
        "walls": walls, "torsion_spring": s.params.k_t > 0.0, "diverged": s.diverged,
        "trail_points": s.trail.len(),
        "ruler": ruler_labels(view), "px_per_m": view.px_per_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{contact, Scenario};
    use wasm_bindgen_test::wasm_bindgen_test;

    fn state(scenario: Scenario, x: f64, theta: f64) -> SceneState {
        let params = Params::scenario(scenario, 2.0);
        SceneState {
            params,
            x,
            theta,
            f: 0.0,
            u: 0.0,
            contact: contact(&params, &[x, theta, 0.0, 0.0, 0.0]),
            trail: vec![],
            dragging: false,
            diverged: false,
        }
    }

    #[wasm_bindgen_test]
    fn walls_stand_at_tip_height_and_compress_with_the_penetration() {
        // Tip 3 cm past the left wall (x_left = −0.2 m): θ with x − l·sin θ = −0.23.
        let th = (0.23f64 / 0.5).asin();
        let s = state(Scenario::Walls, 0.0, th);
        let tip_w = tip(&s.params, s.x, s.theta);
        let [l, r] = walls(&s, tip_w);
        assert!(l.y0 <= tip_w.y && tip_w.y <= l.y1, "tip y {} outside the pad {}..{}", tip_w.y, l.y0, l.y1);
        assert!(l.y0 > PIVOT_Y, "the pad reaches down to the cart");
        assert!((l.compression() - 0.03).abs() < 1e-4, "compression {}", l.compression());
        assert!((l.force - 0.3).abs() < 1e-6, "F_C = k_w·0.03 = 0.3 N, got {}", l.force);
        assert_eq!(r.compression(), 0.0);
        let v = summary(&s, &View::fit(800, 450, s.x));
        assert_eq!(v["walls"].as_array().unwrap().len(), 2);
        assert!(!v["torsion_spring"].as_bool().unwrap());
        assert!(summary(&state(Scenario::WallsSpring, 0.0, 0.0), &View::fit(800, 450, 0.0))["torsion_spring"].as_bool().unwrap());
    }

    #[wasm_bindgen_test]
    fn a_fallen_pole_is_never_drawn_through_the_floor() {
        let p = Params::scenario(Scenario::Canonical, 2.0);
        for th in [0.0, 1.0, 1.7, 2.5, 3.1, -2.9, 40.0, -1e3] {
            let d = drawn_theta(&p, th);
            let y = tip(&p, 0.0, d).y;
            assert!(y >= -1e-5, "θ = {th}: tip drawn at y = {y}");
        }
        assert_eq!(drawn_theta(&p, 0.3), 0.3);
    }

    /// WCAG 2.1 contrast ratio of two sRGB colours.
    fn contrast(a: [f32; 4], b: [f32; 4]) -> f32 {
        let lum = |c: [f32; 4]| {
            let lin = |v: f32| if v <= 0.04045 { v / 12.92 } else { ((v + 0.055) / 1.055).powf(2.4) };
            0.2126 * lin(c[0]) + 0.7152 * lin(c[1]) + 0.0722 * lin(c[2])
        };
        let (la, lb) = (lum(a), lum(b));
        (la.max(lb) + 0.05) / (la.min(lb) + 0.05)
    }

    #[wasm_bindgen_test]
    fn both_palettes_keep_their_parts_visible() {
        for (name, p) in [("dark", Palette::DARK), ("light", Palette::LIGHT)] {
            assert_eq!(Palette::named(name), Ok(p));
            // On the sky: the pole, tip, cart, wall pads (at rest and pressed), F arrow, springs.
            for (part, c) in [("pole", p.pole), ("tip", p.tip), ("cart", p.cart), ("wall", p.wall), ("wall_hot", p.wall_hot),
                ("arrow_f", p.arrow_f), ("spring", p.spring), ("torsion", p.torsion), ("tick", p.tick)] {
                assert!(contrast(c, p.sky) >= 3.0, "{name}: {part} on the sky: {:.2}", contrast(c, p.sky));
            }
            // On the ground: the u arrow below the track.
            assert!(contrast(p.arrow_u, p.ground) >= 3.0, "{name}: u on the ground: {:.2}", contrast(p.arrow_u, p.ground));
            assert!(contrast(p.tick, p.ground) >= 1.9, "{name}: ticks on the ground");
            assert!(contrast(p.ground, p.sky) >= 1.3, "{name}: ground against the sky");
        }
        let lum = |c: [f32; 4]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
        assert!(lum(Palette::LIGHT.sky) > 0.9 && lum(Palette::DARK.sky) < 0.15);
        assert_eq!(Palette::LIGHT.css()["sky"], "#f1f4f8");
        assert_eq!(Palette::DARK.css()["arrow_f"], "#fa8c33");
        assert!(Palette::named("sepia").unwrap_err().contains("\"light\" or \"dark\""));
    }

    #[wasm_bindgen_test]
    fn ruler_labels_are_spaced_and_in_view() {
        let v = View::fit(390, 220, 0.0);
        let r = ruler_labels(&v);
        assert!(r.len() >= 3, "{r:?}");
        for w in r.windows(2) {
            assert!(w[1].1 - w[0].1 >= 36.0, "{r:?}");
        }
        // Far away, the longer numbers are spaced further apart.
        let far = ruler_labels(&View::fit(800, 450, -4872.0));
        assert!(far.windows(2).all(|w| w[1].1 - w[0].1 >= 7.0 * 9.0), "{far:?}");
        assert!(r.iter().all(|&(_, px)| (0.0..=390.0).contains(&px)));
    }
}
