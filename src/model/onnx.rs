//! Reading an ONNX file back and checking it against the contract.

use std::path::Path;

use prost::Message;
use tract_onnx::pb;

use super::{
    meta, Channel, InputSpec, CONTRACT, CONTRACT_POINTS, PATCH_SAMPLE_RATE, POINTS_SAMPLE_RATE,
};
use crate::{Error, Result};

/// What a model file says about itself, checked against the contract.
#[derive(Clone, Debug)]
pub struct ModelInfo {
    pub spec: InputSpec,
    /// The P it was trained on.
    pub patch: usize,
    /// Any multiple of this works (0 = only `patch`).
    pub patch_multiple: usize,
    /// Every `metadata_props` entry, for display.
    pub props: Vec<(String, String)>,
    /// Contract 2 (`image` + `points`): the image-only tensors the head reads.
    pub features: Option<Vec<String>>,
    /// The sample rate it runs at unless told otherwise ([`meta::SAMPLE_RATE`]).
    pub sample_rate: f32,
}

impl ModelInfo {
    pub fn prop(&self, key: &str) -> Option<&str> {
        self.props
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }
}

/// Parses the ONNX protobuf of `bytes` (`path` names it in errors).
pub fn decode(path: &Path, bytes: &[u8]) -> Result<pb::ModelProto> {
    pb::ModelProto::decode(bytes)
        .map_err(|e| Error::format(path, format!("not an ONNX model (protobuf: {e})")))
}

fn floats(path: &Path, key: &str, v: &str) -> Result<[f32; 3]> {
    let parts: Vec<f32> = v
        .split(',')
        .map(|s| s.trim().parse::<f32>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| Error::format(path, format!("metadata {key} = '{v}' is not numbers")))?;
    match parts.as_slice() {
        [a] => Ok([*a; 3]),
        [a, b, c] => Ok([*a, *b, *c]),
        _ => Err(Error::format(
            path,
            format!("metadata {key} = '{v}' needs 1 or 3 values"),
        )),
    }
}

fn dims_of(v: &pb::ValueInfoProto) -> Option<Vec<Option<i64>>> {
    use pb::tensor_shape_proto::dimension::Value;
    let pb::type_proto::Value::TensorType(t) = v.r#type.as_ref()?.value.as_ref()?;
    if t.elem_type != pb::tensor_proto::DataType::Float as i32 {
        return None;
    }
    Some(
        t.shape
            .as_ref()?
            .dim
            .iter()
            .map(|d| match d.value {
                Some(Value::DimValue(v)) => Some(v),
                _ => None,
            })
            .collect(),
    )
}

/// Checks `model` against the contract: one f32 input `patches` [N, C, P, P] with C the
/// declared channels, one f32 output `confidence` [N, 1, P, P], and the metadata keys.
///
/// One function, not several: a flat list of checks in the contract's order, each with its
/// own message, read top to bottom against the README's contract.
pub fn check_contract(path: &Path, model: &pb::ModelProto) -> Result<ModelInfo> {
    let props: Vec<(String, String)> = model
        .metadata_props
        .iter()
        .map(|e| (e.key.clone(), e.value.clone()))
        .collect();
    let get = |key: &str| -> Result<&str> {
        props
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
            .ok_or_else(|| {
                Error::format(
                    path,
                    format!("metadata_props has no '{key}' (see the README's S³ model contract)"),
                )
            })
    };
    let contract = get(meta::CONTRACT)?;
    if contract != CONTRACT && contract != CONTRACT_POINTS {
        return Err(Error::format(
            path,
            format!(
                "model contract '{contract}', this build reads '{CONTRACT}' and '{CONTRACT_POINTS}'"
            ),
        ));
    }
    let patch: usize = get(meta::PATCH)?
        .parse()
        .ok()
        .filter(|&p: &usize| (2..=128).contains(&p))
        .ok_or_else(|| Error::format(path, format!("metadata {} must be 2..=128", meta::PATCH)))?;
    let patch_multiple: usize = match props.iter().find(|(k, _)| k == meta::PATCH_MULTIPLE) {
        Some((_, v)) => v.parse().map_err(|_| {
            Error::format(
                path,
                format!("metadata {} is not a count", meta::PATCH_MULTIPLE),
            )
        })?,
        None => 0,
    };
    let mut channels = Vec::new();
    for name in get(meta::CHANNELS)?.split(',') {
        channels.push(Channel::parse(name).ok_or_else(|| {
            Error::format(
                path,
                format!(
                    "unknown input channel '{}' (known: {})",
                    name.trim(),
                    Channel::ALL.map(|c| c.name()).join(", ")
                ),
            )
        })?);
    }
    let defaults = InputSpec::default();
    let num = |key: &str, default: f32| -> Result<f32> {
        match props.iter().find(|(k, _)| k == key) {
            Some((_, v)) => v.parse().map_err(|_| {
                Error::format(path, format!("metadata {key} = '{v}' is not a number"))
            }),
            None => Ok(default),
        }
    };
    let spec = InputSpec {
        rgb_mean: floats(path, meta::RGB_MEAN, get(meta::RGB_MEAN)?)?,
        rgb_std: floats(path, meta::RGB_STD, get(meta::RGB_STD)?)?,
        logratio_scale: num(meta::LOGRATIO_SCALE, defaults.logratio_scale)?,
        logratio_clip: num(meta::LOGRATIO_CLIP, defaults.logratio_clip)?,
        channels,
    };
    if spec.rgb_std.iter().any(|s| !(s.abs() > 0.0)) {
        return Err(Error::format(path, "metadata rgb_std must not be 0"));
    }
    let fallback = if contract == CONTRACT_POINTS {
        POINTS_SAMPLE_RATE
    } else {
        PATCH_SAMPLE_RATE
    };
    let sample_rate = num(meta::SAMPLE_RATE, fallback)?;
    if !(sample_rate > 0.0 && sample_rate <= 1.0) {
        return Err(Error::format(
            path,
            format!(
                "metadata {} must be in (0, 1], got {sample_rate}",
                meta::SAMPLE_RATE
            ),
        ));
    }
    let graph = model
        .graph
        .as_ref()
        .ok_or_else(|| Error::format(path, "the model has no graph"))?;
    let inits: std::collections::HashSet<&str> =
        graph.initializer.iter().map(|t| t.name.as_str()).collect();
    let inputs: Vec<&pb::ValueInfoProto> = graph
        .input
        .iter()
        .filter(|i| !inits.contains(i.name.as_str()))
        .collect();
    let [output] = graph.output.as_slice() else {
        return Err(Error::format(
            path,
            format!(
                "the model must have one output 'confidence', it has {}",
                graph.output.len()
            ),
        ));
    };
    if contract == CONTRACT_POINTS {
        let info = ModelInfo {
            spec,
            patch,
            patch_multiple: 0,
            props,
            features: None,
            sample_rate,
        };
        return check_points(path, graph, &inputs, output, info);
    }
    let [input] = inputs.as_slice() else {
        return Err(Error::format(
            path,
            format!(
                "the model must have one input 'patches', it has {}",
                inputs.len()
            ),
        ));
    };
    if input.name != "patches" || output.name != "confidence" {
        return Err(Error::format(
            path,
            format!(
                "input/output are named '{}'/'{}', the contract needs 'patches'/'confidence'",
                input.name, output.name
            ),
        ));
    }
    let c = spec.channels.len() as i64;
    let check = |v: &pb::ValueInfoProto, want_c: i64| {
        check_shape(
            path,
            v,
            &|d| {
                d.len() == 4
                    && d[1] == Some(want_c)
                    && [d[2], d[3]]
                        .iter()
                        .all(|d| d.is_none() || *d == Some(patch as i64))
            },
            format!("[N, {want_c}, {patch}, {patch}]"),
        )
    };
    check(input, c)?;
    check(output, 1)?;
    // A model with fixed spatial dims only takes its own P.
    let fixed = dims_of(input).is_some_and(|d| d[2].is_some() || d[3].is_some());
    Ok(ModelInfo {
        spec,
        patch,
        patch_multiple: if fixed { 0 } else { patch_multiple },
        props,
        features: None,
        sample_rate,
    })
}

/// Checks that `v` is an f32 tensor whose dims (`None` = symbolic) pass `ok`; the error shows
/// its shape beside `need`.
fn check_shape(
    path: &Path,
    v: &pb::ValueInfoProto,
    ok: &dyn Fn(&[Option<i64>]) -> bool,
    need: String,
) -> Result<()> {
    let dims = dims_of(v).ok_or_else(|| {
        Error::format(
            path,
            format!("'{}' must be an f32 tensor with a shape", v.name),
        )
    })?;
    if ok(&dims) {
        return Ok(());
    }
    let shown: Vec<String> = dims
        .iter()
        .map(|d| d.map_or("?".into(), |v| v.to_string()))
        .collect();
    Err(Error::format(
        path,
        format!(
            "'{}' has shape [{}], the contract needs {need}",
            v.name,
            shown.join(", ")
        ),
    ))
}

/// Contract 2: inputs `image` [1, C, H, W] and `points` [N, 3], output `confidence`
/// [N, 1, P, P], per-image channels only, and a `features` tensor the graph computes.
fn check_points(
    path: &Path,
    graph: &pb::GraphProto,
    inputs: &[&pb::ValueInfoProto],
    output: &pb::ValueInfoProto,
    info: ModelInfo,
) -> Result<ModelInfo> {
    let (spec, patch, props) = (&info.spec, info.patch, &info.props);
    if let Some(c) = spec.channels.iter().find(|c| !c.per_image()) {
        return Err(Error::format(
            path,
            format!(
                "channel '{}' is relative to a patch centre; contract {CONTRACT_POINTS}'s image takes \
                 per-pixel channels only",
                c.name()
            ),
        ));
    }
    let find = |name: &str| inputs.iter().find(|i| i.name == name);
    let (Some(image), Some(points), 2) = (find("image"), find("points"), inputs.len()) else {
        let names: Vec<&str> = inputs.iter().map(|i| i.name.as_str()).collect();
        return Err(Error::format(
            path,
            format!(
                "contract {CONTRACT_POINTS} needs the inputs 'image' and 'points', the model has [{}]",
                names.join(", ")
            ),
        ));
    };
    let c = spec.channels.len() as i64;
    let p = patch as i64;
    let want = |v, ok: &dyn Fn(&[Option<i64>]) -> bool, need| check_shape(path, v, ok, need);
    want(
        image,
        &|d| d.len() == 4 && d[0].is_none_or(|v| v == 1) && d[1] == Some(c),
        format!("[1, {c}, H, W]"),
    )?;
    want(
        points,
        &|d| d.len() == 2 && d[1] == Some(3),
        "[N, 3]".into(),
    )?;
    if output.name != "confidence" {
        return Err(Error::format(
            path,
            format!(
                "the output is named '{}', the contract needs 'confidence'",
                output.name
            ),
        ));
    }
    want(
        output,
        &|d| {
            d.len() == 4 && d[1] == Some(1) && [d[2], d[3]].iter().all(|v| v.is_none_or(|v| v == p))
        },
        format!("[N, 1, {patch}, {patch}]"),
    )?;
    let features: Vec<String> = props
        .iter()
        .find(|(k, _)| k == meta::FEATURES)
        .map(|(_, v)| v.split(',').map(|s| s.trim().to_string()).collect())
        .ok_or_else(|| {
            Error::format(
                path,
                format!(
                    "contract {CONTRACT_POINTS} needs metadata {} (the image-only tensors)",
                    meta::FEATURES
                ),
            )
        })?;
    for f in &features {
        if !graph.node.iter().any(|n| n.output.iter().any(|o| o == f)) {
            return Err(Error::format(
                path,
                format!(
                    "{} names '{f}', which no node of the graph computes",
                    meta::FEATURES
                ),
            ));
        }
    }
    Ok(ModelInfo {
        features: Some(features),
        ..info
    })
}

/// Contract 2's graph cut at its feature tensors: the encoder (the nodes they depend on;
/// input `image`; outputs the features) and the head (every other node; inputs the features,
/// `points` and, where the head reads it, `image`). Each is a model of its own, so the encoder
/// runs once per image.
pub fn split_points_model(
    path: &Path,
    model: &pb::ModelProto,
    features: &[String],
) -> Result<(pb::ModelProto, pb::ModelProto)> {
    use std::collections::HashSet;
    let graph = model
        .graph
        .as_ref()
        .ok_or_else(|| Error::format(path, "the model has no graph"))?;
    // The nodes the features depend on, walking back from them.
    let mut need: Vec<String> = features.to_vec();
    let mut enc: HashSet<usize> = HashSet::new();
    while let Some(t) = need.pop() {
        for (i, n) in graph.node.iter().enumerate() {
            if n.output.contains(&t) && enc.insert(i) {
                need.extend(n.input.iter().filter(|s| !s.is_empty()).cloned());
            }
        }
    }
    let enc_nodes: Vec<pb::NodeProto> = graph
        .node
        .iter()
        .enumerate()
        .filter(|(i, _)| enc.contains(i))
        .map(|(_, n)| n.clone())
        .collect();
    if enc_nodes
        .iter()
        .any(|n| n.input.iter().any(|i| i == "points"))
    {
        return Err(Error::format(
            path,
            format!(
                "the features ({}) depend on 'points'; they must depend on the image alone",
                meta::FEATURES
            ),
        ));
    }
    let head_nodes: Vec<pb::NodeProto> = graph
        .node
        .iter()
        .enumerate()
        .filter(|(i, _)| !enc.contains(i))
        .map(|(_, n)| n.clone())
        .collect();
    let enc_outputs: HashSet<&str> = enc_nodes
        .iter()
        .flat_map(|n| n.output.iter().map(String::as_str))
        .collect();
    if let Some(t) = head_nodes
        .iter()
        .flat_map(|n| n.input.iter())
        .find(|t| enc_outputs.contains(t.as_str()) && !features.contains(t))
    {
        return Err(Error::format(
            path,
            format!(
                "the head reads the encoder's '{t}', not only the features ({})",
                meta::FEATURES
            ),
        ));
    }
    let input = |name: &str| graph.input.iter().find(|i| i.name == name).cloned();
    let (Some(image), Some(points)) = (input("image"), input("points")) else {
        return Err(Error::format(
            path,
            "the model needs the inputs 'image' and 'points'",
        ));
    };
    // f32 tensors of unknown shape (the head's plan fixes them from the encoder's outputs).
    let features_info: Vec<pb::ValueInfoProto> = features
        .iter()
        .map(|f| pb::ValueInfoProto {
            name: f.clone(),
            r#type: Some(pb::TypeProto {
                value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                    elem_type: pb::tensor_proto::DataType::Float as i32,
                    shape: None,
                })),
                ..Default::default()
            }),
            ..Default::default()
        })
        .collect();
    let reads =
        |nodes: &[pb::NodeProto], t: &str| nodes.iter().any(|n| n.input.iter().any(|i| i == t));
    let keep_init = |nodes: &[pb::NodeProto]| -> Vec<pb::TensorProto> {
        graph
            .initializer
            .iter()
            .filter(|t| reads(nodes, &t.name))
            .cloned()
            .collect()
    };
    let mut head_inputs = features_info.clone();
    head_inputs.push(points);
    if reads(&head_nodes, "image") {
        head_inputs.push(image.clone());
    }
    let part = |nodes: Vec<pb::NodeProto>,
                inputs: Vec<pb::ValueInfoProto>,
                outputs: Vec<pb::ValueInfoProto>| {
        let mut m = model.clone();
        m.graph = Some(pb::GraphProto {
            name: graph.name.clone(),
            initializer: keep_init(&nodes),
            node: nodes,
            input: inputs,
            output: outputs,
            ..Default::default()
        });
        m
    };
    let encoder = part(enc_nodes, vec![image], features_info);
    let head = part(head_nodes, head_inputs, graph.output.clone());
    Ok((encoder, head))
}
