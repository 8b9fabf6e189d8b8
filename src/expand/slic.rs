//! SLIC superpixels (Achanta et al., TPAMI 2012) and the `slic` expansion: a point expands over
//! the pixels of its own superpixel inside its (2L+1)² window, with inverse-distance confidence.
//!
//! Written here rather than taken from a crate: the SLIC crates on crates.io (`superpixel`,
//! 2018, image 0.19; `simple_clustering`, f64 and single-threaded, palette 0.6) are unmaintained
//! or pull an old colour stack. This one is exact SLIC (CIELab D65, ±S search window,
//! D² = d_lab² + (d_xy / S)² m², fixed iterations, connectivity enforcement as in the paper's
//! reference code with scikit-image's minimum size 0.5·N/K), and assigns rows in parallel: a row
//! is reached only by clusters whose centre lies in the three bucket rows (side S) around it.

use image::RgbImage;
use rayon::prelude::*;

use super::aggregate::{aggregate, PatchSink};
use super::explain::{explain_patches, Explanation};
use serde::{Deserialize, Serialize};

use super::{
    check_sizes, Common, Expander, Expansion, ExpansionId, Method, MethodInfo, MethodParams,
    PatchConfidence,
};
use crate::control::Control;
use crate::map::flood_fill4;
use crate::signal::{SparsePoint, SparseSignal};
use crate::{Error, Result};

#[derive(Clone, Debug, PartialEq)]
pub struct SlicParams {
    /// Desired number of superpixels (0 = one per 20×20 px).
    pub segments: usize,
    /// m: weight of spatial distance against colour distance.
    pub compactness: f32,
    pub iterations: usize,
    pub enforce_connectivity: bool,
}

impl Default for SlicParams {
    fn default() -> Self {
        SlicParams {
            segments: 0,
            compactness: 10.0,
            iterations: 10,
            enforce_connectivity: true,
        }
    }
}

/// A label per pixel, `0..count`.
#[derive(Clone, Debug)]
pub struct Superpixels {
    pub width: usize,
    pub height: usize,
    pub labels: Vec<u32>,
    pub count: usize,
}

/// sRGB (8 bit) → CIELab, D65 white (as scikit-image's `rgb2lab`).
pub fn rgb_to_lab(img: &RgbImage) -> Vec<[f32; 3]> {
    let lin: Vec<f32> = (0..256)
        .map(|v| {
            let c = v as f32 / 255.0;
            if c <= 0.04045 {
                c / 12.92
            } else {
                ((c + 0.055) / 1.055).powf(2.4)
            }
        })
        .collect();
    let f = |t: f32| {
        if t > 0.008856 {
            t.cbrt()
        } else {
            7.787 * t + 16.0 / 116.0
        }
    };
    img.as_raw()
        .par_chunks(3)
        .map(|p| {
            let (r, g, b) = (lin[p[0] as usize], lin[p[1] as usize], lin[p[2] as usize]);
            let x = (0.412453 * r + 0.357580 * g + 0.180423 * b) / 0.95047;
            let y = 0.212671 * r + 0.715160 * g + 0.072169 * b;
            let z = (0.019334 * r + 0.119193 * g + 0.950227 * b) / 1.08883;
            let (fx, fy, fz) = (f(x), f(y), f(z));
            [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
        })
        .collect()
}

#[derive(Clone, Copy, Debug, Default)]
struct Centre {
    l: f32,
    a: f32,
    b: f32,
    x: f32,
    y: f32,
}

/// Runs SLIC on an RGB image.
pub fn slic(img: &RgbImage, params: &SlicParams) -> Superpixels {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let n = w * h;
    let lab = rgb_to_lab(img);
    let k = if params.segments == 0 {
        (n / 400).max(1)
    } else {
        params.segments.min(n)
    };
    let grid = Grid::new(w, h, k);
    let mut centres = grid.centres(&lab);
    let s = grid.sx.max(grid.sy);
    let spatial = (params.compactness / s).powi(2);
    let mut labels = grid.labels();
    for _ in 0..params.iterations {
        let buckets = Buckets::new(&centres, s, w, h);
        assign(&mut labels, &lab, &centres, &buckets, spatial, w);
        update(&mut centres, &labels, &lab, w);
    }
    if params.enforce_connectivity {
        let min_size = ((n as f32 / centres.len() as f32) * 0.5) as usize;
        enforce_connectivity(&labels, w, h, min_size)
    } else {
        let count = centres.len();
        Superpixels {
            width: w,
            height: h,
            labels,
            count,
        }
    }
}

/// The grid of initial centres: `gx × gy` cells of `sx × sy` pixels for about `k` segments.
struct Grid {
    w: usize,
    h: usize,
    gx: usize,
    gy: usize,
    sx: f32,
    sy: f32,
}

impl Grid {
    fn new(w: usize, h: usize, k: usize) -> Grid {
        let step = (((w * h) as f32) / k as f32).sqrt().max(1.0);
        let gx = ((w as f32 / step).round() as usize).max(1);
        let gy = ((h as f32 / step).round() as usize).max(1);
        Grid {
            w,
            h,
            gx,
            gy,
            sx: w as f32 / gx as f32,
            sy: h as f32 / gy as f32,
        }
    }

    /// A centre at the middle of every cell, with its pixel's colour.
    fn centres(&self, lab: &[[f32; 3]]) -> Vec<Centre> {
        let mut centres: Vec<Centre> = Vec::with_capacity(self.gx * self.gy);
        for j in 0..self.gy {
            for i in 0..self.gx {
                let x = ((i as f32 + 0.5) * self.sx).min(self.w as f32 - 1.0);
                let y = ((j as f32 + 0.5) * self.sy).min(self.h as f32 - 1.0);
                let p = lab[y as usize * self.w + x as usize];
                centres.push(Centre {
                    l: p[0],
                    a: p[1],
                    b: p[2],
                    x,
                    y,
                });
            }
        }
        centres
    }

    /// Every pixel in the grid cell it lies in.
    fn labels(&self) -> Vec<u32> {
        (0..self.w * self.h)
            .map(|i| {
                let (x, y) = (i % self.w, i / self.w);
                let ci = ((x as f32 / self.sx) as usize).min(self.gx - 1);
                let cj = ((y as f32 / self.sy) as usize).min(self.gy - 1);
                (cj * self.gx + ci) as u32
            })
            .collect()
    }
}

/// The clusters by the grid cell (side `s`) of their current centre: cell c's clusters are
/// `bucket[start[c]..start[c + 1]]`.
struct Buckets {
    s: f32,
    bx: usize,
    by: usize,
    start: Vec<u32>,
    bucket: Vec<u32>,
}

impl Buckets {
    fn new(centres: &[Centre], s: f32, w: usize, h: usize) -> Buckets {
        let bx = ((w as f32 / s).ceil() as usize).max(1);
        let by = ((h as f32 / s).ceil() as usize).max(1);
        let cell_of = |c: &Centre| {
            let i = ((c.x / s) as usize).min(bx - 1);
            let j = ((c.y / s) as usize).min(by - 1);
            j * bx + i
        };
        let mut start = vec![0u32; bx * by + 1];
        for c in centres {
            start[cell_of(c) + 1] += 1;
        }
        for i in 0..bx * by {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut bucket = vec![0u32; centres.len()];
        for (ki, c) in centres.iter().enumerate() {
            let cell = cell_of(c);
            bucket[fill[cell] as usize] = ki as u32;
            fill[cell] += 1;
        }
        Buckets {
            s,
            bx,
            by,
            start,
            bucket,
        }
    }
}

/// Assignment: each pixel takes the nearest cluster whose ±S window holds it. Per row, only
/// the clusters in the three bucket rows around it can reach it; each of those scans its own
/// x-range of the row (the classic SLIC loop, restricted to one row).
fn assign(
    labels: &mut [u32],
    lab: &[[f32; 3]],
    centres: &[Centre],
    b: &Buckets,
    spatial: f32,
    w: usize,
) {
    let (s, bx, by) = (b.s, b.bx, b.by);
    labels.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let cj = ((y as f32 / s) as usize).min(by - 1);
        let yf = y as f32;
        let lab_row = &lab[y * w..(y + 1) * w];
        let mut best = vec![f32::INFINITY; w];
        let first = b.start[cj.saturating_sub(1) * bx] as usize;
        let last = b.start[((cj + 2).min(by)) * bx] as usize;
        for &kk in &b.bucket[first..last] {
            let c = &centres[kk as usize];
            let dy = yf - c.y;
            if dy.abs() > s {
                continue;
            }
            let x0 = (c.x - s).ceil().max(0.0) as usize;
            let x1 = ((c.x + s).floor() as usize).min(w - 1);
            let dyy = dy * dy * spatial;
            for x in x0..=x1 {
                let p = lab_row[x];
                let dx = x as f32 - c.x;
                let (dl, da, db) = (p[0] - c.l, p[1] - c.a, p[2] - c.b);
                let d = dl * dl + da * da + db * db + dx * dx * spatial + dyy;
                if d < best[x] {
                    best[x] = d;
                    row[x] = kk;
                }
            }
        }
    });
}

/// Update: centres move to the mean of their pixels (empty clusters stay).
fn update(centres: &mut [Centre], labels: &[u32], lab: &[[f32; 3]], w: usize) {
    let sums = labels
        .par_chunks(w * 16)
        .enumerate()
        .fold(
            || vec![[0f64; 6]; centres.len()],
            |mut acc, (chunk, ls)| {
                let base = chunk * w * 16;
                for (o, &l) in ls.iter().enumerate() {
                    let i = base + o;
                    let p = lab[i];
                    let a = &mut acc[l as usize];
                    a[0] += p[0] as f64;
                    a[1] += p[1] as f64;
                    a[2] += p[2] as f64;
                    a[3] += (i % w) as f64;
                    a[4] += (i / w) as f64;
                    a[5] += 1.0;
                }
                acc
            },
        )
        .reduce_with(|mut a, b| {
            for (x, y) in a.iter_mut().zip(b) {
                for c in 0..6 {
                    x[c] += y[c];
                }
            }
            a
        })
        .unwrap_or_default();
    for (c, s) in centres.iter_mut().zip(sums) {
        if s[5] > 0.0 {
            let n = s[5];
            *c = Centre {
                l: (s[0] / n) as f32,
                a: (s[1] / n) as f32,
                b: (s[2] / n) as f32,
                x: (s[3] / n) as f32,
                y: (s[4] / n) as f32,
            };
        }
    }
}

/// Relabels 4-connected components; a component smaller than `min_size` joins the label of a
/// neighbour of its first pixel that was already labelled (as in Achanta's reference code).
fn enforce_connectivity(labels: &[u32], w: usize, h: usize, min_size: usize) -> Superpixels {
    const UNSET: u32 = u32::MAX;
    let n = w * h;
    let mut out = vec![UNSET; n];
    let mut next = 0u32;
    let mut component: Vec<usize> = Vec::new();
    for start in 0..n {
        if out[start] != UNSET {
            continue;
        }
        let (x0, y0) = (start % w, start / w);
        // A neighbour already relabelled, to absorb a too-small component.
        let mut adjacent = None;
        if x0 > 0 && out[start - 1] != UNSET {
            adjacent = Some(out[start - 1]);
        } else if y0 > 0 && out[start - w] != UNSET {
            adjacent = Some(out[start - w]);
        }
        let old = labels[start];
        out[start] = next;
        flood_fill4(w, h, start, &mut component, |_, j| {
            let ok = out[j] == UNSET && labels[j] == old;
            if ok {
                out[j] = next;
            }
            ok
        });
        match adjacent {
            Some(a) if component.len() < min_size => {
                for &i in &component {
                    out[i] = a;
                }
            }
            _ => next += 1,
        }
    }
    Superpixels {
        width: w,
        height: h,
        labels: out,
        count: next as usize,
    }
}

/// `slic`'s id.
pub const ID: ExpansionId = ExpansionId::declare("slic");

/// The `slic` expansion's own parameters.
#[derive(clap::Args, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SlicExpandParams {
    /// SLIC: number of segments (0 = one per 20×20 px).
    #[arg(id = "slic_segments", long = "slic-segments", default_value_t = 0)]
    pub segments: usize,
    /// SLIC: compactness m.
    #[arg(id = "slic_compactness", long = "slic-compactness", default_value_t = 10.0)]
    pub compactness: f32,
    /// SLIC: iterations, 1..=1000 (it settles in about ten).
    #[arg(id = "slic_iterations", long = "slic-iterations", default_value_t = 10)]
    pub iterations: usize,
}

impl Default for SlicExpandParams {
    fn default() -> Self {
        let d = SlicParams::default();
        SlicExpandParams {
            segments: d.segments,
            compactness: d.compactness,
            iterations: d.iterations,
        }
    }
}

impl SlicExpandParams {
    /// The segmentation's settings (connectivity enforced, as in the paper's reference code).
    pub fn slic(&self) -> SlicParams {
        SlicParams {
            segments: self.segments,
            compactness: self.compactness,
            iterations: self.iterations,
            enforce_connectivity: true,
        }
    }
}

impl MethodParams for SlicExpandParams {
    fn validate(&self) -> Result<()> {
        if !(self.compactness > 0.0 && self.compactness.is_finite()) {
            return Err(Error::param(
                "slic_compactness",
                "must be a positive number",
            ));
        }
        if !(1..=MAX_ITERATIONS).contains(&self.iterations) {
            return Err(Error::param(
                "slic_iterations",
                format!("must be in 1..={MAX_ITERATIONS}, got {}", self.iterations),
            ));
        }
        Ok(())
    }
}

/// The most `--slic-iterations`: SLIC settles in about ten, and a run must end.
pub const MAX_ITERATIONS: usize = 1000;

/// `slic`'s declaration.
pub struct SlicMethod;
pub static METHOD: SlicMethod = SlicMethod;

impl Method for SlicMethod {
    type Params = SlicExpandParams;
    fn info(&self) -> MethodInfo {
        MethodInfo {
            id: ID,
            label: "SLIC",
            help: "SLIC superpixels (Achanta et al. 2012)",
            colour: [90, 210, 110],
            key: Some('4'),
            uses_image: true,
        }
    }
    fn expander(
        &self,
        c: &Common,
        p: &SlicExpandParams,
        _: &Control,
    ) -> Result<Box<dyn Expander>> {
        Ok(Box::new(SlicExpander {
            radius: c.radius,
            falloff_px: c.falloff_px,
            slic: p.slic(),
        }))
    }
    #[cfg(feature = "gui")]
    fn controls(
        &self,
        ui: &mut eframe::egui::Ui,
        p: &mut SlicExpandParams,
        _: &mut dyn super::method::ControlEnv,
    ) {
        use eframe::egui::Slider;
        ui.add(Slider::new(&mut p.segments, 0..=5000).text("segments (0 = auto)"));
        ui.add(Slider::new(&mut p.compactness, 1.0..=40.0).text("compactness"));
    }
}

/// The `slic` expansion.
pub struct SlicExpander {
    pub radius: usize,
    pub falloff_px: f32,
    pub slic: SlicParams,
}

impl Expander for SlicExpander {
    fn name(&self) -> &'static str {
        ID.as_str()
    }
    fn expand(&self, image: &RgbImage, signal: &SparseSignal) -> Result<Expansion> {
        check_sizes(image, signal)?;
        let sp = slic(image, &self.slic);
        Ok(expand_with_superpixels(
            &sp,
            signal,
            self.radius,
            self.falloff_px,
        ))
    }
    fn explain(&self, image: &RgbImage, signal: &SparseSignal, x: usize, y: usize) -> Result<Explanation> {
        check_sizes(image, signal)?;
        let sp = slic(image, &self.slic);
        let conf = PatchConfidence::new(self.radius, self.falloff_px);
        let all = 0..signal.points.len();
        Ok(explain_patches(self.name(), signal, all, (x, y), self.radius, |_, p, s| {
            superpixel_patch(&sp, &conf, self.radius, p, s)
        }))
    }
}

/// Point `p`'s patch: the pixels of its superpixel inside its (2L+1)² window.
fn superpixel_patch<S: PatchSink>(
    sp: &Superpixels,
    conf: &PatchConfidence,
    radius: usize,
    p: &SparsePoint,
    acc: &mut S,
) {
    let (w, h) = (sp.width, sp.height);
    let (cx, cy) = (p.x as usize, p.y as usize);
    let own = sp.labels[cy * w + cx];
    for y in cy.saturating_sub(radius)..=(cy + radius).min(h - 1) {
        for x in cx.saturating_sub(radius)..=(cx + radius).min(w - 1) {
            let i = y * w + x;
            if sp.labels[i] == own {
                acc.add(i, p.value, conf.at(x, y, cx, cy));
            }
        }
    }
}

/// A point expands over the pixels that share its superpixel inside its (2L+1)² window.
pub fn expand_with_superpixels(
    sp: &Superpixels,
    signal: &SparseSignal,
    radius: usize,
    falloff_px: f32,
) -> Expansion {
    let conf = PatchConfidence::new(radius, falloff_px);
    aggregate(signal, |p, acc| superpixel_patch(sp, &conf, radius, p, acc))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Four flat quadrants of different colours: superpixels never straddle a quadrant edge.
    fn quadrants() -> RgbImage {
        RgbImage::from_fn(80, 60, |x, y| {
            let c = [[200, 30, 30], [30, 200, 30], [30, 30, 200], [220, 220, 40]];
            image::Rgb(c[((x >= 40) as usize) + 2 * ((y >= 30) as usize)])
        })
    }

    #[test]
    fn superpixels_respect_colour_edges_and_are_connected() {
        let img = quadrants();
        let sp = slic(
            &img,
            &SlicParams {
                segments: 48,
                ..Default::default()
            },
        );
        assert!(sp.count >= 24 && sp.count <= 96, "{}", sp.count);
        let q = |x: usize, y: usize| (x >= 40) as usize + 2 * (y >= 30) as usize;
        let mut quadrant_of = vec![usize::MAX; sp.count];
        for y in 0..60 {
            for x in 0..80 {
                let l = sp.labels[y * 80 + x] as usize;
                assert!(l < sp.count);
                if quadrant_of[l] == usize::MAX {
                    quadrant_of[l] = q(x, y);
                }
                assert_eq!(quadrant_of[l], q(x, y), "label {l} straddles at ({x},{y})");
            }
        }
        // Connected: a 4-neighbour flood fill from each label's first pixel reaches all of it.
        let (w, h) = (80usize, 60usize);
        let mut seen = vec![false; w * h];
        let mut components = vec![0usize; sp.count];
        for start in 0..w * h {
            if seen[start] {
                continue;
            }
            let l = sp.labels[start];
            components[l as usize] += 1;
            let mut stack = vec![start];
            seen[start] = true;
            while let Some(i) = stack.pop() {
                let (x, y) = (i % w, i / w);
                let mut push = |j: usize| {
                    if !seen[j] && sp.labels[j] == l {
                        seen[j] = true;
                        stack.push(j);
                    }
                };
                if x > 0 {
                    push(i - 1);
                }
                if x + 1 < w {
                    push(i + 1);
                }
                if y > 0 {
                    push(i - w);
                }
                if y + 1 < h {
                    push(i + w);
                }
            }
        }
        for (l, &n) in components.iter().enumerate() {
            assert!(n <= 1, "label {l} has {n} separate components");
        }
    }

    #[test]
    fn lab_of_white_and_red() {
        let img = RgbImage::from_raw(2, 1, vec![255, 255, 255, 255, 0, 0]).unwrap();
        let lab = rgb_to_lab(&img);
        assert!((lab[0][0] - 100.0).abs() < 0.1 && lab[0][1].abs() < 0.1);
        // scikit-image: rgb2lab([1, 0, 0]) = [53.24, 80.09, 67.20]
        assert!(
            (lab[1][0] - 53.24).abs() < 0.1
                && (lab[1][1] - 80.09).abs() < 0.2
                && (lab[1][2] - 67.20).abs() < 0.2,
            "{:?}",
            lab[1]
        );
    }
}
