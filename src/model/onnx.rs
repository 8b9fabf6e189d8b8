//! Reading an ONNX file back and checking it against the contract.

use std::path::Path;

use prost::Message;
use tract_onnx::pb;

use super::{meta, Channel, InputSpec, CONTRACT};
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
    if contract != CONTRACT {
        return Err(Error::format(
            path,
            format!("model contract '{contract}', this build reads '{CONTRACT}'"),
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
                    "unknown input channel '{}' (known: r, g, b, gray, sparse_logratio, sparse_mask, radius)",
                    name.trim()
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
    let [input] = inputs.as_slice() else {
        return Err(Error::format(
            path,
            format!(
                "the model must have one input 'patches', it has {}",
                inputs.len()
            ),
        ));
    };
    let [output] = graph.output.as_slice() else {
        return Err(Error::format(
            path,
            format!(
                "the model must have one output 'confidence', it has {}",
                graph.output.len()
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
    let check = |v: &pb::ValueInfoProto, want_c: i64| -> Result<()> {
        let dims = dims_of(v).ok_or_else(|| {
            Error::format(
                path,
                format!("'{}' must be an f32 tensor with a shape", v.name),
            )
        })?;
        let ok = dims.len() == 4
            && dims[1] == Some(want_c)
            && [dims[2], dims[3]]
                .iter()
                .all(|d| d.is_none() || *d == Some(patch as i64));
        if ok {
            Ok(())
        } else {
            let shown: Vec<String> = dims
                .iter()
                .map(|d| d.map_or("?".into(), |v| v.to_string()))
                .collect();
            Err(Error::format(
                path,
                format!(
                    "'{}' has shape [{}], the contract needs [N, {want_c}, {patch}, {patch}]",
                    v.name,
                    shown.join(", ")
                ),
            ))
        }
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
    })
}
