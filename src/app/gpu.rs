//! Colour mapping on the GPU (wgpu). Each float map goes up once, as an `R32Float` texture, and
//! a fragment shader colours it with the same look-up tables the CPU exports use (turbo for
//! values, viridis for confidence, the KITTI error bins), so a range change, a zoom or a pan
//! costs no CPU work and no upload. Where the app runs without a wgpu render state the views
//! fall back to CPU-coloured textures (the views' `ViewImage::Texture`).
//!
//! egui's own image path cannot do this: it only takes RGBA8 textures, so every range change
//! would colour ~1.4 M pixels per view on the CPU and upload them again.

use std::collections::HashMap;
use std::num::NonZeroU64;
use std::sync::{Arc, Weak};

use eframe::egui::{self, Rect};
use eframe::egui_wgpu::{self, wgpu, CallbackResources, CallbackTrait, ScreenDescriptor};
use image::RgbImage;

use crate::export::colormap;
use crate::Map;

/// How a view's texels become colours (the shader's `mode`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Turbo over [lo, hi]; NaN black.
    Values = 0,
    /// Viridis over [0, 1].
    Confidence = 1,
    /// The left image at 40 % with the sparse points in turbo.
    Sparse = 2,
    /// KITTI error colours of |a − b| against b (the GT).
    Error = 3,
}

/// What one view shows, by reference to the maps (nothing is copied per frame).
#[derive(Clone)]
pub struct Source {
    pub mode: Mode,
    pub a: Arc<Map>,
    pub b: Option<Arc<Map>>,
    pub left: Option<Arc<RgbImage>>,
    pub lo: f32,
    pub hi: f32,
}

impl Source {
    pub fn values(m: Arc<Map>, lo: f32, hi: f32) -> Source {
        Source {
            mode: Mode::Values,
            a: m,
            b: None,
            left: None,
            lo,
            hi,
        }
    }
    pub fn confidence(m: Arc<Map>) -> Source {
        Source {
            mode: Mode::Confidence,
            a: m,
            b: None,
            left: None,
            lo: 0.0,
            hi: 1.0,
        }
    }
    pub fn sparse(left: Arc<RgbImage>, sparse: Arc<Map>, lo: f32, hi: f32) -> Source {
        Source {
            mode: Mode::Sparse,
            a: sparse,
            b: None,
            left: Some(left),
            lo,
            hi,
        }
    }
    pub fn error(pred: Arc<Map>, gt: Arc<Map>) -> Source {
        Source {
            mode: Mode::Error,
            a: pred,
            b: Some(gt),
            left: None,
            lo: 0.0,
            hi: 1.0,
        }
    }
}

const SHADER: &str = r#"
struct U {
    img_min: vec2<f32>,
    scale: f32,
    ppp: f32,
    size: vec2<f32>,
    lo: f32,
    hi: f32,
    mode: u32,
    srgb_target: u32,
    pad0: u32,
    pad1: u32,
    // The visible part of the image, in normalised device coordinates of the view.
    quad: vec4<f32>,
};
@group(0) @binding(0) var<uniform> u: U;
@group(0) @binding(1) var ta: texture_2d<f32>;
@group(0) @binding(2) var tb: texture_2d<f32>;
@group(0) @binding(3) var tleft: texture_2d<f32>;
@group(0) @binding(4) var lut: texture_2d<f32>;

// Two triangles over the visible part of the image only: no fragment is spent (or discarded)
// on the letterbox, which matters on a software rasteriser.
@vertex
fn vs(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    var corner = array<vec2<f32>, 6>(
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 0.0), vec2<f32>(0.0, 1.0),
        vec2<f32>(1.0, 0.0), vec2<f32>(1.0, 1.0), vec2<f32>(0.0, 1.0),
    );
    let c = corner[i];
    return vec4<f32>(mix(u.quad.x, u.quad.z, c.x), mix(u.quad.y, u.quad.w, c.y), 0.0, 1.0);
}

fn is_nan(v: f32) -> bool {
    return (bitcast<u32>(v) & 0x7fffffffu) > 0x7f800000u;
}

fn lut_at(row: i32, t: f32) -> vec3<f32> {
    let i = i32(round(clamp(t, 0.0, 1.0) * 1023.0));
    return textureLoad(lut, vec2<i32>(i, row), 0).rgb;
}

fn turbo(v: f32) -> vec3<f32> {
    var t = 0.5;
    if (u.hi > u.lo) {
        t = (v - u.lo) / (u.hi - u.lo);
    }
    return lut_at(0, t);
}

fn to_linear(c: vec3<f32>) -> vec3<f32> {
    let lo = c / 12.92;
    let hi = pow((c + 0.055) / 1.055, vec3<f32>(2.4));
    return select(hi, lo, c <= vec3<f32>(0.04045));
}

@fragment
fn fs(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let p = (pos.xy / u.ppp - u.img_min) / u.scale;
    let px = clamp(vec2<i32>(floor(p)), vec2<i32>(0), vec2<i32>(u.size) - 1);
    let a = textureLoad(ta, px, 0).r;
    var c = vec3<f32>(0.0);
    if (u.mode == 0u) {
        if (!is_nan(a)) {
            c = turbo(a);
        }
    } else if (u.mode == 1u) {
        c = lut_at(1, a);
    } else if (u.mode == 2u) {
        c = floor(textureLoad(tleft, px, 0).rgb * 255.0 * 0.4) / 255.0;
        if (!is_nan(a)) {
            c = turbo(a);
        }
    } else {
        let g = textureLoad(tb, px, 0).r;
        if (!is_nan(a) && !is_nan(g)) {
            let err = abs(a - g);
            let e = min(err / 3.0, err / max(abs(g), 1e-6) / 0.05);
            // Bins double from 1/16 (the D1 boundary is 1): bin k covers [2^(k-5), 2^(k-4)).
            var k = 0;
            if (e >= 0.0625) {
                k = min(i32(floor(log2(e / 0.0625))) + 1, 9);
            }
            c = textureLoad(lut, vec2<i32>(k, 2), 0).rgb;
        }
    }
    if (u.srgb_target == 1u) {
        c = to_linear(c);
    }
    return vec4<f32>(c, 1.0);
}
"#;

const LUT_W: u32 = 1024;
const UNIFORM_BYTES: u64 = 64;

/// The look-up tables, from the CPU colour maps: row 0 turbo, row 1 viridis, row 2 the ten
/// KITTI error bins.
fn lut_rgba() -> Vec<u8> {
    let mut out = vec![0u8; (LUT_W * 3 * 4) as usize];
    for i in 0..LUT_W as usize {
        let t = i as f32 / (LUT_W - 1) as f32;
        let rows = [colormap::turbo(t, 0.0, 1.0), colormap::confidence(t)];
        for (r, c) in rows.iter().enumerate() {
            let o = (r * LUT_W as usize + i) * 4;
            out[o..o + 3].copy_from_slice(c);
            out[o + 3] = 255;
        }
    }
    for (k, (_, c)) in colormap::KITTI_BINS.iter().enumerate() {
        let o = (2 * LUT_W as usize + k) * 4;
        out[o..o + 3].copy_from_slice(c);
        out[o + 3] = 255;
    }
    out
}

/// Uploaded textures, each kept while its map is alive in the app.
struct Uploaded<T> {
    owner: Weak<T>,
    view: wgpu::TextureView,
}

struct Slot {
    buffer: wgpu::Buffer,
    bind_group: Option<wgpu::BindGroup>,
}

/// The pipeline and textures, kept in egui_wgpu's callback resources.
pub struct Resources {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    lut: wgpu::TextureView,
    dummy_f32: wgpu::TextureView,
    dummy_rgba: wgpu::TextureView,
    maps: Vec<Uploaded<Map>>,
    images: Vec<Uploaded<RgbImage>>,
    slots: HashMap<u64, Slot>,
    srgb_target: bool,
    /// Texels uploaded so far (for tests and the frame benchmark: a range change adds none).
    pub uploaded_texels: u64,
}

fn texture(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    (w, h): (u32, u32),
    format: wgpu::TextureFormat,
    bytes: &[u8],
    bytes_per_texel: u32,
) -> wgpu::TextureView {
    let size = wgpu::Extent3d {
        width: w.max(1),
        height: h.max(1),
        depth_or_array_layers: 1,
    };
    let t = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("superdense map"),
        size,
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    queue.write_texture(
        wgpu::TexelCopyTextureInfo {
            texture: &t,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        bytes,
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(bytes_per_texel * size.width),
            rows_per_image: Some(size.height),
        },
        size,
    );
    t.create_view(&wgpu::TextureViewDescriptor::default())
}

impl Resources {
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        target: wgpu::TextureFormat,
    ) -> Resources {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("superdense colour map"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let tex_entry = |binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable: false },
                view_dimension: wgpu::TextureViewDimension::D2,
                multisampled: false,
            },
            count: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("superdense colour map"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: NonZeroU64::new(UNIFORM_BYTES),
                    },
                    count: None,
                },
                tex_entry(1),
                tex_entry(2),
                tex_entry(3),
                tex_entry(4),
            ],
        });
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("superdense colour map"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("superdense colour map"),
            layout: Some(&pl),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs"),
                buffers: &[],
                compilation_options: Default::default(),
            },
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs"),
                targets: &[Some(wgpu::ColorTargetState {
                    format: target,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
                compilation_options: Default::default(),
            }),
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            multiview_mask: None,
            cache: None,
        });
        let lut = texture(
            device,
            queue,
            (LUT_W, 3),
            wgpu::TextureFormat::Rgba8Unorm,
            &lut_rgba(),
            4,
        );
        let dummy_f32 = texture(
            device,
            queue,
            (1, 1),
            wgpu::TextureFormat::R32Float,
            &[0; 4],
            4,
        );
        let dummy_rgba = texture(
            device,
            queue,
            (1, 1),
            wgpu::TextureFormat::Rgba8Unorm,
            &[0; 4],
            4,
        );
        Resources {
            pipeline,
            layout,
            lut,
            dummy_f32,
            dummy_rgba,
            maps: Vec::new(),
            images: Vec::new(),
            slots: HashMap::new(),
            srgb_target: target.is_srgb(),
            uploaded_texels: 0,
        }
    }

    fn map_view(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        m: &Arc<Map>,
    ) -> wgpu::TextureView {
        cached(&mut self.maps, &mut self.uploaded_texels, m, |m| {
            let bytes: Vec<u8> = m.data.iter().flat_map(|v| v.to_le_bytes()).collect();
            let size = (m.width as u32, m.height as u32);
            texture(
                device,
                queue,
                size,
                wgpu::TextureFormat::R32Float,
                &bytes,
                4,
            )
        })
    }

    fn image_view(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        img: &Arc<RgbImage>,
    ) -> wgpu::TextureView {
        cached(&mut self.images, &mut self.uploaded_texels, img, |img| {
            let bytes: Vec<u8> = img
                .pixels()
                .flat_map(|p| [p.0[0], p.0[1], p.0[2], 255])
                .collect();
            let size = img.dimensions();
            texture(
                device,
                queue,
                size,
                wgpu::TextureFormat::Rgba8Unorm,
                &bytes,
                4,
            )
        })
    }
}

/// The texture of `item`, uploaded by `upload` the first time; entries whose item the app has
/// dropped are forgotten.
fn cached<T>(
    list: &mut Vec<Uploaded<T>>,
    texels: &mut u64,
    item: &Arc<T>,
    upload: impl FnOnce(&T) -> wgpu::TextureView,
) -> wgpu::TextureView {
    list.retain(|u| u.owner.strong_count() > 0);
    if let Some(u) = list
        .iter()
        .find(|u| std::ptr::eq(u.owner.as_ptr(), Arc::as_ptr(item)))
    {
        return u.view.clone();
    }
    let view = upload(item);
    let size = view.texture().size();
    *texels += size.width as u64 * size.height as u64;
    list.push(Uploaded {
        owner: Arc::downgrade(item),
        view: view.clone(),
    });
    view
}

/// One view's draw: the source, where the image lies on screen, and a slot (one uniform
/// buffer per view cell).
struct MapPaint {
    slot: u64,
    source: Source,
    img_min: [f32; 2],
    scale: f32,
    /// The image's visible part in the view's normalised device coordinates
    /// (x0, y0, x1, y1; y up).
    quad: [f32; 4],
}

impl CallbackTrait for MapPaint {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        screen: &ScreenDescriptor,
        _encoder: &mut wgpu::CommandEncoder,
        resources: &mut CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        let Some(r) = resources.get_mut::<Resources>() else {
            return Vec::new();
        };
        let s = &self.source;
        let a = r.map_view(device, queue, &s.a);
        let b = match &s.b {
            Some(b) => r.map_view(device, queue, b),
            None => r.dummy_f32.clone(),
        };
        let left = match &s.left {
            Some(l) => r.image_view(device, queue, l),
            None => r.dummy_rgba.clone(),
        };
        let mut u = Vec::with_capacity(UNIFORM_BYTES as usize);
        for f in [
            self.img_min[0],
            self.img_min[1],
            self.scale,
            screen.pixels_per_point,
            s.a.width as f32,
            s.a.height as f32,
            s.lo,
            s.hi,
        ] {
            u.extend_from_slice(&f.to_le_bytes());
        }
        for i in [s.mode as u32, r.srgb_target as u32, 0, 0] {
            u.extend_from_slice(&i.to_le_bytes());
        }
        for f in self.quad {
            u.extend_from_slice(&f.to_le_bytes());
        }
        let slot = r.slots.entry(self.slot).or_insert_with(|| Slot {
            buffer: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("superdense view"),
                size: UNIFORM_BYTES,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            bind_group: None,
        });
        queue.write_buffer(&slot.buffer, 0, &u);
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("superdense view"),
            layout: &r.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: slot.buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&a),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::TextureView(&b),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::TextureView(&left),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: wgpu::BindingResource::TextureView(&r.lut),
                },
            ],
        });
        slot.bind_group = Some(bind_group);
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &CallbackResources,
    ) {
        let Some(r) = resources.get::<Resources>() else {
            return;
        };
        let Some(bg) = r.slots.get(&self.slot).and_then(|s| s.bind_group.as_ref()) else {
            return;
        };
        pass.set_pipeline(&r.pipeline);
        pass.set_bind_group(0, bg, &[]);
        pass.draw(0..6, 0..1);
    }
}

/// The paint callback that draws `source` with its image placed at `img_rect` (points),
/// clipped to `view` (the painter's clip rect).
pub fn paint(view: Rect, img_rect: Rect, scale: f32, slot: u64, source: Source) -> egui::Shape {
    let vis = img_rect.intersect(view);
    let ndc_x = |x: f32| (x - view.min.x) / view.width() * 2.0 - 1.0;
    let ndc_y = |y: f32| 1.0 - (y - view.min.y) / view.height() * 2.0;
    let quad = if vis.is_positive() {
        [
            ndc_x(vis.min.x),
            ndc_y(vis.min.y),
            ndc_x(vis.max.x),
            ndc_y(vis.max.y),
        ]
    } else {
        [0.0; 4]
    };
    egui::Shape::Callback(egui_wgpu::Callback::new_paint_callback(
        view,
        MapPaint {
            slot,
            source,
            img_min: [img_rect.min.x, img_rect.min.y],
            scale,
            quad,
        },
    ))
}

/// Installs the resources in the app's wgpu renderer; false without one (CPU colouring).
pub fn install(rs: Option<&egui_wgpu::RenderState>) -> bool {
    let Some(rs) = rs else { return false };
    let res = Resources::new(&rs.device, &rs.queue, rs.target_format);
    rs.renderer.write().callback_resources.insert(res);
    true
}

/// Texels uploaded so far by the GPU path of this render state.
pub fn uploaded_texels(rs: Option<&egui_wgpu::RenderState>) -> Option<u64> {
    let rs = rs?;
    let r = rs.renderer.read();
    r.callback_resources
        .get::<Resources>()
        .map(|r| r.uploaded_texels)
}

#[cfg(test)]
mod tests {
    use super::*;
    use eframe::wgpu::naga;

    #[test]
    fn the_shader_parses_and_validates() {
        let module = naga::front::wgsl::parse_str(SHADER).map_err(|e| e.emit_to_string(SHADER));
        let module = module.unwrap_or_else(|e| panic!("{e}"));
        let mut v = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        );
        if let Err(e) = v.validate(&module) {
            panic!("{}", e.emit_to_string(SHADER));
        }
    }

    #[test]
    fn the_lut_holds_the_cpu_colour_maps() {
        let lut = lut_rgba();
        let at = |row: usize, i: usize| {
            let o = (row * LUT_W as usize + i) * 4;
            [lut[o], lut[o + 1], lut[o + 2]]
        };
        assert_eq!(at(0, 0), colormap::turbo(0.0, 0.0, 1.0));
        assert_eq!(at(0, LUT_W as usize - 1), colormap::turbo(1.0, 0.0, 1.0));
        assert_eq!(at(1, LUT_W as usize - 1), colormap::confidence(1.0));
        // Error bins (GT 10 px, so the 3 px term decides): 0 the best (blue), 4 just under
        // the D1 boundary, 5 just over it, 9 the worst; the shader's bin k is row 2's k.
        assert_eq!(at(2, 0), colormap::kitti_error(0.1, 10.0));
        assert_eq!(at(2, 4), colormap::kitti_error(3.0 * 0.9, 10.0));
        assert_eq!(at(2, 5), colormap::kitti_error(3.0 * 1.1, 10.0));
        assert_eq!(at(2, 9), colormap::kitti_error(3.0 * 50.0, 10.0));
        assert_ne!(at(2, 0), at(2, 9));
    }
}
