//! Writing the S³ network as a standard ONNX file (opset 13); reading one back and checking it
//! is [`crate::model::onnx`].
//!
//! The file is built from tract's own protobuf structs (`tract_onnx::pb`) and encoded with
//! prost; no ONNX exporter exists for candle, and these structs are the ONNX schema itself.

use std::collections::BTreeMap;

use prost::Message;
use tract_onnx::pb;

use super::arch::Arch;
use crate::model::{meta, InputSpec, CONTRACT};
use crate::{Error, Result};

/// Named parameter tensors: `<conv>.weight` (OIHW) and `<conv>.bias`.
pub type Weights = BTreeMap<String, (Vec<usize>, Vec<f32>)>;

fn attr_ints(name: &str, v: &[i64]) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: pb::attribute_proto::AttributeType::Ints as i32,
        ints: v.to_vec(),
        ..Default::default()
    }
}

fn attr_int(name: &str, v: i64) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: pb::attribute_proto::AttributeType::Int as i32,
        i: v,
        ..Default::default()
    }
}

fn attr_str(name: &str, v: &str) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: pb::attribute_proto::AttributeType::String as i32,
        s: v.as_bytes().to_vec(),
        ..Default::default()
    }
}

fn node(op: &str, name: &str, inputs: &[&str], attrs: Vec<pb::AttributeProto>) -> pb::NodeProto {
    pb::NodeProto {
        op_type: op.into(),
        name: name.into(),
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: vec![name.to_string()],
        attribute: attrs,
        ..Default::default()
    }
}

fn tensor(name: &str, dims: &[usize], data: &[f32]) -> pb::TensorProto {
    pb::TensorProto {
        name: name.into(),
        dims: dims.iter().map(|&d| d as i64).collect(),
        data_type: pb::tensor_proto::DataType::Float as i32,
        raw_data: data.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ..Default::default()
    }
}

fn value_info(name: &str, dims: &[Result<i64, &str>]) -> pb::ValueInfoProto {
    use pb::tensor_shape_proto::{dimension::Value, Dimension};
    let dim = dims
        .iter()
        .map(|d| Dimension {
            value: Some(match d {
                Ok(v) => Value::DimValue(*v),
                Err(p) => Value::DimParam(p.to_string()),
            }),
            ..Default::default()
        })
        .collect();
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: pb::tensor_proto::DataType::Float as i32,
                shape: Some(pb::TensorShapeProto { dim }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// The ONNX bytes of `arch` with `weights`. `record` is the training record, added to the
/// contract keys in `metadata_props`.
pub fn model_bytes(
    arch: &Arch,
    weights: &Weights,
    spec: &InputSpec,
    patch: usize,
    record: &[(&str, String)],
) -> Result<Vec<u8>> {
    let mut nodes = Vec::new();
    let mut init = Vec::new();
    for c in arch.convs() {
        for (suffix, dims) in [
            ("weight", vec![c.out_ch, c.in_ch, c.kernel, c.kernel]),
            ("bias", vec![c.out_ch]),
        ] {
            let key = format!("{}.{suffix}", c.name);
            let (shape, data) = weights
                .get(&key)
                .ok_or_else(|| Error::input("model weights", format!("{key} is missing")))?;
            if *shape != dims || data.len() != dims.iter().product::<usize>() {
                return Err(Error::input(
                    "model weights",
                    format!("{key} has shape {shape:?}, the network needs {dims:?}"),
                ));
            }
            init.push(tensor(&key, shape, data));
        }
    }
    init.push(tensor("up.scales", &[4], &[1.0, 1.0, 2.0, 2.0]));
    let conv = |nodes: &mut Vec<pb::NodeProto>, name: &'static str, x: &str, k: usize| {
        let p = (k / 2) as i64;
        nodes.push(node(
            "Conv",
            &format!("{name}.conv"),
            &[x, &format!("{name}.weight"), &format!("{name}.bias")],
            vec![
                attr_ints("kernel_shape", &[k as i64, k as i64]),
                attr_ints("pads", &[p, p, p, p]),
                attr_ints("strides", &[1, 1]),
            ],
        ));
        format!("{name}.conv")
    };
    let relu = |nodes: &mut Vec<pb::NodeProto>, x: String| {
        let name = format!("{x}.relu");
        nodes.push(node("Relu", &name, &[&x], vec![]));
        name
    };
    let pool = |nodes: &mut Vec<pb::NodeProto>, x: &str, name: &str| {
        nodes.push(node(
            "MaxPool",
            name,
            &[x],
            vec![
                attr_ints("kernel_shape", &[2, 2]),
                attr_ints("strides", &[2, 2]),
            ],
        ));
        name.to_string()
    };
    let up = |nodes: &mut Vec<pb::NodeProto>, x: &str, name: &str| {
        nodes.push(node(
            "Resize",
            name,
            &[x, "", "up.scales"],
            vec![
                attr_str("mode", "nearest"),
                attr_str("coordinate_transformation_mode", "asymmetric"),
                attr_str("nearest_mode", "floor"),
            ],
        ));
        name.to_string()
    };
    let cat = |nodes: &mut Vec<pb::NodeProto>, a: &str, b: &str, name: &str| {
        nodes.push(node("Concat", name, &[a, b], vec![attr_int("axis", 1)]));
        name.to_string()
    };
    let k3 = 3;
    let x = conv(&mut nodes, "enc0a", "patches", k3);
    let x = relu(&mut nodes, x);
    let x = conv(&mut nodes, "enc0b", &x, k3);
    let e0 = relu(&mut nodes, x);
    let x = pool(&mut nodes, &e0, "pool1");
    let x = conv(&mut nodes, "enc1a", &x, k3);
    let x = relu(&mut nodes, x);
    let x = conv(&mut nodes, "enc1b", &x, k3);
    let e1 = relu(&mut nodes, x);
    let x = pool(&mut nodes, &e1, "pool2");
    let x = conv(&mut nodes, "mid", &x, k3);
    let x = relu(&mut nodes, x);
    let x = up(&mut nodes, &x, "up1");
    let x = cat(&mut nodes, &x, &e1, "cat1");
    let x = conv(&mut nodes, "dec1", &x, k3);
    let x = relu(&mut nodes, x);
    let x = up(&mut nodes, &x, "up0");
    let x = cat(&mut nodes, &x, &e0, "cat0");
    let x = conv(&mut nodes, "dec0", &x, k3);
    let x = relu(&mut nodes, x);
    let x = conv(&mut nodes, "head", &x, 1);
    let mut last = node("Sigmoid", "confidence", &[&x], vec![]);
    last.output = vec!["confidence".into()];
    nodes.push(last);

    let c = spec.channels.len() as i64;
    let mut props = vec![
        (meta::CONTRACT, CONTRACT.to_string()),
        (meta::PATCH, patch.to_string()),
        (meta::PATCH_MULTIPLE, "4".to_string()),
        (meta::CHANNELS, spec.channel_list()),
        (meta::RGB_MEAN, join(&spec.rgb_mean)),
        (meta::RGB_STD, join(&spec.rgb_std)),
        (meta::LOGRATIO_SCALE, spec.logratio_scale.to_string()),
        (meta::LOGRATIO_CLIP, spec.logratio_clip.to_string()),
        (meta::ARCH, arch.name()),
    ];
    props.extend(record.iter().cloned());
    let model = pb::ModelProto {
        ir_version: 8,
        opset_import: vec![pb::OperatorSetIdProto {
            domain: String::new(),
            version: 13,
        }],
        producer_name: "superdense".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        graph: Some(pb::GraphProto {
            name: "s3".into(),
            node: nodes,
            initializer: init,
            input: vec![value_info(
                "patches",
                &[Err("N"), Ok(c), Err("P"), Err("P")],
            )],
            output: vec![value_info(
                "confidence",
                &[Err("N"), Ok(1), Err("P"), Err("P")],
            )],
            ..Default::default()
        }),
        metadata_props: props
            .into_iter()
            .map(|(k, v)| pb::StringStringEntryProto {
                key: k.to_string(),
                value: v,
            })
            .collect(),
        ..Default::default()
    };
    Ok(model.encode_to_vec())
}

fn join(v: &[f32; 3]) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

/// The network size, P, inputs and weights of a model file this project wrote (the start of a
/// fine-tuning run, `superdense train --init`). A model of another shape is refused by name:
/// only [`Arch`]'s networks can be trained further here.
pub fn read_weights(
    path: &std::path::Path,
    bytes: &[u8],
) -> Result<(Arch, usize, InputSpec, Weights)> {
    let proto = crate::model::onnx::decode(path, bytes)?;
    let info = crate::model::onnx::check_contract(path, &proto)?;
    let arch = info
        .prop(meta::ARCH)
        .and_then(|a| Arch::parse(a, info.spec.channels.len()))
        .ok_or_else(|| {
            Error::format(
                path,
                format!(
                    "{} is missing or not a network this project trains (unet2-bN)",
                    meta::ARCH
                ),
            )
        })?;
    let graph = proto
        .graph
        .as_ref()
        .ok_or_else(|| Error::format(path, "the model has no graph"))?;
    let mut weights = Weights::new();
    for t in &graph.initializer {
        if t.data_type != pb::tensor_proto::DataType::Float as i32 {
            continue;
        }
        let data: Vec<f32> = if !t.float_data.is_empty() {
            t.float_data.clone()
        } else {
            t.raw_data
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect()
        };
        let dims: Vec<usize> = t.dims.iter().map(|&d| d.max(0) as usize).collect();
        if data.len() != dims.iter().product::<usize>() {
            return Err(Error::format(
                path,
                format!(
                    "tensor {} holds {} values for shape {dims:?}",
                    t.name,
                    data.len()
                ),
            ));
        }
        weights.insert(t.name.clone(), (dims, data));
    }
    for c in arch.convs() {
        let want = [
            (
                format!("{}.weight", c.name),
                vec![c.out_ch, c.in_ch, c.kernel, c.kernel],
            ),
            (format!("{}.bias", c.name), vec![c.out_ch]),
        ];
        for (key, dims) in want {
            match weights.get(&key) {
                Some((d, _)) if *d == dims => {}
                Some((d, _)) => {
                    return Err(Error::format(
                        path,
                        format!("{key} has shape {d:?}, {} needs {dims:?}", arch.name()),
                    ))
                }
                None => return Err(Error::format(path, format!("{key} is missing"))),
            }
        }
    }
    Ok((arch, info.patch, info.spec, weights))
}
