//! The canvas renderer: WebGPU where an adapter exists, else WebGL2 (src/render draws the
//! scene); it presents a frame only when the picture changes.

use super::lab::Lab;
use crate::render::scene::{self, Palette, SceneState, View};
use crate::render::{backend_name, instance_descriptor, Gpu};
use wasm_bindgen::prelude::*;

/// The canvas renderer. Keep it alive: dropping the surface blanks the canvas.
#[wasm_bindgen]
pub struct Renderer {
    gpu: Gpu,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    view: View,
    /// Set by the device-lost callback (WebGPU's `GPUDevice.lost`): why the device went away.
    lost: std::sync::Arc<std::sync::Mutex<Option<String>>>,
    /// The picture on the canvas now: its size and vertices (None: none, or to be redrawn).
    /// A frame that would draw the same picture is skipped: the canvas keeps showing it, and a
    /// paused or settled lab then costs no drawing (on a machine without a GPU the browser
    /// composites in software, and each presented frame took most of a core).
    shown: Option<(u32, u32, Vec<scene::Vertex>)>,
    /// Whether the tip's fading trail is drawn (off where the page asks for reduced motion).
    trail: bool,
    /// The colours of the page's theme ([`Renderer::set_theme`]): dark until told otherwise.
    palette: Palette,
}

/// Creates a renderer on a canvas: WebGPU where an adapter exists, else WebGL2 (or WebGL2 only
/// with `force_webgl`). Fails with a readable message when neither works.
#[wasm_bindgen]
pub async fn create_renderer(
    canvas: web_sys::HtmlCanvasElement,
    force_webgl: bool,
) -> Result<Renderer, JsError> {
    let (w, h) = (canvas.width().max(1), canvas.height().max(1));
    let instance = wgpu::util::new_instance_with_webgpu_detection(instance_descriptor(force_webgl)).await;
    let surface = instance
        .create_surface(wgpu::SurfaceTarget::Canvas(canvas))
        .map_err(|e| JsError::new(&format!("this browser can draw with neither WebGPU nor WebGL2 ({e})")))?;
    let mut chosen = None;
    let gpu = Gpu::new(&instance, Some(&surface), |adapter| {
        let caps = surface.get_capabilities(adapter);
        let f = caps
            .formats
            .iter()
            .copied()
            .find(|f| !f.is_srgb())
            .or_else(|| caps.formats.first().copied())
            .unwrap_or(wgpu::TextureFormat::Rgba8Unorm);
        chosen = Some(caps);
        f
    })
    .await
    .map_err(|e| JsError::new(&format!("this browser can draw with neither WebGPU nor WebGL2 ({e})")))?;
    let caps = chosen.unwrap();
    let config = wgpu::SurfaceConfiguration {
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
        format: gpu.format,
        width: w,
        height: h,
        present_mode: wgpu::PresentMode::Fifo,
        desired_maximum_frame_latency: 2,
        alpha_mode: caps.alpha_modes.first().copied().unwrap_or(wgpu::CompositeAlphaMode::Auto),
        view_formats: vec![],
        color_space: wgpu::SurfaceColorSpace::Auto,
    };
    surface.configure(&gpu.device, &config);
    // The page polls this each frame and re-creates the renderer (or falls back to WebGL2).
    let lost = std::sync::Arc::new(std::sync::Mutex::new(None));
    let flag = lost.clone();
    gpu.device.set_device_lost_callback(move |reason, message| {
        let why = match reason {
            wgpu::DeviceLostReason::Destroyed => "destroyed",
            _ => "lost",
        };
        let text = if message.is_empty() { why.to_string() } else { format!("{why}: {message}") };
        if let Ok(mut l) = flag.lock() {
            *l = Some(text);
        }
    });
    Ok(Renderer {
        view: View::fit(w, h, 0.0),
        gpu,
        surface,
        config,
        lost,
        shown: None,
        trail: true,
        palette: Palette::DARK,
    })
}

#[wasm_bindgen]
impl Renderer {
    /// "WebGPU" or "WebGL2".
    pub fn backend(&self) -> String {
        backend_name(self.gpu.backend).into()
    }

    /// Why the graphics device was lost ("destroyed: …", "lost: …"), or undefined while it works.
    /// A lost renderer draws nothing; the page replaces it.
    pub fn lost(&self) -> Option<String> {
        self.lost.lock().ok().and_then(|l| l.clone())
    }

    /// Draws the lab at the given drawing-buffer size (CSS size × devicePixelRatio). Returns
    /// whether a frame was presented: false where the picture would be the one shown already
    /// (see [`Renderer::invalidate`] for when the canvas lost it) or the device is lost.
    pub fn draw(&mut self, lab: &Lab, width: u32, height: u32) -> bool {
        if self.lost().is_some() {
            return false;
        }
        let max = self.gpu.device.limits().max_texture_dimension_2d;
        let (w, h) = (width.clamp(1, max), height.clamp(1, max));
        let state = self.state_of(lab);
        self.view = View::fit(w, h, state.x);
        let verts = scene::build(&state, &self.view, &self.palette);
        if matches!(&self.shown, Some((sw, sh, v)) if *sw == w && *sh == h && *v == verts) {
            return false;
        }
        self.shown = None;
        if w != self.config.width || h != self.config.height {
            self.config.width = w;
            self.config.height = h;
            self.surface.configure(&self.gpu.device, &self.config);
        }
        let frame = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(f) | wgpu::CurrentSurfaceTexture::Suboptimal(f) => f,
            _ => {
                self.surface.configure(&self.gpu.device, &self.config);
                return false;
            }
        };
        let target = frame.texture.create_view(&Default::default());
        self.gpu.draw(&target, w, h, &verts, self.palette.sky);
        self.gpu.queue.present(frame);
        self.shown = Some((w, h, verts));
        true
    }

    /// Forgets the picture on the canvas, so that the next [`Renderer::draw`] presents a frame
    /// even if the lab is unchanged: after anything that clears the canvas (setting its width
    /// or height, even to the same value).
    pub fn invalidate(&mut self) {
        self.shown = None;
    }

    /// Where the last drawn frame put its parts, as JSON ([`scene::summary`]): the walls' faces
    /// and heights, the tip, the ruler's numbered ticks (pixels of the drawing buffer).
    pub fn scene_summary(&self, lab: &Lab) -> String {
        scene::summary(&self.state_of(lab), &self.view).to_string()
    }

    /// Draws the tip's fading trail or not (the page turns it off under
    /// `prefers-reduced-motion: reduce`).
    pub fn set_trail(&mut self, on: bool) {
        self.trail = on;
    }

    /// Draws in the colours of a theme, "light" or "dark" (the page's theme: its `theme`
    /// attribute or the reader's `prefers-color-scheme`); the next [`Renderer::draw`] presents
    /// the picture in them, on the same device. Any other name is refused with a message.
    pub fn set_theme(&mut self, theme: &str) -> Result<(), JsError> {
        let palette = Palette::named(theme).map_err(|e| JsError::new(&e))?;
        if palette != self.palette {
            self.palette = palette;
            self.shown = None; // the clear colour is not in the vertices
        }
        Ok(())
    }

    /// The theme the scene is drawn in: "light" or "dark".
    pub fn theme(&self) -> String {
        if self.palette == Palette::LIGHT { "light" } else { "dark" }.into()
    }

    /// MSAA samples per pixel of the picture (4, or 1 where the format does not allow it or
    /// [`Renderer::set_antialiasing`] turned it off).
    pub fn samples(&self) -> u32 {
        self.gpu.samples
    }

    /// Antialiasing (4× MSAA where the format allows it) on or off from the next frame, on the
    /// same device. The page turns it off where the device draws in software and its frames
    /// come late (web/js/view.js). Returns the samples a pixel now.
    pub fn set_antialiasing(&mut self, on: bool) -> u32 {
        let before = self.gpu.samples;
        let now = self.gpu.set_samples(if on { 4 } else { 1 });
        if now != before {
            self.shown = None;
        }
        now
    }

    /// Pixel x (drawing-buffer pixels) → world x (m), for dragging.
    pub fn pixel_to_world_x(&self, px: f64) -> f64 {
        self.view.pixel_to_world_x(px as f32) as f64
    }

    /// World x (m) → pixel x, and the cart's pixel rectangle [x0, y0, x1, y1] for hit tests.
    pub fn cart_rect(&self, lab: &Lab) -> Vec<f64> {
        let x = lab.cart_x() as f32;
        let (x0, y0) = self
            .view
            .to_pixel(glam::Vec2::new(x - 0.5 * scene::CART_W - 0.03, scene::PIVOT_Y + 0.03));
        let (x1, y1) = self.view.to_pixel(glam::Vec2::new(x + 0.5 * scene::CART_W + 0.03, -0.02));
        vec![x0 as f64, y0 as f64, x1 as f64, y1 as f64]
    }
}

impl Renderer {
    fn state_of(&self, lab: &Lab) -> SceneState {
        let mut s = lab.scene_state();
        if !self.trail {
            s.trail.clear();
        }
        s
    }
}

/// The scene's colours in a theme ("light" or "dark") as CSS hex strings by part (JSON, see
/// [`Palette::css`]): the page's legend swatches match the picture with them.
#[wasm_bindgen]
pub fn scene_palette(theme: &str) -> Result<String, JsError> {
    Ok(Palette::named(theme).map_err(|e| JsError::new(&e))?.css().to_string())
}

/// Test builds only (feature `test-hooks`): the page's test hooks (web/js/test-hooks.js).
#[cfg(feature = "test-hooks")]
#[wasm_bindgen]
impl Renderer {
    /// Destroys the graphics device, as a driver reset or GPU process crash would lose it (the
    /// device-lost callback then fires, as it does for a real loss).
    pub fn debug_destroy_device(&self) {
        self.gpu.device.destroy();
    }
}

/// Test support: draws a scene offscreen (Rgba8Unorm) in the colours of `pal` and returns the
/// pixels and the view.
#[doc(hidden)]
pub async fn render_offscreen_for_test(
    state: &SceneState,
    pal: &Palette,
    width: u32,
    height: u32,
    force_webgl: bool,
) -> Result<(Vec<u8>, View, String), String> {
    let instance = wgpu::util::new_instance_with_webgpu_detection(instance_descriptor(force_webgl)).await;
    let document = web_sys::window().and_then(|w| w.document()).ok_or("no document")?;
    let canvas: web_sys::HtmlCanvasElement = document
        .create_element("canvas")
        .map_err(|_| "no canvas")?
        .dyn_into()
        .map_err(|_| "not a canvas")?;
    canvas.set_width(width);
    canvas.set_height(height);
    let surface = instance
        .create_surface(wgpu::SurfaceTarget::Canvas(canvas))
        .map_err(|e| e.to_string())?;
    let mut gpu = Gpu::new(&instance, Some(&surface), |_| wgpu::TextureFormat::Rgba8Unorm).await?;
    let backend = backend_name(gpu.backend).to_string();
    let px = crate::render::draw_offscreen(&mut gpu, state, pal, width, height, || async {
        let p = js_sys::Promise::new(&mut |res, _| {
            let _ = web_sys::window()
                .unwrap()
                .set_timeout_with_callback_and_timeout_and_arguments_0(&res, 5);
        });
        let _ = wasm_bindgen_futures::JsFuture::from(p).await;
    })
    .await?;
    drop(surface);
    Ok((px, View::fit(width, height, state.x), backend))
}
