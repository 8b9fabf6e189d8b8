//! `nearest`: each pixel takes the value of its nearest point (Euclidean, a k-d tree from
//! `kiddo`) when that point's (2L+1)² patch contains it; C falls with the distance.
//! No image is used: the reference every image-guided expansion must beat.

use image::RgbImage;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;

use super::explain::{explain_single, Explanation};
use super::method::NoParams;
use super::{check_sizes, inverse_distance, Common, Expander, Expansion, ExpansionId, Method, MethodInfo};
use crate::control::Control;
use crate::signal::SparseSignal;
use crate::{Map, Result};

pub struct Nearest {
    pub radius: usize,
    pub falloff_px: f32,
}

/// `nearest`'s id.
pub const ID: ExpansionId = ExpansionId::declare("nearest");

/// `nearest`'s declaration.
pub struct NearestMethod;
pub static METHOD: NearestMethod = NearestMethod;

impl Method for NearestMethod {
    type Params = NoParams;
    fn info(&self) -> MethodInfo {
        MethodInfo {
            id: ID,
            label: "nearest",
            help: "Each pixel within L takes the nearest point's value (no image)",
            colour: [255, 160, 40],
            key: Some('2'),
            uses_image: false,
        }
    }
    fn expander(&self, c: &Common, _: &NoParams, _: &Control) -> Result<Box<dyn Expander>> {
        Ok(Box::new(Nearest {
            radius: c.radius,
            falloff_px: c.falloff_px,
        }))
    }
}

impl Nearest {
    fn tree(signal: &SparseSignal) -> ImmutableKdTree<f32, 2> {
        let coords: Vec<[f32; 2]> = signal
            .points
            .iter()
            .map(|p| [p.x as f32, p.y as f32])
            .collect();
        ImmutableKdTree::new_from_slice(&coords)
    }

    /// Pixel (x, y)'s point (its index) and C, when the nearest point lies within L.
    fn pick(&self, tree: &ImmutableKdTree<f32, 2>, signal: &SparseSignal, x: usize, y: usize) -> Option<(usize, f32)> {
        let l = self.radius as f32;
        let nn = tree.nearest_one::<SquaredEuclidean>(&[x as f32, y as f32]);
        let k = nn.item as usize;
        let p = signal.points.get(k)?;
        let dx = (p.x as f32 - x as f32).abs();
        let dy = (p.y as f32 - y as f32).abs();
        (dx <= l && dy <= l).then(|| (k, inverse_distance(nn.distance.sqrt(), self.falloff_px)))
    }
}

impl Expander for Nearest {
    fn name(&self) -> &'static str {
        ID.as_str()
    }
    fn expand(&self, image: &RgbImage, signal: &SparseSignal) -> Result<Expansion> {
        check_sizes(image, signal)?;
        let (w, h) = (signal.width, signal.height);
        let tree = Self::tree(signal);
        let mut value = Map::invalid(w, h);
        let mut confidence = Map::filled(w, h, 0.0);
        if !signal.points.is_empty() {
            value
                .data
                .par_chunks_mut(w)
                .zip(confidence.data.par_chunks_mut(w))
                .enumerate()
                .for_each(|(y, (vrow, crow))| {
                    for x in 0..w {
                        if let Some((k, c)) = self.pick(&tree, signal, x, y) {
                            vrow[x] = signal.points[k].value;
                            crow[x] = c;
                        }
                    }
                });
        }
        Ok(Expansion {
            value,
            confidence,
            patches: signal.points.len(),
        })
    }
    fn explain(&self, image: &RgbImage, signal: &SparseSignal, x: usize, y: usize) -> Result<Explanation> {
        check_sizes(image, signal)?;
        let chosen = if signal.points.is_empty() {
            None
        } else {
            self.pick(&Self::tree(signal), signal, x, y)
        };
        Ok(explain_single(self.name(), signal, (x, y), chosen))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::signal::SparsePoint;

    #[test]
    fn takes_the_nearest_value_within_l() {
        let s = SparseSignal {
            width: 20,
            height: 3,
            points: vec![
                SparsePoint {
                    x: 2,
                    y: 1,
                    value: 5.0,
                },
                SparsePoint {
                    x: 8,
                    y: 1,
                    value: 9.0,
                },
            ],
            source: "t".into(),
        };
        let e = Nearest {
            radius: 4,
            falloff_px: 2.0,
        }
        .expand(&RgbImage::new(20, 3), &s)
        .unwrap();
        assert_eq!(e.value.get(4, 1), 5.0);
        assert_eq!(e.value.get(6, 0), 9.0);
        assert_eq!(e.confidence.get(2, 1), 1.0);
        assert!((e.confidence.get(4, 1) - 0.5).abs() < 1e-6);
        // Beyond L of every point: nothing.
        assert!(e.value.get(13, 1).is_nan());
        assert_eq!(e.confidence.get(13, 1), 0.0);
    }
}
