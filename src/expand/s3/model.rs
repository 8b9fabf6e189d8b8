//! A loaded S³ model: its checked contract, the tract plans per (batch, P), and the network
//! calls that predict each point's confidence patch, in runs that bound memory.

use std::collections::HashMap;
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use image::RgbImage;
use rayon::prelude::*;
use tract_onnx::prelude::*;

use crate::model::onnx::{check_contract, decode, split_points_model, ModelInfo};
use crate::model::{
    check_patch, extract_patches, image_input, Rect, SparseLookup,
};
use crate::signal::{SparsePoint, SparseSignal};
use crate::control::Control;
use crate::{Error, Result};
use super::{BUILTIN_NAME, builtin_bytes};

type Plan = Arc<TypedRunnableModel>;

/// A loaded, checked model.
pub struct S3Model {
    /// The file, or [`BUILTIN_NAME`].
    pub name: String,
    pub info: ModelInfo,
    pub(crate) model: InferenceModel,
    /// Contract 2: the encoder and the head, cut at the features tensor.
    pub(crate) points: Option<(InferenceModel, InferenceModel)>,
    pub(crate) digest: u64,
    /// Contract 1: by (batch, P). Contract 2: the encoder by (0, W, H) and the head by
    /// (batch, W, H).
    pub(crate) plans: Mutex<HashMap<(usize, usize, usize), Plan>>,
}

/// A contract-2 head's inputs other than `points`, by name.
struct HeadInputs(Vec<(String, TValue)>);

impl HeadInputs {
    fn get(&self, name: &str) -> TractResult<TValue> {
        self.0
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.clone())
            .ok_or_else(|| anyhow::anyhow!("the head reads '{name}', which the encoder does not give"))
    }
}

/// Points per head call of a contract-2 model at least (its per-call overhead is paid per
/// batch, its work per point is small).
pub const POINTS_MIN_BATCH: usize = 256;

pub(crate) fn digest(bytes: &[u8]) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    bytes.hash(&mut h);
    h.finish()
}

impl S3Model {
    /// Parses and checks a model (`path` names it in errors).
    pub fn from_bytes(path: &Path, name: String, bytes: &[u8]) -> Result<S3Model> {
        let proto = decode(path, bytes)?;
        let info = check_contract(path, &proto)?;
        let load = |proto: &tract_onnx::pb::ModelProto| {
            tract_onnx::onnx()
                .model_for_proto_model(proto)
                .map_err(|e| Error::format(path, format!("tract cannot load it: {e:#}")))
        };
        let model = load(&proto)?;
        let points = match &info.features {
            Some(f) => {
                let (enc, head) = split_points_model(path, &proto, f)?;
                Some((load(&enc)?, load(&head)?))
            }
            None => None,
        };
        Ok(S3Model {
            name,
            info,
            model,
            points,
            digest: digest(bytes),
            plans: Mutex::new(HashMap::new()),
        })
    }

    /// The model of `params` (loaded once per file content and kept: a file written again,
    /// as the app's *fit to this scene* does, loads again).
    pub fn load(model: Option<&Path>) -> Result<Arc<S3Model>> {
        type Loaded = HashMap<(Option<PathBuf>, u64), Arc<S3Model>>;
        static LOADED: OnceLock<Mutex<Loaded>> = OnceLock::new();
        let (bytes, name, path): (std::borrow::Cow<[u8]>, String, &Path) = match model {
            Some(p) => (
                std::fs::read(p).map_err(|e| Error::read(p, e))?.into(),
                p.display().to_string(),
                p,
            ),
            None => (
                builtin_bytes()
                    .ok_or_else(|| {
                        Error::param(
                            "s3_model",
                            "this build has no built-in S³ model; pass --s3-model FILE.onnx",
                        )
                    })?
                    .into(),
                BUILTIN_NAME.into(),
                Path::new(BUILTIN_NAME),
            ),
        };
        let key = (model.map(Path::to_path_buf), digest(&bytes));
        let cache = LOADED.get_or_init(Default::default);
        if let Some(m) = cache.lock().ok().and_then(|c| c.get(&key).cloned()) {
            return Ok(m);
        }
        let m = Arc::new(S3Model::from_bytes(path, name, &bytes)?);
        if let Ok(mut c) = cache.lock() {
            c.insert(key, m.clone());
        }
        Ok(m)
    }

    /// Whether the model takes the whole image and the points (contract 2).
    pub fn takes_points(&self) -> bool {
        self.points.is_some()
    }

    fn cached_plan(
        &self,
        key: (usize, usize, usize),
        make: impl FnOnce() -> TractResult<Plan>,
        what: &str,
    ) -> Result<Plan> {
        if let Some(p) = self.plans.lock().ok().and_then(|p| p.get(&key).cloned()) {
            return Ok(p);
        }
        let plan = make().map_err(|e| {
            Error::format(Path::new(&self.name), format!("cannot run it on {what}: {e:#}"))
        })?;
        if let Ok(mut p) = self.plans.lock() {
            p.insert(key, plan.clone());
        }
        Ok(plan)
    }

    fn points_parts(&self) -> Result<&(InferenceModel, InferenceModel)> {
        self.points
            .as_ref()
            .ok_or_else(|| Error::internal("S³ inference", "not a points model"))
    }

    /// Contract 2: the encoder's plan for a `w`×`h` image.
    fn encoder_plan(&self, w: usize, h: usize) -> Result<Plan> {
        let (enc, _) = self.points_parts()?;
        let c = self.info.spec.channels.len();
        self.cached_plan(
            (0, w, h),
            || {
                enc.clone()
                    .with_input_fact(0, f32::fact([1, c, h, w]).into())?
                    .into_optimized()?
                    .into_runnable()
            },
            &format!("a {w}x{h} image"),
        )
    }

    /// Contract 2: the head's plan for `batch` points on the encoder's outputs (`inputs`: each
    /// head input's name and value, the `points` one a stand-in of the batch's shape).
    fn head_plan(&self, w: usize, h: usize, batch: usize, inputs: &HeadInputs) -> Result<Plan> {
        let (_, head) = self.points_parts()?;
        self.cached_plan(
            (batch, w, h),
            || {
                let mut m = head.clone();
                for i in 0..m.inputs.len() {
                    let name = m.node(m.inputs[i].node).name.clone();
                    let shape: TVec<usize> = match name.as_str() {
                        "points" => tvec![batch, 3],
                        _ => inputs.get(&name)?.shape().into(),
                    };
                    m = m.with_input_fact(i, f32::fact(shape).into())?;
                }
                m.into_optimized()?.into_runnable()
            },
            &format!("{batch} points of a {w}x{h} image"),
        )
    }

    /// The optimised plan for `[batch, C, patch, patch]`.
    pub fn plan(&self, batch: usize, patch: usize) -> Result<Plan> {
        let c = self.info.spec.channels.len();
        self.cached_plan(
            (batch, patch, 0),
            || {
                self.model
                    .clone()
                    .with_input_fact(0, f32::fact([batch, c, patch, patch]).into())?
                    .into_optimized()?
                    .into_runnable()
            },
            &format!("[{batch}, {c}, {patch}, {patch}]"),
        )
    }

    /// The patch side for a request (`None` = the model's own), checked.
    pub fn patch(&self, requested: Option<usize>) -> Result<usize> {
        let p = requested.unwrap_or(self.info.patch);
        check_patch(p, self.info.patch, self.info.patch_multiple)?;
        Ok(p)
    }

    /// Runs the network on every centre: `[centres.len(), P, P]` confidences. Work is split in
    /// batches of `batch` (the last one padded); `done` counts finished patches; `cancel`
    /// stops between batches.
    pub fn predict(
        &self,
        image: &RgbImage,
        signal: &SparseSignal,
        centres: &[SparsePoint],
        patch: usize,
        batch: usize,
        ctl: &Control,
    ) -> Result<Vec<f32>> {
        let pp = patch * patch;
        let mut out = vec![0f32; centres.len() * pp];
        let len = run_len(centres.len(), rayon::current_num_threads());
        let runs: Vec<&mut [f32]> = out.chunks_mut(len * pp).collect();
        self.predict_runs(image, signal, centres, patch, batch, ctl, runs, |dst, k, conf| {
            dst[k * pp..k * pp + conf.len()].copy_from_slice(conf)
        })?;
        Ok(out)
    }

    /// The network over `centres` cut into `states.len()` runs of [`run_len`] points, one
    /// thread each: every call's patches (P² values a point, in order) go to `add` with the
    /// run's state and the index in the run of the call's first point, and are then dropped,
    /// so that memory does not grow with the number of points. Returns the states in order.
    #[allow(clippy::too_many_arguments)]
    pub fn predict_runs<A: Send>(
        &self,
        image: &RgbImage,
        signal: &SparseSignal,
        centres: &[SparsePoint],
        patch: usize,
        batch: usize,
        ctl: &Control,
        states: Vec<A>,
        add: impl Fn(&mut A, usize, &[f32]) + Sync,
    ) -> Result<Vec<A>> {
        if centres.is_empty() {
            return Ok(states);
        }
        let len = run_len(centres.len(), states.len());
        let lookup = SparseLookup::new(signal);
        let pp = patch * patch;
        let path = Path::new(&self.name);
        let tract_err = |e: TractError| Error::format(path, format!("inference failed: {e:#}"));
        let tensor = |shape: &[usize], data: &[f32]| {
            Tensor::from_shape(shape, data)
                .map_err(|e| Error::internal("S³ inference (tract)", format!("{e:#}")))
        };
        let spec = &self.info.spec;
        let c = spec.channels.len();
        let runs = centres.par_chunks(len).zip(states.into_par_iter());
        if self.points.is_none() {
            // Contract 1: the network on each batch of P × P crops.
            let plan = self.plan(batch, patch)?;
            return runs
                .map(|(pts, mut st)| -> Result<A> {
                    let mut state = plan
                        .spawn()
                        .map_err(|e| Error::format(path, format!("tract: {e:#}")))?;
                    let (mut input, mut conf) = (vec![0f32; batch * c * pp], vec![0f32; batch * pp]);
                    for (b, pts) in pts.chunks(batch).enumerate() {
                        if ctl.cancelled() {
                            return Err(Error::Cancelled);
                        }
                        input.fill(0.0);
                        extract_patches(spec, patch, image, &lookup, pts, &mut input[..pts.len() * c * pp]);
                        let t = tensor(&[batch, c, patch, patch], &input)?;
                        let res = state.run(tvec!(t.into_tvalue())).map_err(tract_err)?;
                        let conf = &mut conf[..pts.len() * pp];
                        copy_confidence(path, &res[0], batch, patch, conf)?;
                        add(&mut st, b * batch, conf);
                        ctl.advance(pts.len());
                    }
                    Ok(st)
                })
                .collect();
        }
        // Contract 2: the encoder once over the whole image, then the head on batches of points
        // (at least POINTS_MIN_BATCH; the last one padded).
        let batch = batch.max(POINTS_MIN_BATCH).min(centres.len());
        let (w, h) = (image.width() as usize, image.height() as usize);
        let enc = self.encoder_plan(w, h)?;
        let input = image_input(spec, image, signal, &lookup, Rect { x0: 0, y0: 0, w, h });
        let img = tensor(&[1, c, h, w], &input)?.into_tvalue();
        let features = enc.run(tvec!(img.clone())).map_err(tract_err)?;
        // The head's inputs by name: the encoder's outputs (the feature tensors, in the order
        // the metadata lists them), the image, and each batch's points.
        let mut inputs = HeadInputs(vec![("image".to_string(), img)]);
        let names = self.info.features.clone().unwrap_or_default();
        if names.len() != features.len() {
            return Err(Error::internal(
                "S³ inference",
                format!("the encoder gave {} tensors for {} features", features.len(), names.len()),
            ));
        }
        inputs.0.extend(names.into_iter().zip(features));
        let head = self.head_plan(w, h, batch, &inputs)?;
        let head_inputs: Vec<String> = head
            .model()
            .input_outlets()
            .map_err(tract_err)?
            .iter()
            .map(|o| head.model().node(o.node).name.clone())
            .collect();
        runs.map(|(pts, mut st)| -> Result<A> {
            let mut state = head
                .spawn()
                .map_err(|e| Error::format(path, format!("tract: {e:#}")))?;
            let (mut xyv, mut conf) = (vec![0f32; batch * 3], vec![0f32; batch * pp]);
            for (b, pts) in pts.chunks(batch).enumerate() {
                if ctl.cancelled() {
                    return Err(Error::Cancelled);
                }
                for (k, q) in pts.iter().chain(std::iter::repeat(&pts[0])).take(batch).enumerate() {
                    xyv[3 * k..3 * k + 3].copy_from_slice(&[q.x as f32, q.y as f32, q.value]);
                }
                let points = tensor(&[batch, 3], &xyv)?.into_tvalue();
                let args = head_inputs
                    .iter()
                    .map(|n| match n.as_str() {
                        "points" => Ok(points.clone()),
                        _ => inputs.get(n).map_err(tract_err),
                    })
                    .collect::<Result<TVec<TValue>>>()?;
                let res = state.run(args).map_err(tract_err)?;
                let conf = &mut conf[..pts.len() * pp];
                copy_confidence(path, &res[0], batch, patch, conf)?;
                add(&mut st, b * batch, conf);
                ctl.advance(pts.len());
            }
            Ok(st)
        })
        .collect()
    }
}

/// Points a run of [`S3Model::predict_runs`] (and of the expansion's merge) takes, for `n`
/// points in `runs` runs.
pub fn run_len(n: usize, runs: usize) -> usize {
    n.div_ceil(runs.max(1)).max(1)
}

/// Copies a network call's `confidence` output ([batch, 1, P, P], the last batch padded) into
/// `dst`, checking its size and that every value is a confidence (finite, in [0, 1]).
fn copy_confidence(path: &Path, out: &TValue, batch: usize, patch: usize, dst: &mut [f32]) -> Result<()> {
    let conf = out
        .to_plain_array_view::<f32>()
        .map_err(|e| Error::format(path, format!("output: {e:#}")))?;
    if conf.len() != batch * patch * patch {
        return Err(Error::format(
            path,
            format!(
                "the output has {} values, the contract needs [{batch}, 1, {patch}, {patch}]",
                conf.len()
            ),
        ));
    }
    for (d, c) in dst.iter_mut().zip(conf.iter()) {
        *d = *c;
    }
    // The padded points of a last batch are not copied and not checked.
    crate::model::check_confidences(path, "confidence", dst, patch)
}
