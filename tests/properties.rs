//! Property tests (proptest) of the invariants the paper's equations give, and of the map
//! formats: each property over random inputs, shrunk to the smallest failing case.

use std::path::Path;

use proptest::prelude::*;
use superdense::expand::aggregate::{aggregate, PatchSink};
use superdense::expand::Expansion;
use superdense::guide::gsm::{gsm, s3, GsmParams};
use superdense::guide::output::fuse;
use superdense::metrics::evaluate;
use superdense::scene::formats::{npy, pfm, png16};
use superdense::scene::Representation;
use superdense::signal::{SparsePoint, SparseSignal};
use superdense::stereo::Volume;
use superdense::Map;

const W: usize = 9;
const H: usize = 6;

/// A point and the confidences it gives: (x, y, value, [(pixel, C_k)]).
type Patch = (u32, u32, f32, Vec<(usize, f32)>);

fn patches() -> impl Strategy<Value = Vec<Patch>> {
    prop::collection::vec(
        (
            0..W as u32,
            0..H as u32,
            -50.0f32..200.0,
            prop::collection::vec((0..W * H, 0.0f32..1.5), 0..12),
        ),
        1..8,
    )
}

fn signal_of(ps: &[Patch]) -> SparseSignal {
    SparseSignal {
        width: W,
        height: H,
        points: ps
            .iter()
            .map(|&(x, y, value, _)| SparsePoint { x, y, value })
            .collect(),
        source: "proptest".into(),
    }
}

fn merged(ps: &[Patch]) -> Expansion {
    let s = signal_of(ps);
    aggregate(&s, |p, acc| {
        let k = s.points.iter().position(|q| q == p).unwrap_or(0);
        for &(i, c) in &ps[k].3 {
            acc.add(i, p.value, c);
        }
    })
}

/// Two points on one pixel: the later one's value wins there, so the permutation tests keep
/// one point per pixel.
fn distinct_pixels(ps: &mut Vec<Patch>) {
    let mut seen = Vec::new();
    ps.retain(|p| {
        let k = (p.0, p.1);
        let fresh = !seen.contains(&k);
        seen.push(k);
        fresh
    });
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    /// Eq. 1 / Eq. 2: merging does not depend on the order of the points, G_exp stays inside
    /// the range of the values that reach a pixel, and C ∈ [0, 1] with C = max C_k below 1.
    #[test]
    fn merging_is_order_free_bounded_and_confidence_is_the_max(
        mut ps in patches(), seed in any::<u64>()
    ) {
        distinct_pixels(&mut ps);
        let a = merged(&ps);
        let mut shuffled = ps.clone();
        let n = shuffled.len();
        for i in (1..n).rev() {
            shuffled.swap(i, (seed.rotate_left(i as u32) as usize) % (i + 1));
        }
        let b = merged(&shuffled);
        for i in 0..W * H {
            let (ga, gb) = (a.value.data[i], b.value.data[i]);
            prop_assert!(ga.is_nan() == gb.is_nan() && (ga.is_nan() || (ga - gb).abs() <= 1e-3 * (1.0 + ga.abs())), "G_exp at {}: {} vs {}", i, ga, gb);
            prop_assert_eq!(a.confidence.data[i], b.confidence.data[i]);
            let c = a.confidence.data[i];
            prop_assert!((0.0..=1.0).contains(&c), "C {} at {}", c, i);
            let source = ps.iter().find(|p| p.1 as usize * W + p.0 as usize == i);
            let reaching: Vec<(f32, f32)> = ps
                .iter()
                .flat_map(|p| p.3.iter().filter(|(j, c)| *j == i && *c > 0.0).map(|&(_, c)| (p.2, c)))
                .collect();
            match source {
                Some(p) => {
                    prop_assert_eq!(ga, p.2);
                    prop_assert_eq!(c, 1.0);
                }
                None if reaching.is_empty() => {
                    prop_assert!(ga.is_nan());
                    prop_assert_eq!(c, 0.0);
                }
                None => {
                    let lo = reaching.iter().map(|r| r.0).fold(f32::INFINITY, f32::min);
                    let hi = reaching.iter().map(|r| r.0).fold(f32::NEG_INFINITY, f32::max);
                    let tol = 1e-3 * (1.0 + lo.abs().max(hi.abs()));
                    prop_assert!(ga >= lo - tol && ga <= hi + tol, "G_exp {} outside [{}, {}]", ga, lo, hi);
                    let cmax = reaching.iter().map(|r| r.1).fold(0.0, f32::max).min(1.0);
                    prop_assert_eq!(c, cmax);
                }
            }
        }
    }

    /// Eq. 3: C ≡ 0 gives D, C ≡ 1 gives G_exp (where both exist); NaN in D or G takes the other.
    #[test]
    fn eq3_is_d_at_zero_confidence_and_g_at_one(
        d in prop::collection::vec(prop::option::weighted(0.8, 0.0f32..100.0), W * H),
        g in prop::collection::vec(prop::option::weighted(0.8, 0.0f32..100.0), W * H),
        c in prop::collection::vec(0.0f32..=1.0, W * H),
    ) {
        let nan = |v: &Vec<Option<f32>>| Map::from_values(W, H, v.iter().map(|x| x.unwrap_or(f32::NAN)).collect());
        let (base, value) = (nan(&d), nan(&g));
        let run = |conf: Map| fuse(&Expansion { value: value.clone(), confidence: conf, patches: 0 }, &base).unwrap();
        let zero = run(Map::filled(W, H, 0.0));
        let one = run(Map::filled(W, H, 1.0));
        let mixed = run(Map::from_values(W, H, c.clone()));
        for i in 0..W * H {
            let same = |a: f32, b: f32| a == b || (a.is_nan() && b.is_nan());
            prop_assert!(same(zero.data[i], base.data[i]));
            let want = if value.data[i].is_nan() { base.data[i] } else { value.data[i] };
            prop_assert!(same(one.data[i], want), "C=1 at {}: {} want {}", i, one.data[i], want);
            match (d[i], g[i]) {
                (Some(dv), Some(gv)) if c[i] > 0.0 => {
                    let lo = dv.min(gv) - 1e-4;
                    let hi = dv.max(gv) + 1e-4;
                    prop_assert!(mixed.data[i] >= lo && mixed.data[i] <= hi);
                }
                (None, None) => prop_assert!(mixed.data[i].is_nan()),
                (None, Some(gv)) if c[i] > 0.0 => prop_assert_eq!(mixed.data[i], gv),
                _ => {}
            }
        }
    }

    /// Eq. 7 with s = 1 − C and the raw signal (C = 1 at the points, 0 elsewhere) is GSM (Eq. 6).
    #[test]
    fn eq7_with_the_raw_signal_is_gsm(
        costs in prop::collection::vec(any::<u8>(), 7 * 5 * 10),
        hints in prop::collection::vec(prop::option::weighted(0.3, 0.0f32..9.0), 7 * 5),
        h in 1.0f32..19.0, w in 0.3f32..3.0,
    ) {
        let v = Volume { width: 7, height: 5, ndisp: 10, offset: 0, data: costs };
        let g = Map::from_values(7, 5, hints.iter().map(|x| x.unwrap_or(f32::NAN)).collect());
        let c = Map::from_values(7, 5, hints.iter().map(|x| if x.is_some() { 1.0 } else { 0.0 }).collect());
        let p = GsmParams { height: h, width: w, ..GsmParams::default() };
        prop_assert_eq!(gsm(&v, &g, &p).unwrap(), s3(&v, &g, &c, &p).unwrap());
    }

    /// The metrics do not depend on the order of the pixels.
    #[test]
    fn metrics_do_not_depend_on_pixel_order(
        pairs in prop::collection::vec((prop::option::weighted(0.9, 0.0f32..80.0), prop::option::weighted(0.8, 0.5f32..80.0), any::<bool>()), W * H),
        seed in any::<u64>(),
    ) {
        let mut order: Vec<usize> = (0..W * H).collect();
        for i in (1..order.len()).rev() {
            order.swap(i, (seed.rotate_left(i as u32) as usize) % (i + 1));
        }
        let maps = |idx: &[usize]| {
            let f = |k: usize| Map::from_values(W, H, idx.iter().map(|&i| match k { 0 => pairs[i].0, _ => pairs[i].1 }.unwrap_or(f32::NAN)).collect());
            (f(0), f(1), idx.iter().map(|&i| pairs[i].2).collect::<Vec<bool>>())
        };
        let straight: Vec<usize> = (0..W * H).collect();
        let (p1, g1, m1) = maps(&straight);
        let (p2, g2, m2) = maps(&order);
        for repr in [Representation::Disparity, Representation::Depth] {
            let a = evaluate(&p1, &g1, &m1, repr, None);
            let b = evaluate(&p2, &g2, &m2, repr, None);
            prop_assert_eq!(a.count, b.count);
            for (x, y) in [(a.avg, b.avg), (a.bad3, b.bad3), (a.mae, b.mae), (a.rmse, b.rmse), (a.abs_rel, b.abs_rel)] {
                prop_assert!(x.is_some() == y.is_some());
                if let (Some(x), Some(y)) = (x, y) {
                    prop_assert!((x - y).abs() <= 1e-9 * (1.0 + x.abs()), "{} vs {}", x, y);
                }
            }
        }
    }

    /// PFM, .npy and KITTI's 16-bit PNG round-trip maps of any size and NaN pattern (PNG to
    /// its 1/256 quantum, values in its range).
    #[test]
    fn map_formats_round_trip(
        w in 1usize..40, h in 1usize..30,
        cells in prop::collection::vec(prop::option::weighted(0.7, 0.01f32..250.0), 40 * 30),
    ) {
        let m = Map::from_values(w, h, cells[..w * h].iter().map(|x| x.unwrap_or(f32::NAN)).collect());
        let same = |a: &Map, b: &Map, tol: f32| {
            (a.width, a.height) == (b.width, b.height)
                && a.data.iter().zip(&b.data).all(|(x, y)| (x.is_nan() && y.is_nan()) || (x - y).abs() <= tol)
        };
        let p = Path::new("x");
        prop_assert!(same(&pfm::decode(&pfm::encode(&m)).unwrap(), &m, 0.0));
        prop_assert!(same(&npy::decode_npy(&npy::encode_npy(&m).unwrap(), p).unwrap(), &m, 0.0));
        let png = png16::encode(&m, 256.0).unwrap();
        prop_assert!(same(&png16::decode(&png, p, None).unwrap(), &m, 0.5 / 256.0 + 1e-6));
    }
}
