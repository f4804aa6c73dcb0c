//! The renderer: wgpu on WebGPU where the browser has it, WebGL2 otherwise. The scene is
//! tessellated on the CPU ([`scene`]) and drawn by one WGSL pipeline (`shaders/scene.wgsl`).

pub mod scene;

use scene::{Palette, SceneState, Vertex, View};
use wgpu::util::DeviceExt;

pub const SHADER: &str = include_str!("../../shaders/scene.wgsl");

/// sRGB-encoded colour → linear (for sRGB render targets, so colours look the same everywhere).
fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Device, queue and the pipeline for one target format.
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub pipeline: wgpu::RenderPipeline,
    pub format: wgpu::TextureFormat,
    pub backend: wgpu::Backend,
    /// MSAA samples per pixel (4 where the format allows it, else 1): an antialiased pole and
    /// arrows on both backends. [`Gpu::set_samples`] lowers it where the device draws in
    /// software and the frames suffer (web/js/view.js).
    pub samples: u32,
    /// The most samples the format allows (4 or 1).
    pub max_samples: u32,
    vbuf: Option<(wgpu::Buffer, u64)>,
    /// The multisampled colour target, resolved into the frame: (view, width, height).
    msaa: Option<(wgpu::TextureView, u32, u32)>,
}

/// The backends the lab tries: WebGPU first (if an adapter exists), then WebGL2.
pub fn instance_descriptor(force_webgl: bool) -> wgpu::InstanceDescriptor {
    let mut d = wgpu::InstanceDescriptor::new_without_display_handle();
    d.backends = if force_webgl {
        wgpu::Backends::GL
    } else {
        wgpu::Backends::BROWSER_WEBGPU | wgpu::Backends::GL
    };
    d
}

/// Human name of a backend, as the page shows it.
pub fn backend_name(b: wgpu::Backend) -> &'static str {
    match b {
        wgpu::Backend::BrowserWebGpu => "WebGPU",
        wgpu::Backend::Gl => "WebGL2",
        _ => "other",
    }
}

impl Gpu {
    pub async fn new(
        instance: &wgpu::Instance,
        surface: Option<&wgpu::Surface<'static>>,
        format_for: impl FnOnce(&wgpu::Adapter) -> wgpu::TextureFormat,
    ) -> Result<Gpu, String> {
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::default(),
                force_fallback_adapter: false,
                compatible_surface: surface,
                apply_limit_buckets: false,
            })
            .await
            .map_err(|e| format!("no graphics adapter: {e}"))?;
        let backend = adapter.get_info().backend;
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("cck-lab"),
                required_features: wgpu::Features::empty(),
                required_limits: wgpu::Limits::downlevel_webgl2_defaults()
                    .using_resolution(adapter.limits()),
                ..Default::default()
            })
            .await
            .map_err(|e| format!("no graphics device: {e}"))?;
        let format = format_for(&adapter);
        let samples = if adapter
            .get_texture_format_features(format)
            .flags
            .sample_count_supported(4)
        {
            4
        } else {
            1
        };
        let pipeline = scene_pipeline(&device, format, samples);
        Ok(Gpu {
            device,
            queue,
            pipeline,
            format,
            backend,
            samples,
            max_samples: samples,
            vbuf: None,
            msaa: None,
        })
    }

    /// Draws with `samples` MSAA samples a pixel from the next frame on (1, or up to
    /// [`Gpu::max_samples`]; more is lowered to it): a new pipeline, the multisampled target made
    /// again at the next draw. Returns the samples now used.
    pub fn set_samples(&mut self, samples: u32) -> u32 {
        let samples = if samples > 1 { self.max_samples } else { 1 };
        if samples != self.samples {
            self.pipeline = scene_pipeline(&self.device, self.format, samples);
            self.samples = samples;
            self.msaa = None;
        }
        self.samples
    }

    /// Records the scene into `target` (`width` × `height`, cleared to `sky`, the palette's
    /// background), through the multisampled target where [`Gpu::samples`] > 1.
    pub fn draw(&mut self, target: &wgpu::TextureView, width: u32, height: u32, verts: &[Vertex], sky: [f32; 4]) {
        if self.samples > 1 && !matches!(&self.msaa, Some((_, w, h)) if *w == width && *h == height) {
            let tex = self.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("msaa"),
                size: wgpu::Extent3d {
                    width,
                    height,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: self.samples,
                dimension: wgpu::TextureDimension::D2,
                format: self.format,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                view_formats: &[],
            });
            self.msaa = Some((tex.create_view(&Default::default()), width, height));
        }
        let srgb = self.format.is_srgb();
        let conv = |c: [f32; 4]| {
            if srgb {
                [srgb_to_linear(c[0]), srgb_to_linear(c[1]), srgb_to_linear(c[2]), c[3]]
            } else {
                c
            }
        };
        let mut bytes: Vec<u8> = Vec::with_capacity(verts.len() * 24);
        for v in verts {
            let c = conv(v.color);
            for f in [v.pos[0], v.pos[1], c[0], c[1], c[2], c[3]] {
                bytes.extend_from_slice(&f.to_le_bytes());
            }
        }
        let need = (bytes.len() as u64).max(24);
        let reuse = matches!(&self.vbuf, Some((_, cap)) if *cap >= need);
        if !reuse {
            let cap = need.next_power_of_two();
            let buf = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("scene vertices"),
                size: cap,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            self.vbuf = Some((buf, cap));
        }
        let (buf, _) = self.vbuf.as_ref().unwrap();
        if !bytes.is_empty() {
            self.queue.write_buffer(buf, 0, &bytes);
        }
        let sky = conv(sky);
        let msaa = if self.samples > 1 { self.msaa.as_ref().map(|(v, _, _)| v) } else { None };
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        {
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: msaa.unwrap_or(target),
                    depth_slice: None,
                    resolve_target: msaa.map(|_| target),
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: sky[0] as f64,
                            g: sky[1] as f64,
                            b: sky[2] as f64,
                            a: 1.0,
                        }),
                        // The multisampled samples are not needed once resolved.
                        store: if msaa.is_some() { wgpu::StoreOp::Discard } else { wgpu::StoreOp::Store },
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_vertex_buffer(0, buf.slice(..));
            pass.draw(0..verts.len() as u32, 0..1);
        }
        self.queue.submit([enc.finish()]);
    }
}

/// The scene's one pipeline for a target `format` with `samples` MSAA samples a pixel.
fn scene_pipeline(device: &wgpu::Device, format: wgpu::TextureFormat, samples: u32) -> wgpu::RenderPipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("scene.wgsl"),
        source: wgpu::ShaderSource::Wgsl(SHADER.into()),
    });
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("scene"),
        bind_group_layouts: &[],
        immediate_size: 0,
    });
    let attrs = wgpu::vertex_attr_array![0 => Float32x2, 1 => Float32x4];
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("scene"),
        layout: Some(&layout),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Vertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &attrs,
            })],
        },
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: None,
        multisample: wgpu::MultisampleState {
            count: samples,
            ..Default::default()
        },
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs_main"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format,
                blend: Some(wgpu::BlendState::ALPHA_BLENDING),
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// Draws a scene in the colours of `pal` into an offscreen RGBA8 texture and reads the pixels
/// back (row-major, top row first, 4 bytes a pixel). Used by the browser tests; `yield_now` lets the event loop run
/// between polls (a blocking wait hangs on WebGL).
pub async fn draw_offscreen<F, Fut>(
    gpu: &mut Gpu,
    state: &SceneState,
    pal: &Palette,
    width: u32,
    height: u32,
    mut yield_now: F,
) -> Result<Vec<u8>, String>
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = ()>,
{
    let tex = gpu.device.create_texture(&wgpu::TextureDescriptor {
        label: Some("offscreen"),
        size: wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: gpu.format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let view = tex.create_view(&Default::default());
    let verts = scene::build(state, &View::fit(width, height, state.x), pal);
    gpu.draw(&view, width, height, &verts, pal.sky);
    let row = (width * 4).div_ceil(256) * 256;
    let buf = gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("readback"),
        contents: &vec![0u8; (row * height) as usize],
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
    });
    let mut enc = gpu
        .device
        .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") });
    enc.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture: &tex,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &buf,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: Some(height),
            },
        },
        wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
    );
    gpu.queue.submit([enc.finish()]);
    let done = std::rc::Rc::new(std::cell::Cell::new(None::<bool>));
    let d2 = done.clone();
    buf.slice(..)
        .map_async(wgpu::MapMode::Read, move |r| d2.set(Some(r.is_ok())));
    for _ in 0..2000 {
        let _ = gpu.device.poll(wgpu::PollType::Poll);
        if done.get().is_some() {
            break;
        }
        yield_now().await;
    }
    match done.get() {
        Some(true) => {}
        Some(false) => return Err("mapping the read-back buffer failed".into()),
        None => return Err("the read-back buffer never mapped".into()),
    }
    let data = buf
        .slice(..)
        .get_mapped_range()
        .map_err(|e| format!("read-back: {e:?}"))?;
    let mut out = Vec::with_capacity((width * height * 4) as usize);
    for y in 0..height as usize {
        let start = y * row as usize;
        out.extend_from_slice(&data[start..start + width as usize * 4]);
    }
    Ok(out)
}
