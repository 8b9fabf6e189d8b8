//! Writing the S³ network as a standard ONNX file (opset 13); reading one back and checking it
//! is [`crate::model::onnx`].
//!
//! The file is built from tract's own protobuf structs (`tract_onnx::pb`) and encoded with
//! prost; no ONNX exporter exists for candle, and these structs are the ONNX schema itself.

use std::collections::BTreeMap;

use prost::Message;
use tract_onnx::pb;

use super::arch::{patch_offsets, Arch, EncHead};
use crate::model::{meta, InputSpec, CONTRACT, CONTRACT_POINTS};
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

/// An initializer of `dims` holding `raw` (little-endian values of `dtype`).
fn raw_tensor(
    name: &str,
    dims: &[usize],
    dtype: pb::tensor_proto::DataType,
    raw: Vec<u8>,
) -> pb::TensorProto {
    pb::TensorProto {
        name: name.into(),
        dims: dims.iter().map(|&d| d as i64).collect(),
        data_type: dtype as i32,
        raw_data: raw,
        ..Default::default()
    }
}

fn tensor(name: &str, dims: &[usize], data: &[f32]) -> pb::TensorProto {
    let raw = data.iter().flat_map(|v| v.to_le_bytes()).collect();
    raw_tensor(name, dims, pb::tensor_proto::DataType::Float, raw)
}

fn tensor_i64(name: &str, dims: &[usize], data: &[i64]) -> pb::TensorProto {
    let raw = data.iter().flat_map(|v| v.to_le_bytes()).collect();
    raw_tensor(name, dims, pb::tensor_proto::DataType::Int64, raw)
}

fn tensor_i32(name: &str, dims: &[usize], data: &[i32]) -> pb::TensorProto {
    let raw = data.iter().flat_map(|v| v.to_le_bytes()).collect();
    raw_tensor(name, dims, pb::tensor_proto::DataType::Int32, raw)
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

/// The initializers of the network's parameter `tensors` (name, shape), each checked against
/// `weights`.
fn initializers(
    weights: &Weights,
    tensors: &[(String, Vec<usize>)],
) -> Result<Vec<pb::TensorProto>> {
    tensors
        .iter()
        .map(|(key, dims)| {
            let (shape, data) = weights
                .get(key)
                .ok_or_else(|| Error::input("model weights", format!("{key} is missing")))?;
            if shape != dims || data.len() != dims.iter().product::<usize>() {
                return Err(Error::input(
                    "model weights",
                    format!("{key} has shape {shape:?}, the network needs {dims:?}"),
                ));
            }
            Ok(tensor(key, shape, data))
        })
        .collect()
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
    let mut init = initializers(weights, &Network::Unet(*arch).tensors())?;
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
        (meta::ARCH, arch.name()),
    ];
    props.extend(input_props(spec));
    props.extend(record.iter().cloned());
    let input = vec![value_info(
        "patches",
        &[Err("N"), Ok(c), Err("P"), Err("P")],
    )];
    let output = value_info("confidence", &[Err("N"), Ok(1), Err("P"), Err("P")]);
    Ok(encode(nodes, init, input, output, props))
}

/// Adds a node to the graph being built: op, name (also its output), inputs, attributes.
type AddNode<'a> = dyn FnMut(&str, &str, &[&str], Vec<pb::AttributeProto>) -> String + 'a;

/// The image-only tensor of the points models written here ([`meta::FEATURES`]): the table
/// [F, α·ln|n|] of the padded image, [(H + P)·(W + P), k + 1].
pub const FEATURES_TENSOR: &str = "features";

/// The ONNX bytes of the points model `arch` (contract 2) with `weights` for patch side
/// `patch`. The graph (opset 13) is [`EncHead`]'s: the encoder over `image`'s colour channels
/// and the table [F, α·ln|n|] of the image padded by P/2 (`features`), then per point the
/// patch, halfway and centre rows gathered from it (the padding repeats the border, as
/// contract 1 repeats border colours), the two L1 distances and the head's sigmoid.
///
/// One function, not several: it lists the graph's nodes in graph order, each naming the
/// tensors of the nodes before it, so the order is the documentation of the graph.
pub fn points_model_bytes(
    arch: &EncHead,
    weights: &Weights,
    spec: &InputSpec,
    patch: usize,
    record: &[(&str, String)],
) -> Result<Vec<u8>> {
    if spec.channels != arch.channels() {
        return Err(Error::input(
            "model weights",
            format!(
                "{} reads the channels {}, not {}",
                arch.name(),
                arch.channels()
                    .iter()
                    .map(|c| c.name())
                    .collect::<Vec<_>>()
                    .join(","),
                spec.channel_list()
            ),
        ));
    }
    let mut init = initializers(weights, &arch.tensors())?;
    let k = arch.features;
    let pp = patch * patch;
    let half = patch / 2;
    let off = patch_offsets(patch);
    // (`head.scalars` itself is kept above as the file's record of the head, which
    // `read_weights` reads back; the nodes use these forms of it.)
    let scalars = &weights["head.scalars"].1;
    let (alpha, beta, w_r, b) = (scalars[0], scalars[1], scalars[2], scalars[3]);
    // The nearer-point term w_n·(|p − c| − δ(p))/(P/2): its |p − c| part joins w_r's, and
    // −w_n/(P/2) multiplies δ(p).
    let w_n = if arch.relative { scalars[4] } else { 0.0 };
    let rel = usize::from(arch.relative);
    init.push(tensor("head.alpha", &[], &[alpha]));
    init.push(tensor("head.beta", &[], &[beta]));
    // b + (w_r + w_n) · radius, one value per patch pixel, laid out [P², 1].
    let radius_bias: Vec<f32> = off
        .iter()
        .map(|o| b + (w_r + w_n) * ((o[0] * o[0] + o[1] * o[1]) as f32).sqrt() / half as f32)
        .collect();
    init.push(tensor("head.radius_bias", &[pp, 1], &radius_bias));
    // Row offsets of the patch pixels and the halfway pixels, laid out [P², 1].
    let col = |c: usize| off.iter().map(|o| o[c] as i32).collect::<Vec<i32>>();
    for (name, c) in [("off.x", 0), ("off.y", 1), ("mid.x", 2), ("mid.y", 3)] {
        init.push(tensor_i32(name, &[pp, 1], &col(c)));
    }
    let ints = |name: &str, v: &[i64]| tensor_i64(name, &[v.len()], v);
    let h = half as i64;
    for (name, v) in [
        ("i.0", vec![0]),
        ("i.1", vec![1]),
        ("i.2", vec![2]),
        ("i.3", vec![3]),
        ("i.4", vec![4]),
        ("pad", vec![0, 0, h, h, 0, 0, h, h]),
        ("shape.flat", vec![0, 0, -1]),
        ("shape.table", vec![-1, (k + 1 + rel) as i64]),
        ("shape.row", vec![1, -1]),
        ("shape.pn", vec![pp as i64, -1]),
        ("shape.out", vec![-1, 1, patch as i64, patch as i64]),
    ] {
        init.push(ints(name, &v));
    }
    init.push(tensor_i32("half", &[], &[half as i32]));
    init.push(tensor_i32("side", &[], &[patch as i32]));
    init.push(tensor("eps", &[], &[1e-6]));
    // The L1 sums over [F, α·ln|n|]; with the nearer-point term δ is the table's last column,
    // which `last` picks (the graph without it is recipe 6's, initializer for initializer).
    let mut ones = vec![1.0; k + 1];
    ones.resize(k + 1 + rel, 0.0);
    init.push(tensor("ones", &[k + 1 + rel, 1], &ones));
    if arch.relative {
        let mut last = vec![0.0; k + 1];
        last.push(1.0);
        init.push(tensor("last", &[k + 2, 1], &last));
        init.push(tensor("head.delta", &[], &[-w_n / half as f32]));
        init.push(tensor_i64("i.5", &[1], &[5]));
    }

    let mut nodes: Vec<pb::NodeProto> = Vec::new();
    let mut op = |op: &str, name: &str, inputs: &[&str], attrs: Vec<pb::AttributeProto>| {
        nodes.push(node(op, name, inputs, attrs));
        name.to_string()
    };
    // Indices are int32: tract runs int64 arithmetic as symbolic dimensions, ~50× slower
    // (measured).
    let cast = |to: pb::tensor_proto::DataType| vec![attr_int("to", to as i64)];
    use pb::tensor_proto::DataType::Int32;
    // The encoder, once per image: the table T = [F, α·ln|n|] of the image padded by P/2 on
    // every side by repeating its border (contract 1 repeats the border colours), one row per
    // pixel, so that a patch pixel's row is its centre's plus a fixed offset.
    op("Slice", "rgb", &["image", "i.0", "i.3", "i.1"], vec![]);
    op("Slice", "nearest", &["image", "i.3", "i.4", "i.1"], vec![]);
    let mut x = "rgb".to_string();
    for (i, c) in arch.convs().iter().enumerate() {
        let conv = op(
            "Conv",
            &format!("{}.conv", c.name),
            &[
                &x,
                &format!("{}.weight", c.name),
                &format!("{}.bias", c.name),
            ],
            vec![
                attr_ints("kernel_shape", &[3, 3]),
                attr_ints("pads", &[1, 1, 1, 1]),
                attr_ints("strides", &[1, 1]),
            ],
        );
        x = if i + 1 < arch.convs().len() {
            op("Relu", &format!("{}.relu", c.name), &[&conv], vec![])
        } else {
            conv
        };
    }
    op("Abs", "n.abs", &["nearest"], vec![]);
    op("Max", "n.pos", &["n.abs", "eps"], vec![]);
    op("Log", "n.ln", &["n.pos"], vec![]);
    op("Mul", "n.scaled", &["n.ln", "head.alpha"], vec![]);
    let mut cat = vec![x.as_str(), "n.scaled"];
    if arch.relative {
        op("Slice", "ndist", &["image", "i.4", "i.5", "i.1"], vec![]);
        cat.push("ndist");
    }
    op("Concat", "t.cat", &cat, vec![attr_int("axis", 1)]);
    op(
        "Pad",
        "t.pad",
        &["t.cat", "pad"],
        vec![attr_str("mode", "edge")],
    );
    op("Reshape", "t.flat", &["t.pad", "shape.flat"], vec![]);
    op(
        "Transpose",
        "t.t",
        &["t.flat"],
        vec![attr_ints("perm", &[0, 2, 1])],
    );
    op("Reshape", FEATURES_TENSOR, &["t.t", "shape.table"], vec![]);
    // Rows, laid out [P², N]: the gathers give [P², N, k + 1], so that the centre's row
    // broadcasts over whole blocks (tract's broadcasts along an inner axis and its reductions
    // over a short last axis were 5-10× slower than this, measured).
    op("Shape", "img.shape.d", &["image"], vec![]);
    op("Cast", "img.shape", &["img.shape.d"], cast(Int32));
    op(
        "Slice",
        "img.w",
        &["img.shape", "i.3", "i.4", "i.0"],
        vec![],
    );
    op("Add", "pad.w", &["img.w", "side"], vec![]);
    op("Cast", "pts.i", &["points"], cast(Int32));
    op("Slice", "pts.x", &["pts.i", "i.0", "i.1", "i.1"], vec![]);
    op("Slice", "pts.y", &["pts.i", "i.1", "i.2", "i.1"], vec![]);
    op("Add", "c.x", &["pts.x", "half"], vec![]);
    op("Add", "c.y", &["pts.y", "half"], vec![]);
    op("Mul", "c.row", &["c.y", "pad.w"], vec![]);
    op("Add", "c.col", &["c.row", "c.x"], vec![]);
    op("Reshape", "c.idx", &["c.col", "shape.row"], vec![]);
    for tag in ["off", "mid"] {
        op(
            "Mul",
            &format!("{tag}.row"),
            &[&format!("{tag}.y"), "pad.w"],
            vec![],
        );
        op(
            "Add",
            &format!("{tag}.d"),
            &[&format!("{tag}.row"), &format!("{tag}.x")],
            vec![],
        );
        op(
            "Add",
            &format!("{tag}.idx"),
            &[&format!("{tag}.d"), "c.idx"],
            vec![],
        );
    }
    let gather = |op: &mut AddNode, name: &str, idx: &str| {
        op(
            "Gather",
            name,
            &[FEATURES_TENSOR, idx],
            vec![attr_int("axis", 0)],
        )
    };
    gather(&mut op, "t.p", "off.idx");
    gather(&mut op, "t.m", "mid.idx");
    gather(&mut op, "t.c", "c.idx");
    // The head: σ(b + w_r·radius − ‖T(p) − T(c)‖₁ − β·‖T(m) − T(c)‖₁); the channel sum as a
    // product with ones.
    for tag in ["p", "m"] {
        op(
            "Sub",
            &format!("d.{tag}"),
            &[&format!("t.{tag}"), "t.c"],
            vec![],
        );
        op("Abs", &format!("a.{tag}"), &[&format!("d.{tag}")], vec![]);
    }
    op("Mul", "a.m.beta", &["a.m", "head.beta"], vec![]);
    op("Add", "a", &["a.p", "a.m.beta"], vec![]);
    op("MatMul", "l1", &["a", "ones"], vec![]);
    op("Reshape", "l1.pn", &["l1", "shape.pn"], vec![]);
    if arch.relative {
        // |δ(p) − δ(c)| = δ(p): the centre is a sparse point.
        op("MatMul", "dn", &["a.p", "last"], vec![]);
        op("Reshape", "dn.pn", &["dn", "shape.pn"], vec![]);
        op("Mul", "dn.w", &["dn.pn", "head.delta"], vec![]);
        op("Sub", "logit.0", &["head.radius_bias", "l1.pn"], vec![]);
        op("Add", "logit", &["logit.0", "dn.w"], vec![]);
    } else {
        op("Sub", "logit", &["head.radius_bias", "l1.pn"], vec![]);
    }
    op("Sigmoid", "head.c", &["logit"], vec![]);
    op(
        "Transpose",
        "head.np",
        &["head.c"],
        vec![attr_ints("perm", &[1, 0])],
    );
    op("Reshape", "confidence", &["head.np", "shape.out"], vec![]);

    let c = spec.channels.len() as i64;
    let mut props = vec![
        (meta::CONTRACT, CONTRACT_POINTS.to_string()),
        (meta::PATCH, patch.to_string()),
        (meta::ARCH, arch.name()),
        (meta::FEATURES, FEATURES_TENSOR.to_string()),
    ];
    props.extend(input_props(spec));
    props.extend(record.iter().cloned());
    let inputs = vec![
        value_info("image", &[Ok(1), Ok(c), Err("H"), Err("W")]),
        value_info("points", &[Err("N"), Ok(3)]),
    ];
    let output = value_info(
        "confidence",
        &[Err("N"), Ok(1), Ok(patch as i64), Ok(patch as i64)],
    );
    Ok(encode(nodes, init, inputs, output, props))
}

fn encode(
    nodes: Vec<pb::NodeProto>,
    init: Vec<pb::TensorProto>,
    input: Vec<pb::ValueInfoProto>,
    output: pb::ValueInfoProto,
    props: Vec<(&str, String)>,
) -> Vec<u8> {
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
            input,
            output: vec![output],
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
    model.encode_to_vec()
}

/// The metadata of a model's input: channels, RGB normalisation, log-ratio scale and clip.
fn input_props(spec: &InputSpec) -> [(&'static str, String); 5] {
    [
        (meta::CHANNELS, spec.channel_list()),
        (meta::RGB_MEAN, join(&spec.rgb_mean)),
        (meta::RGB_STD, join(&spec.rgb_std)),
        (meta::LOGRATIO_SCALE, spec.logratio_scale.to_string()),
        (meta::LOGRATIO_CLIP, spec.logratio_clip.to_string()),
    ]
}

fn join(v: &[f32; 3]) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

/// A network this project trains: the patch U-Net (contract 1) or the points model (2).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Network {
    Unet(Arch),
    Points(EncHead),
}

impl Network {
    pub fn name(&self) -> String {
        match self {
            Network::Unet(a) => a.name(),
            Network::Points(p) => p.name(),
        }
    }

    /// Every parameter tensor the network's file holds: name and shape.
    pub fn tensors(&self) -> Vec<(String, Vec<usize>)> {
        match self {
            Network::Unet(a) => a
                .convs()
                .iter()
                .flat_map(|c| {
                    [
                        (
                            format!("{}.weight", c.name),
                            vec![c.out_ch, c.in_ch, c.kernel, c.kernel],
                        ),
                        (format!("{}.bias", c.name), vec![c.out_ch]),
                    ]
                })
                .collect(),
            Network::Points(p) => p.tensors(),
        }
    }
}

/// The network, P, inputs and weights of a model file this project wrote (the start of a
/// fine-tuning run, `superdense train --init`). A model of another shape is refused by name:
/// only [`Arch`]'s and [`EncHead`]'s networks can be trained further here.
pub fn read_weights(
    path: &std::path::Path,
    bytes: &[u8],
) -> Result<(Network, usize, InputSpec, Weights)> {
    let proto = crate::model::onnx::decode(path, bytes)?;
    let info = crate::model::onnx::check_contract(path, &proto)?;
    let name = info.prop(meta::ARCH).unwrap_or_default();
    let net = match (&info.features, EncHead::parse(name)) {
        (Some(_), Some(p)) => Some(Network::Points(p)),
        (None, _) => Arch::parse(name, info.spec.channels.len()).map(Network::Unet),
        _ => None,
    }
    .ok_or_else(|| {
        Error::format(
            path,
            format!(
                "{} is missing or not a network this project trains (unet2-bN, enchead-kN, enchead-kN-rel)",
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
    for (key, dims) in net.tensors() {
        match weights.get(&key) {
            Some((d, _)) if *d == dims => {}
            Some((d, _)) => {
                return Err(Error::format(
                    path,
                    format!("{key} has shape {d:?}, {} needs {dims:?}", net.name()),
                ))
            }
            None => return Err(Error::format(path, format!("{key} is missing"))),
        }
    }
    Ok((net, info.patch, info.spec, weights))
}
