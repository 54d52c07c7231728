//! A prepared TFLite graph ([`crate::tflite::Graph`]) as an ONNX model, so
//! that ONNX Runtime can run BlazePose too. TFLite computes in NHWC, ONNX's
//! convolutions in NCHW: every 4-D activation is kept in NCHW here, with a
//! transpose at the input, around reshapes and at 4-D outputs; weights are
//! transposed once, at conversion. Only the operators BlazePose uses are
//! converted; anything else is refused by name.

use prost::Message;
use tract_onnx::pb;
use tract_tflite::tflite::{ActivationFunctionType as Act, BuiltinOperator as Op, Padding, TensorType};

use crate::tflite::{Graph, Options, PrepareError};

fn err<T>(msg: impl Into<String>) -> Result<T, PrepareError> {
    Err(PrepareError(msg.into()))
}

const FLOAT: i32 = 1;
const INT64: i32 = 7;

fn attr_i(name: &str, v: i64) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: 2,
        i: v,
        ..Default::default()
    }
}
fn attr_ints(name: &str, v: &[i64]) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: 7,
        ints: v.to_vec(),
        ..Default::default()
    }
}
fn attr_s(name: &str, v: &str) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: 3,
        s: v.as_bytes().to_vec(),
        ..Default::default()
    }
}
fn attr_f(name: &str, v: f32) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: 1,
        f: v,
        ..Default::default()
    }
}

fn value_info(name: &str, shape: &[i32]) -> pb::ValueInfoProto {
    use pb::tensor_shape_proto::{dimension::Value, Dimension};
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: FLOAT,
                shape: Some(pb::TensorShapeProto {
                    dim: shape
                        .iter()
                        .map(|&d| Dimension {
                            value: Some(Value::DimValue(i64::from(d))),
                            ..Default::default()
                        })
                        .collect(),
                }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

struct Builder<'g> {
    g: &'g Graph,
    nodes: Vec<pb::NodeProto>,
    inits: Vec<pb::TensorProto>,
    /// Whether tensor k is held in NCHW (4-D activations).
    nchw: Vec<bool>,
    fresh: usize,
}

impl Builder<'_> {
    fn name(&self, t: i32) -> String {
        format!("t{t}")
    }
    fn tmp(&mut self, what: &str) -> String {
        self.fresh += 1;
        format!("{what}_{}", self.fresh)
    }
    fn node(&mut self, op: &str, inputs: &[&str], outputs: &[&str], attribute: Vec<pb::AttributeProto>) {
        let name = format!("n{}_{op}", self.nodes.len());
        self.nodes.push(pb::NodeProto {
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: outputs.iter().map(|s| s.to_string()).collect(),
            name,
            op_type: op.into(),
            attribute,
            ..Default::default()
        });
    }
    fn init_f32(&mut self, name: &str, dims: &[i64], data: &[f32]) {
        self.inits.push(pb::TensorProto {
            dims: dims.to_vec(),
            data_type: FLOAT,
            name: name.into(),
            raw_data: data.iter().flat_map(|v| v.to_le_bytes()).collect(),
            ..Default::default()
        });
    }
    fn init_i64(&mut self, name: &str, data: &[i64]) {
        self.inits.push(pb::TensorProto {
            dims: vec![data.len() as i64],
            data_type: INT64,
            name: name.into(),
            raw_data: data.iter().flat_map(|v| v.to_le_bytes()).collect(),
            ..Default::default()
        });
    }
    fn tensor(&self, t: i32) -> Result<&crate::tflite::Tensor, PrepareError> {
        usize::try_from(t)
            .ok()
            .and_then(|i| self.g.tensors.get(i))
            .ok_or_else(|| PrepareError(format!("no tensor {t}")))
    }
    fn f32s(&self, t: i32) -> Result<Vec<f32>, PrepareError> {
        let x = self.tensor(t)?;
        match (&x.data, x.dtype) {
            (Some(d), TensorType::FLOAT32) => Ok(d
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect()),
            _ => err(format!("tensor {:?} is not an f32 constant", x.name)),
        }
    }
    fn i32s(&self, t: i32) -> Result<Vec<i32>, PrepareError> {
        let x = self.tensor(t)?;
        match (&x.data, x.dtype) {
            (Some(d), TensorType::INT32) => Ok(d
                .chunks_exact(4)
                .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect()),
            _ => err(format!("tensor {:?} is not an i32 constant", x.name)),
        }
    }
    fn shape(&self, t: i32) -> Result<Vec<i32>, PrepareError> {
        Ok(self.tensor(t)?.shape.clone())
    }
    fn is_const(&self, t: i32) -> bool {
        self.tensor(t).is_ok_and(|x| x.data.is_some())
    }
    /// Whether activation `t` is held in NCHW (an error for a bad index).
    fn layout(&self, t: i32) -> Result<bool, PrepareError> {
        usize::try_from(t)
            .ok()
            .and_then(|i| self.nchw.get(i).copied())
            .ok_or_else(|| PrepareError(format!("no tensor {t}")))
    }

    /// The name of an activation input (constants are not expected there).
    fn act_in(&self, t: i32) -> Result<String, PrepareError> {
        if self.is_const(t) {
            return err(format!(
                "constant {:?} where an activation was expected",
                self.tensor(t)?.name
            ));
        }
        Ok(self.name(t))
    }
    /// A 4-D tensor in NHWC order (transposing it back if held in NCHW).
    fn nhwc(&mut self, t: i32) -> Result<String, PrepareError> {
        let n = self.act_in(t)?;
        if !self.layout(t)? {
            return Ok(n);
        }
        let o = self.tmp("nhwc");
        self.node("Transpose", &[&n], &[&o], vec![attr_ints("perm", &[0, 2, 3, 1])]);
        Ok(o)
    }
    /// Writes `out` (an NHWC result called `src`) into tensor `t`, in NCHW if 4-D.
    fn set_from_nhwc(&mut self, t: i32, src: &str) -> Result<(), PrepareError> {
        let name = self.name(t);
        if self.shape(t)?.len() == 4 {
            self.node("Transpose", &[src], &[&name], vec![attr_ints("perm", &[0, 3, 1, 2])]);
            self.nchw[t as usize] = true;
        } else {
            self.node("Identity", &[src], &[&name], vec![]);
        }
        Ok(())
    }
    /// A fused activation applied to `x`, written to tensor `out`.
    fn activation(&mut self, act: Act, x: &str, out: i32) -> Result<(), PrepareError> {
        let o = self.name(out);
        match act {
            Act::NONE => self.node("Identity", &[x], &[&o], vec![]),
            Act::RELU => self.node("Relu", &[x], &[&o], vec![]),
            Act::RELU6 => {
                let (lo, hi) = (self.tmp("zero"), self.tmp("six"));
                self.init_f32(&lo, &[], &[0.0]);
                self.init_f32(&hi, &[], &[6.0]);
                self.node("Clip", &[x, &lo, &hi], &[&o], vec![]);
            }
            other => return err(format!("fused activation {other:?} is not supported")),
        }
        Ok(())
    }
}

/// ONNX pads (begin, end) of TFLite's SAME / VALID along one axis.
fn pads(padding: Padding, input: i32, kernel: i32, stride: i32, dilation: i32) -> (i64, i64) {
    if padding != Padding::SAME {
        return (0, 0);
    }
    let (i, k, s, d) = (
        i64::from(input),
        i64::from(kernel),
        i64::from(stride.max(1)),
        i64::from(dilation.max(1)),
    );
    let out = (i + s - 1) / s;
    let total = ((out - 1) * s + (k - 1) * d + 1 - i).max(0);
    (total / 2, total - total / 2)
}

/// Converts a prepared graph (no f16, sparse or `DEPTH_TO_SPACE` left) to an
/// ONNX model (opset 13).
pub fn to_onnx(g: &Graph) -> Result<Vec<u8>, PrepareError> {
    let mut b = Builder {
        g,
        nodes: Vec::new(),
        inits: Vec::new(),
        nchw: vec![false; g.tensors.len()],
        fresh: 0,
    };
    let mut inputs = Vec::new();
    for &i in &g.inputs {
        let shape = b.shape(i)?;
        let outer = format!("input_{i}");
        inputs.push(value_info(&outer, &shape));
        b.set_from_nhwc(i, &outer)?;
    }
    for op in &g.operators {
        let ins = &op.inputs;
        let out = *op
            .outputs
            .first()
            .ok_or_else(|| PrepareError(format!("{:?} without output", op.code)))?;
        let input = |k: usize| {
            ins.get(k)
                .copied()
                .ok_or_else(|| PrepareError(format!("{:?} lacks input {k}", op.code)))
        };
        match (op.code, op.options) {
            (
                Op::CONV_2D,
                Options::Conv {
                    padding,
                    stride,
                    act,
                    dilation,
                },
            )
            | (
                Op::DEPTHWISE_CONV_2D,
                Options::Depthwise {
                    padding,
                    stride,
                    act,
                    dilation,
                    ..
                },
            ) => {
                let x = input(0)?;
                let xs = b.shape(x)?;
                let ws = b.shape(input(1)?)?;
                let w = b.f32s(input(1)?)?;
                let [_, kh, kw, _] = ws[..] else {
                    return err(format!("weights of shape {ws:?}"));
                };
                let [_, ih, iw, cin] = xs[..] else {
                    return err(format!("input of shape {xs:?}"));
                };
                if ws.iter().any(|&d| d <= 0) || w.len() != ws.iter().map(|&d| d as usize).product::<usize>() {
                    return err(format!("weights of shape {ws:?} hold {} values", w.len()));
                }
                let (o, kh_u, kw_u) = (ws[0] as usize, kh as usize, kw as usize);
                let (wname, group, dims, wt): (String, i64, Vec<i64>, Vec<f32>);
                if op.code == Op::CONV_2D {
                    // OHWI → OIHW.
                    let i = ws[3] as usize;
                    let mut t = vec![0f32; w.len()];
                    for oo in 0..o {
                        for y in 0..kh_u {
                            for xx in 0..kw_u {
                                for ii in 0..i {
                                    t[((oo * i + ii) * kh_u + y) * kw_u + xx] =
                                        w[((oo * kh_u + y) * kw_u + xx) * i + ii];
                                }
                            }
                        }
                    }
                    (group, dims, wt) = (1, vec![o as i64, i as i64, i64::from(kh), i64::from(kw)], t);
                } else {
                    // 1HWC → C1HW, one group per input channel.
                    let c = ws[3] as usize;
                    let mut t = vec![0f32; w.len()];
                    for y in 0..kh_u {
                        for xx in 0..kw_u {
                            for cc in 0..c {
                                t[(cc * kh_u + y) * kw_u + xx] = w[(y * kw_u + xx) * c + cc];
                            }
                        }
                    }
                    (group, dims, wt) = (i64::from(cin), vec![c as i64, 1, i64::from(kh), i64::from(kw)], t);
                }
                wname = b.tmp("w");
                b.init_f32(&wname, &dims, &wt);
                let mut conv_in = vec![b.act_in(x)?, wname];
                if let Some(&bias) = ins.get(2).filter(|&&t| t >= 0) {
                    let bn = b.tmp("bias");
                    let bv = b.f32s(bias)?;
                    b.init_f32(&bn, &[bv.len() as i64], &bv);
                    conv_in.push(bn);
                }
                let (ph, pw) = (
                    pads(padding, ih, kh, stride[1], dilation[1]),
                    pads(padding, iw, kw, stride[0], dilation[0]),
                );
                let y = b.tmp("conv");
                let refs: Vec<&str> = conv_in.iter().map(String::as_str).collect();
                b.node(
                    "Conv",
                    &refs,
                    &[&y],
                    vec![
                        attr_ints("kernel_shape", &[i64::from(kh), i64::from(kw)]),
                        attr_ints("strides", &[i64::from(stride[1]), i64::from(stride[0])]),
                        attr_ints("dilations", &[i64::from(dilation[1]), i64::from(dilation[0])]),
                        attr_ints("pads", &[ph.0, pw.0, ph.1, pw.1]),
                        attr_i("group", group),
                    ],
                );
                b.activation(act, &y, out)?;
                b.nchw[out as usize] = true;
            }
            (
                Op::MAX_POOL_2D | Op::AVERAGE_POOL_2D,
                Options::Pool {
                    padding,
                    stride,
                    filter,
                    act,
                },
            ) => {
                let x = input(0)?;
                let xs = b.shape(x)?;
                let [_, ih, iw, _] = xs[..] else {
                    return err(format!("pool input of shape {xs:?}"));
                };
                let (ph, pw) = (
                    pads(padding, ih, filter[1], stride[1], 1),
                    pads(padding, iw, filter[0], stride[0], 1),
                );
                let y = b.tmp("pool");
                let xn = b.act_in(x)?;
                let mut attrs = vec![
                    attr_ints("kernel_shape", &[i64::from(filter[1]), i64::from(filter[0])]),
                    attr_ints("strides", &[i64::from(stride[1]), i64::from(stride[0])]),
                    attr_ints("pads", &[ph.0, pw.0, ph.1, pw.1]),
                ];
                let kind = if op.code == Op::MAX_POOL_2D {
                    "MaxPool"
                } else {
                    attrs.push(attr_i("count_include_pad", 0));
                    "AveragePool"
                };
                b.node(kind, &[&xn], &[&y], attrs);
                b.activation(act, &y, out)?;
                b.nchw[out as usize] = true;
            }
            (Op::ADD, Options::Add { .. } | Options::None)
                if ins.len() == 2 && !b.is_const(ins[0]) && !b.is_const(ins[1]) =>
            {
                let act = if let Options::Add { act } = op.options {
                    act
                } else {
                    Act::NONE
                };
                let (l, r) = (ins[0], ins[1]);
                if b.layout(l)? != b.layout(r)? {
                    return err("ADD of tensors in different layouts");
                }
                let y = b.tmp("add");
                let (ln, rn) = (b.name(l), b.name(r));
                b.node("Add", &[&ln, &rn], &[&y], vec![]);
                let layout = b.layout(l)?;
                b.activation(act, &y, out)?;
                b.nchw[out as usize] = layout;
            }
            (Op::CONCATENATION, Options::Concat { axis, act }) => {
                let rank = b.shape(out)?.len() as i32;
                let axis = if axis < 0 { axis + rank } else { axis };
                let layouts: Vec<bool> = ins.iter().map(|&t| b.layout(t)).collect::<Result<_, _>>()?;
                let all_nchw = layouts.iter().all(|&l| l);
                let any_nchw = layouts.iter().any(|&l| l);
                if any_nchw && !all_nchw {
                    return err("CONCATENATION of tensors in different layouts");
                }
                let axis = if all_nchw {
                    [0, 2, 3, 1][axis as usize % 4]
                } else {
                    axis
                };
                let names: Vec<String> = ins.iter().map(|&t| b.act_in(t)).collect::<Result<_, _>>()?;
                let refs: Vec<&str> = names.iter().map(String::as_str).collect();
                let y = b.tmp("concat");
                b.node("Concat", &refs, &[&y], vec![attr_i("axis", i64::from(axis))]);
                b.activation(act, &y, out)?;
                b.nchw[out as usize] = all_nchw;
            }
            (Op::PAD, _) => {
                let x = input(0)?;
                let p = b.i32s(input(1)?)?;
                let xn = b.act_in(x)?;
                let rank = p.len() / 2;
                if p.len() != 2 * b.shape(x)?.len() || (b.layout(x)? && rank != 4) {
                    return err(format!("PAD with {} paddings for shape {:?}", p.len(), b.shape(x)?));
                }
                let order: Vec<usize> = if b.layout(x)? {
                    vec![0, 3, 1, 2]
                } else {
                    (0..rank).collect()
                };
                let mut pads: Vec<i64> = order.iter().map(|&d| i64::from(p[2 * d])).collect();
                pads.extend(order.iter().map(|&d| i64::from(p[2 * d + 1])));
                let pn = b.tmp("pads");
                b.init_i64(&pn, &pads);
                let o = b.name(out);
                b.node("Pad", &[&xn, &pn], &[&o], vec![attr_s("mode", "constant")]);
                b.nchw[out as usize] = b.layout(x)?;
            }
            (Op::RESHAPE, _) => {
                let x = b.nhwc(input(0)?)?;
                let shape: Vec<i64> = b.shape(out)?.iter().map(|&d| i64::from(d)).collect();
                let sn = b.tmp("shape");
                b.init_i64(&sn, &shape);
                let y = b.tmp("reshaped");
                b.node("Reshape", &[&x, &sn], &[&y], vec![]);
                b.set_from_nhwc(out, &y)?;
            }
            (Op::TRANSPOSE, _) => {
                let x = b.nhwc(input(0)?)?;
                let perm: Vec<i64> = b.i32s(input(1)?)?.iter().map(|&d| i64::from(d)).collect();
                let y = b.tmp("transposed");
                b.node("Transpose", &[&x], &[&y], vec![attr_ints("perm", &perm)]);
                b.set_from_nhwc(out, &y)?;
            }
            (
                Op::RESIZE_BILINEAR,
                Options::Resize {
                    align_corners,
                    half_pixel_centers,
                },
            ) => {
                let x = input(0)?;
                if !b.layout(x)? {
                    return err("RESIZE_BILINEAR of a tensor that is not 4-D");
                }
                let os = b.shape(out)?;
                if os.len() != 4 {
                    return err(format!("RESIZE_BILINEAR to shape {os:?}"));
                }
                let sizes = [os[0], os[3], os[1], os[2]].map(i64::from);
                let sn = b.tmp("sizes");
                b.init_i64(&sn, &sizes);
                let xn = b.act_in(x)?;
                let o = b.name(out);
                let mode = if align_corners {
                    "align_corners"
                } else if half_pixel_centers {
                    "half_pixel"
                } else {
                    "asymmetric"
                };
                b.node(
                    "Resize",
                    &[&xn, "", "", &sn],
                    &[&o],
                    vec![
                        attr_s("mode", "linear"),
                        attr_s("coordinate_transformation_mode", mode),
                        attr_f("cubic_coeff_a", -0.75),
                    ],
                );
                b.nchw[out as usize] = true;
            }
            (Op::LOGISTIC, _) => {
                let x = input(0)?;
                let xn = b.act_in(x)?;
                let o = b.name(out);
                b.node("Sigmoid", &[&xn], &[&o], vec![]);
                b.nchw[out as usize] = b.layout(x)?;
            }
            (code, _) => return err(format!("operator {code:?} cannot be converted to ONNX")),
        }
    }
    let mut outputs = Vec::new();
    for &o in &g.outputs {
        let outer = format!("output_{o}");
        let x = b.nhwc(o)?;
        b.node("Identity", &[&x], &[&outer], vec![]);
        outputs.push(value_info(&outer, &b.shape(o)?));
    }
    let model = pb::ModelProto {
        ir_version: 8,
        opset_import: vec![pb::OperatorSetIdProto {
            domain: String::new(),
            version: 13,
        }],
        producer_name: "deixis".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        graph: Some(pb::GraphProto {
            node: b.nodes,
            name: "main".into(),
            initializer: b.inits,
            input: inputs,
            output: outputs,
            ..Default::default()
        }),
        ..Default::default()
    };
    Ok(model.encode_to_vec())
}

/// Reads a MediaPipe TFLite file, prepares it and converts it to ONNX;
/// `outputs` keeps only those graph outputs (all when `None`).
pub fn tflite_to_onnx(bytes: &[u8], outputs: Option<&[usize]>) -> Result<Vec<u8>, PrepareError> {
    let mut g = crate::tflite::read(bytes)?;
    crate::tflite::prepare(&mut g)?;
    if let Some(keep) = outputs {
        g.retain_outputs(keep)?;
    }
    to_onnx(&g)
}

/// An ONNX model taking one `[1, 3, side, side]` image whose output
/// (`output0`, shape `dims`) is `table` whatever the image — mean(image)·0 +
/// table — for testing detector decoding end to end through a real runtime.
pub fn constant_output_model(side: i64, dims: &[i64], table: &[f32]) -> Vec<u8> {
    let to_i32 = |v: &[i64]| v.iter().map(|&d| i32::try_from(d).unwrap_or(0)).collect::<Vec<i32>>();
    let node = |op: &str, i: &[&str], o: &str, attribute: Vec<pb::AttributeProto>| pb::NodeProto {
        input: i.iter().map(|s| s.to_string()).collect(),
        output: vec![o.into()],
        op_type: op.into(),
        attribute,
        ..Default::default()
    };
    let init = |name: &str, dims: &[i64], v: &[f32]| pb::TensorProto {
        dims: dims.to_vec(),
        data_type: FLOAT,
        name: name.into(),
        raw_data: v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        ..Default::default()
    };
    let graph = pb::GraphProto {
        node: vec![
            node(
                "ReduceMean",
                &["images"],
                "m",
                vec![attr_ints("axes", &[1, 2, 3]), attr_i("keepdims", 0)],
            ),
            node("Mul", &["m", "zero"], "z", vec![]),
            node("Add", &["z", "table"], "output0", vec![]),
        ],
        name: "constant".into(),
        initializer: vec![init("zero", &[], &[0.0]), init("table", dims, table)],
        input: vec![value_info("images", &to_i32(&[1, 3, side, side]))],
        output: vec![value_info("output0", &to_i32(dims))],
        ..Default::default()
    };
    pb::ModelProto {
        ir_version: 8,
        opset_import: vec![pb::OperatorSetIdProto {
            domain: String::new(),
            version: 13,
        }],
        graph: Some(graph),
        ..Default::default()
    }
    .encode_to_vec()
}
