//! GPU pre-processing: 8-bit RGBA images of any size into network inputs.
//!
//! Usage: `prepare_*` uploads the pixels and parameters and returns the geometry the
//! post-processing needs; `record` then adds the dispatches to the encoder of the
//! forward pass (`Executable::run_with`), so pre-processing and the network share one
//! submit.
use crate::device::Gpu;
use crate::error::{Error, Result};
use crate::ir::{fold, Params};
use crate::ops::preprocess::{slot, PreprocessParams, MODULE, WG};
use crate::ops::Kernel;
use std::sync::Arc;

/// An 8-bit RGBA image, row-major.
#[derive(Clone, Debug)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// width x height x 4 bytes, R, G, B, A per pixel.
    pub rgba: Vec<u8>,
}

impl Image {
    /// An image from its RGBA bytes; an error when it is empty or the length is wrong.
    pub fn new(width: u32, height: u32, rgba: Vec<u8>) -> Result<Image> {
        if width == 0 || height == 0 {
            return Err(Error::invalid(format!("image is empty ({width}x{height})")));
        }
        if rgba.len() != width as usize * height as usize * 4 {
            return Err(Error::invalid(format!(
                "image of {width}x{height} needs {} RGBA bytes, got {}",
                width as usize * height as usize * 4,
                rgba.len()
            )));
        }
        Ok(Image { width, height, rgba })
    }

    /// From tightly packed RGB bytes.
    pub fn from_rgb(width: u32, height: u32, rgb: &[u8]) -> Result<Image> {
        if rgb.len() != width as usize * height as usize * 3 {
            return Err(Error::invalid(format!("RGB image of {width}x{height} has {} bytes", rgb.len())));
        }
        let rgba = rgb.chunks_exact(3).flat_map(|p| [p[0], p[1], p[2], 255]).collect();
        Image::new(width, height, rgba)
    }
}

/// Where YOLOv5's letterbox put the image: input = original * ratio + (left, top).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Letterbox {
    /// Scale from original to input pixels, the same on both axes.
    pub ratio: f32,
    /// Padding columns left of the image, in input pixels.
    pub left: u32,
    /// Padding rows above the image, in input pixels.
    pub top: u32,
    /// Width of the scaled image inside the input.
    pub new_w: u32,
    /// Height of the scaled image inside the input.
    pub new_h: u32,
}

/// Round half to even, as Python's `round`.
fn round_even(v: f64) -> f64 {
    let r = v.round();
    if (v - v.trunc()).abs() == 0.5 && r % 2.0 != 0.0 {
        r - v.signum()
    } else {
        r
    }
}

impl Letterbox {
    /// The geometry of ultralytics' `letterbox` with a fixed output size (auto=False,
    /// scaleup=True): r = min(H/h, W/w), new size round(w r) x round(h r), the padding split
    /// as round(d/2 - 0.1) before and the rest after.
    pub fn fit(src_w: u32, src_h: u32, out_w: u32, out_h: u32) -> Letterbox {
        let r = (out_h as f64 / src_h as f64).min(out_w as f64 / src_w as f64);
        let new_w = (round_even(src_w as f64 * r) as u32).clamp(1, out_w);
        let new_h = (round_even(src_h as f64 * r) as u32).clamp(1, out_h);
        let dw = (out_w - new_w) as f64 / 2.0;
        let dh = (out_h - new_h) as f64 / 2.0;
        let left = round_even(dw - 0.1).max(0.0) as u32;
        let top = round_even(dh - 0.1).max(0.0) as u32;
        Letterbox { ratio: r as f32, left, top, new_w, new_h }
    }

    /// Map a point of the network input back to the original image.
    pub fn unmap(&self, x: f32, y: f32) -> (f32, f32) {
        ((x - self.left as f32) / self.ratio, (y - self.top as f32) / self.ratio)
    }
}

/// A crop for the keypoint and orientation networks, in HRNet's centre/scale terms
/// (scale in units of pixel_std = 200 px).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Crop {
    /// Centre (x, y) in source image pixels.
    pub center: [f32; 2],
    /// (width, height) of the crop / 200, padding included.
    pub scale: [f32; 2],
}

impl Crop {
    /// HRNet's `_xywh2cs`: centre of the box, aspect forced to `aspect` (w/h) by growing one
    /// side, then padded by `padding`; scale = size / 200.
    pub fn from_box(x0: f32, y0: f32, x1: f32, y1: f32, aspect: f32, padding: f32) -> Result<Crop> {
        let (mut w, mut h) = (x1 - x0, y1 - y0);
        if !(w > 0.0 && h > 0.0 && w.is_finite() && h.is_finite()) {
            return Err(Error::invalid(format!("box ({x0}, {y0}, {x1}, {y1}) has zero or negative area")));
        }
        let center = [x0 + w * 0.5, y0 + h * 0.5];
        if w > aspect * h {
            h = w / aspect;
        } else if w < aspect * h {
            w = h * aspect;
        }
        Ok(Crop { center, scale: [w / 200.0 * padding, h / 200.0 * padding] })
    }

    /// The inverse crop transform (output pixel -> source pixel) for an output of
    /// `out_w` x `out_h`, as two rows of a 2x3 matrix.
    pub fn inverse_matrix(&self, out_w: u32, out_h: u32) -> [[f32; 3]; 2] {
        let s = self.scale[0] * 200.0 / out_w as f32;
        [[s, 0.0, self.center[0] - out_w as f32 * 0.5 * s], [0.0, s, self.center[1] - out_h as f32 * 0.5 * s]]
    }
}

/// Per-channel (R, G, B) mean of ImageNet, on pixels scaled to 0..1: HRNet's and MEBOW's
/// input normalisation.
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
/// Per-channel (R, G, B) standard deviation of ImageNet, on pixels scaled to 0..1.
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

struct Pending {
    pipeline: Arc<wgpu::ComputePipeline>,
    bind_group: wgpu::BindGroup,
    groups: [u32; 3],
}

/// Owns the upload buffers (grown when a bigger image arrives, then reused).
pub struct Preprocessor {
    gpu: Arc<Gpu>,
    src: Option<wgpu::Buffer>,
    params: Option<wgpu::Buffer>,
    mats: Option<wgpu::Buffer>,
    pending: Vec<Pending>,
}

fn ensure(gpu: &Gpu, slot: &mut Option<wgpu::Buffer>, bytes: u64, usage: wgpu::BufferUsages, label: &str) {
    if slot.as_ref().map(|b| b.size() < bytes).unwrap_or(true) {
        *slot = Some(gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes.max(256).next_power_of_two(),
            usage: usage | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        }));
    }
}

impl Preprocessor {
    /// A preprocessor for `gpu`; buffers are made at the first prepare.
    pub fn new(gpu: &Arc<Gpu>) -> Preprocessor {
        Preprocessor {
            gpu: gpu.clone(),
            src: None,
            params: None,
            mats: None,
            pending: vec![],
        }
    }

    fn upload_images(&mut self, images: &[&Image]) -> Result<Vec<u32>> {
        // Uploads are applied at the next submit, so a second prepare before `record` would
        // overwrite the first one's pixels.
        if !self.pending.is_empty() {
            return Err(Error::invalid("preprocessor: record the prepared work before preparing more"));
        }
        let limit = self.gpu.limits.max_storage_buffer_binding_size;
        let total: u64 = images.iter().map(|i| i.rgba.len() as u64).sum();
        if let Some(big) = images.iter().find(|i| i.rgba.len() as u64 > limit) {
            // No batch or input size helps with one picture larger than a binding: say so.
            let side = ((limit / 4) as f64).sqrt() as u64;
            return Err(Error::invalid(format!(
                "a {}x{} image is {} bytes as RGBA, more than this adapter's largest storage binding ({limit} \
                 bytes); resize it first (to at most about {side}x{side} pixels)",
                big.width,
                big.height,
                big.rgba.len()
            )));
        }
        if total > limit {
            return Err(Error::LimitExceeded { bytes: total, limit });
        }
        ensure(&self.gpu, &mut self.src, total, wgpu::BufferUsages::STORAGE, "images");
        let src = self.src.as_ref().expect("ensured");
        let mut offsets = vec![];
        let mut off = 0u64;
        for img in images {
            offsets.push((off / 4) as u32);
            self.gpu.queue.write_buffer(src, off, &img.rgba);
            off += img.rgba.len() as u64;
        }
        Ok(offsets)
    }

    /// Bytes per uniform slot: the parameter block rounded up to the alignment.
    fn param_slot(&self) -> u64 {
        let a = self.gpu.limits.min_uniform_buffer_offset_alignment.max(16) as u64;
        (std::mem::size_of::<PreprocessParams>() as u64).div_ceil(a) * a
    }

    /// Letterbox `images` (one per batch slot) into `dst` [N, 3, out_h, out_w].
    pub fn prepare_letterbox(
        &mut self,
        images: &[&Image],
        dst: &wgpu::Buffer,
        out_w: u32,
        out_h: u32,
    ) -> Result<Vec<Letterbox>> {
        let needed = images.len() as u64 * 3 * out_w as u64 * out_h as u64 * 4;
        if dst.size() < needed {
            return Err(Error::invalid(format!("letterbox: destination holds {} bytes, needs {needed}", dst.size())));
        }
        let offsets = self.upload_images(images)?;
        let mut boxes = vec![];
        let mut params = vec![];
        let groups = (out_w * out_h).div_ceil(WG);
        let (gx, gz, tiles_x) = fold(groups as usize);
        for (b, img) in images.iter().enumerate() {
            let lb = Letterbox::fit(img.width, img.height, out_w, out_h);
            boxes.push(lb);
            params.push(PreprocessParams {
                src_w: img.width,
                src_h: img.height,
                out_w,
                out_h,
                new_w: lb.new_w,
                new_h: lb.new_h,
                left: lb.left,
                top: lb.top,
                batch: b as u32,
                count: 1,
                tiles_x,
                src_off: offsets[b],
                ..Default::default()
            });
        }
        let gpu = self.gpu.clone();
        gpu.checked("letterbox", || self.record_all("letterbox", &params, dst, [gx, 1, gz], None))?;
        Ok(boxes)
    }

    /// Crop `crops` out of `image` into `dst` [len, 3, out_h, out_w], normalised with
    /// `mean`/`std` (ImageNet's for HRNet and MEBOW).
    #[allow(clippy::too_many_arguments)] // one GPU dispatch's inputs, each used once
    pub fn prepare_crops(
        &mut self,
        image: &Image,
        crops: &[Crop],
        dst: &wgpu::Buffer,
        out_w: u32,
        out_h: u32,
        mean: [f32; 3],
        std: [f32; 3],
    ) -> Result<()> {
        let needed = crops.len() as u64 * 3 * out_w as u64 * out_h as u64 * 4;
        if dst.size() < needed {
            return Err(Error::invalid(format!("crops: destination holds {} bytes, needs {needed}", dst.size())));
        }
        if crops.is_empty() {
            return Ok(());
        }
        let offsets = self.upload_images(&[image])?;
        let mut m = vec![];
        for c in crops {
            let r = c.inverse_matrix(out_w, out_h);
            m.extend_from_slice(&[r[0][0], r[0][1], r[0][2], 0.0, r[1][0], r[1][1], r[1][2], 0.0]);
        }
        ensure(&self.gpu, &mut self.mats, m.len() as u64 * 4, wgpu::BufferUsages::STORAGE, "crop matrices");
        self.gpu.queue.write_buffer(self.mats.as_ref().expect("ensured"), 0, bytemuck::cast_slice(&m));
        let groups = (out_w * out_h * crops.len() as u32).div_ceil(WG);
        let (gx, gz, tiles_x) = fold(groups as usize);
        let p = PreprocessParams {
            src_w: image.width,
            src_h: image.height,
            out_w,
            out_h,
            count: crops.len() as u32,
            tiles_x,
            src_off: offsets[0],
            mean: [mean[0], mean[1], mean[2], 0.0],
            inv_std: [1.0 / std[0], 1.0 / std[1], 1.0 / std[2], 0.0],
            ..Default::default()
        };
        let gpu = self.gpu.clone();
        gpu.checked("crops", || self.record_all("affine_crop", &[p], dst, [gx, 1, gz], Some(())))
    }

    fn record_all(
        &mut self,
        entry: &'static str,
        params: &[PreprocessParams],
        dst: &wgpu::Buffer,
        groups: [u32; 3],
        mats: Option<()>,
    ) -> Result<()> {
        let slot = self.param_slot();
        ensure(&self.gpu, &mut self.params, slot * params.len() as u64, wgpu::BufferUsages::UNIFORM, "pre params");
        for (i, p) in params.iter().enumerate() {
            self.gpu.queue.write_buffer(
                self.params.as_ref().expect("ensured"),
                slot * i as u64,
                bytemuck::cast_slice(&p.words()),
            );
        }
        let pipeline = self.gpu.pipelines.get(&self.gpu.device, Kernel::of(&MODULE), entry);
        let layout = pipeline.get_bind_group_layout(0);
        let src = self.src.as_ref().expect("uploaded");
        let pbuf = self.params.as_ref().expect("ensured");
        for i in 0..params.len() {
            let mut entries = vec![
                wgpu::BindGroupEntry { binding: slot::SRC, resource: src.as_entire_binding() },
                wgpu::BindGroupEntry { binding: slot::Y, resource: dst.as_entire_binding() },
                wgpu::BindGroupEntry {
                    binding: slot::PARAMS,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: pbuf,
                        offset: slot * i as u64,
                        size: wgpu::BufferSize::new(std::mem::size_of::<PreprocessParams>() as u64),
                    }),
                },
            ];
            if mats.is_some() {
                entries.push(wgpu::BindGroupEntry {
                    binding: slot::MATRICES,
                    resource: self.mats.as_ref().expect("written").as_entire_binding(),
                });
            }
            let bind_group = self.gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(entry),
                layout: &layout,
                entries: &entries,
            });
            self.pending.push(Pending { pipeline: pipeline.clone(), bind_group, groups });
        }
        Ok(())
    }

    /// Record the prepared dispatches into `enc` (then forget them).
    pub fn record(&mut self, enc: &mut wgpu::CommandEncoder) {
        let mut pass =
            enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("preprocess"), timestamp_writes: None });
        for p in self.pending.drain(..) {
            pass.set_pipeline(&p.pipeline);
            pass.set_bind_group(0, &p.bind_group, &[]);
            pass.dispatch_workgroups(p.groups[0], p.groups[1], p.groups[2]);
        }
    }

    /// Run the prepared dispatches on their own (for tests and tools).
    pub fn submit(&mut self) -> Result<()> {
        let mut enc =
            self.gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("preprocess") });
        self.record(&mut enc);
        self.gpu.queue.submit([enc.finish()]);
        self.gpu.wait()
    }
}
