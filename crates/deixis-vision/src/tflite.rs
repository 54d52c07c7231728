//! Preparing TensorFlow Lite models for tract: MediaPipe ships BlazePose with
//! its weights stored as f16 constants behind `DEQUANTIZE` ops, some of them
//! sparse behind `DENSIFY` ops, and the detector upsamples with
//! `DEPTH_TO_SPACE`. tract reads none of these, so we read the flatbuffer into
//! a small graph, fold the constant ops into dense f32 weights, express
//! `DEPTH_TO_SPACE` as reshape → transpose → reshape, and write the flatbuffer
//! again. Everything happens in memory when a model loads (a few tens of
//! milliseconds); the files on disk stay as the registry shipped them.

use tract_tflite::tflite as fb;
use tract_tflite::tflite::{BuiltinOperator as Op, TensorType};

/// A failure to read or prepare a model file.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct PrepareError(pub String);

fn err<T>(msg: impl Into<String>) -> Result<T, PrepareError> {
    Err(PrepareError(msg.into()))
}

/// A TFLite sparse tensor's layout (the `SparsityParameters` table).
#[derive(Debug, Clone, PartialEq)]
pub struct Sparsity {
    /// Order in which the (original and block) dimensions are stored.
    pub traversal_order: Vec<usize>,
    /// The original dimension each block dimension splits.
    pub block_map: Vec<usize>,
    /// One entry per traversed dimension.
    pub dims: Vec<DimMeta>,
}

/// One traversed dimension: dense of a size, or compressed (CSR).
#[derive(Debug, Clone, PartialEq)]
pub enum DimMeta {
    /// Every index `0..size` is stored.
    Dense(usize),
    /// Compressed sparse row: for the parent position `p`, the stored indices
    /// are `indices[segments[p]..segments[p + 1]]`.
    Csr {
        /// Segment boundaries, one more than parent positions.
        segments: Vec<usize>,
        /// Indices along this dimension.
        indices: Vec<usize>,
    },
}

/// A tensor of the graph; `data` is set for constants.
#[derive(Debug, Clone)]
pub struct Tensor {
    /// Name in the file.
    pub name: String,
    /// Shape.
    pub shape: Vec<i32>,
    /// Element type.
    pub dtype: TensorType,
    /// Constant contents, little-endian, if any.
    pub data: Option<Vec<u8>>,
    /// Sparse layout of a constant, if any.
    pub sparsity: Option<Sparsity>,
}

/// The builtin options of the operators BlazePose uses (all scalars); the
/// fields are those of the TFLite schema's tables of the same names.
#[allow(missing_docs)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Options {
    /// No options table.
    None,
    /// `AddOptions`.
    Add { act: fb::ActivationFunctionType },
    /// `ConcatenationOptions`.
    Concat { axis: i32, act: fb::ActivationFunctionType },
    /// `Conv2DOptions`.
    Conv {
        padding: fb::Padding,
        stride: [i32; 2],
        act: fb::ActivationFunctionType,
        dilation: [i32; 2],
    },
    /// `DepthwiseConv2DOptions`.
    Depthwise {
        padding: fb::Padding,
        stride: [i32; 2],
        multiplier: i32,
        act: fb::ActivationFunctionType,
        dilation: [i32; 2],
    },
    /// `PadOptions` (empty).
    Pad,
    /// `ResizeBilinearOptions`.
    Resize {
        align_corners: bool,
        half_pixel_centers: bool,
    },
    /// `Pool2DOptions`.
    Pool {
        padding: fb::Padding,
        stride: [i32; 2],
        filter: [i32; 2],
        act: fb::ActivationFunctionType,
    },
    /// `DepthToSpaceOptions`.
    DepthToSpace { block: i32 },
}

/// An operator: its builtin code, tensor indices and options.
#[derive(Debug, Clone)]
pub struct Operator {
    /// Builtin code.
    pub code: Op,
    /// Input tensors (−1: optional input absent).
    pub inputs: Vec<i32>,
    /// Output tensors.
    pub outputs: Vec<i32>,
    /// Options.
    pub options: Options,
}

/// The first subgraph of a model file, as plain data.
#[derive(Debug, Clone)]
pub struct Graph {
    /// Tensors.
    pub tensors: Vec<Tensor>,
    /// Operators in execution order.
    pub operators: Vec<Operator>,
    /// Graph inputs.
    pub inputs: Vec<i32>,
    /// Graph outputs.
    pub outputs: Vec<i32>,
}

fn index(i: i32, n: usize, what: &str) -> Result<usize, PrepareError> {
    usize::try_from(i)
        .ok()
        .filter(|&u| u < n)
        .ok_or_else(|| PrepareError(format!("{what} {i} out of range (0..{n})")))
}

fn read_options(op: &fb::Operator<'_>) -> Result<Options, PrepareError> {
    use fb::BuiltinOptions as B;
    let missing = || {
        PrepareError(format!(
            "operator options {:?} announced but absent",
            op.builtin_options_type()
        ))
    };
    Ok(match op.builtin_options_type() {
        B::NONE => Options::None,
        B::AddOptions => {
            let o = op.builtin_options_as_add_options().ok_or_else(missing)?;
            Options::Add {
                act: o.fused_activation_function(),
            }
        }
        B::ConcatenationOptions => {
            let o = op.builtin_options_as_concatenation_options().ok_or_else(missing)?;
            Options::Concat {
                axis: o.axis(),
                act: o.fused_activation_function(),
            }
        }
        B::Conv2DOptions => {
            let o = op.builtin_options_as_conv_2_doptions().ok_or_else(missing)?;
            Options::Conv {
                padding: o.padding(),
                stride: [o.stride_w(), o.stride_h()],
                act: o.fused_activation_function(),
                dilation: [o.dilation_w_factor(), o.dilation_h_factor()],
            }
        }
        B::DepthwiseConv2DOptions => {
            let o = op.builtin_options_as_depthwise_conv_2_doptions().ok_or_else(missing)?;
            Options::Depthwise {
                padding: o.padding(),
                stride: [o.stride_w(), o.stride_h()],
                multiplier: o.depth_multiplier(),
                act: o.fused_activation_function(),
                dilation: [o.dilation_w_factor(), o.dilation_h_factor()],
            }
        }
        B::PadOptions => Options::Pad,
        B::ResizeBilinearOptions => {
            let o = op.builtin_options_as_resize_bilinear_options().ok_or_else(missing)?;
            Options::Resize {
                align_corners: o.align_corners(),
                half_pixel_centers: o.half_pixel_centers(),
            }
        }
        B::Pool2DOptions => {
            let o = op.builtin_options_as_pool_2_doptions().ok_or_else(missing)?;
            Options::Pool {
                padding: o.padding(),
                stride: [o.stride_w(), o.stride_h()],
                filter: [o.filter_width(), o.filter_height()],
                act: o.fused_activation_function(),
            }
        }
        B::DepthToSpaceOptions => {
            let o = op.builtin_options_as_depth_to_space_options().ok_or_else(missing)?;
            Options::DepthToSpace { block: o.block_size() }
        }
        other => return err(format!("operator options {other:?} are not supported")),
    })
}

fn to_usizes(v: impl Iterator<Item = i64>, what: &str) -> Result<Vec<usize>, PrepareError> {
    v.map(|x| usize::try_from(x).map_err(|_| PrepareError(format!("negative {what} {x}"))))
        .collect()
}

fn index_vector(
    ty: fb::SparseIndexVector,
    i32s: Option<fb::Int32Vector<'_>>,
    u16s: Option<fb::Uint16Vector<'_>>,
    u8s: Option<fb::Uint8Vector<'_>>,
    what: &str,
) -> Result<Vec<usize>, PrepareError> {
    let none = || PrepareError(format!("sparse {what} missing"));
    match ty {
        fb::SparseIndexVector::Int32Vector => {
            let v = i32s.and_then(|v| v.values()).ok_or_else(none)?;
            to_usizes(v.iter().map(i64::from), what)
        }
        fb::SparseIndexVector::Uint16Vector => {
            let v = u16s.and_then(|v| v.values()).ok_or_else(none)?;
            Ok(v.iter().map(usize::from).collect())
        }
        fb::SparseIndexVector::Uint8Vector => {
            let v = u8s.and_then(|v| v.values()).ok_or_else(none)?;
            Ok(v.iter().map(usize::from).collect())
        }
        other => err(format!("sparse {what} of type {other:?}")),
    }
}

fn read_sparsity(s: fb::SparsityParameters<'_>) -> Result<Sparsity, PrepareError> {
    let traversal_order = to_usizes(
        s.traversal_order()
            .map(|v| v.iter().map(i64::from).collect::<Vec<_>>())
            .unwrap_or_default()
            .into_iter(),
        "traversal order",
    )?;
    let block_map = to_usizes(
        s.block_map()
            .map(|v| v.iter().map(i64::from).collect::<Vec<_>>())
            .unwrap_or_default()
            .into_iter(),
        "block map",
    )?;
    let mut dims = Vec::new();
    for d in s.dim_metadata().into_iter().flatten() {
        dims.push(match d.format() {
            fb::DimensionType::DENSE => {
                DimMeta::Dense(usize::try_from(d.dense_size()).map_err(|_| PrepareError("negative dense size".into()))?)
            }
            fb::DimensionType::SPARSE_CSR => DimMeta::Csr {
                segments: index_vector(
                    d.array_segments_type(),
                    d.array_segments_as_int_32_vector(),
                    d.array_segments_as_uint_16_vector(),
                    d.array_segments_as_uint_8_vector(),
                    "segments",
                )?,
                indices: index_vector(
                    d.array_indices_type(),
                    d.array_indices_as_int_32_vector(),
                    d.array_indices_as_uint_16_vector(),
                    d.array_indices_as_uint_8_vector(),
                    "indices",
                )?,
            },
            other => return err(format!("sparse dimension type {other:?}")),
        });
    }
    Ok(Sparsity {
        traversal_order,
        block_map,
        dims,
    })
}

/// Reads the first subgraph of a TFLite flatbuffer.
pub fn read(bytes: &[u8]) -> Result<Graph, PrepareError> {
    let model = fb::root_as_model(bytes).map_err(|e| PrepareError(format!("not a TensorFlow Lite model: {e}")))?;
    let codes = model
        .operator_codes()
        .ok_or_else(|| PrepareError("model has no operator codes".into()))?;
    let buffers = model
        .buffers()
        .ok_or_else(|| PrepareError("model has no buffers".into()))?;
    let sg = model
        .subgraphs()
        .and_then(|s| (!s.is_empty()).then(|| s.get(0)))
        .ok_or_else(|| PrepareError("model has no subgraph".into()))?;
    let mut tensors = Vec::new();
    for t in sg.tensors().into_iter().flatten() {
        if t.quantization().and_then(|q| q.scale()).is_some_and(|s| !s.is_empty()) {
            return err(format!(
                "tensor {:?} is quantized; only float models are supported",
                t.name().unwrap_or("")
            ));
        }
        let b = t.buffer() as usize;
        if b >= buffers.len() {
            return err(format!(
                "tensor {:?} names buffer {b} of {}",
                t.name().unwrap_or(""),
                buffers.len()
            ));
        }
        let data = buffers
            .get(b)
            .data()
            .map(|d| d.bytes().to_vec())
            .filter(|d| !d.is_empty());
        tensors.push(Tensor {
            name: t.name().unwrap_or("").to_string(),
            shape: t.shape().map(|s| s.iter().collect()).unwrap_or_default(),
            dtype: t.type_(),
            data,
            sparsity: t.sparsity().map(read_sparsity).transpose()?,
        });
    }
    let n = tensors.len();
    let check = |v: Vec<i32>, what: &str, optional: bool| -> Result<Vec<i32>, PrepareError> {
        for &i in &v {
            if !(optional && i == -1) {
                index(i, n, what)?;
            }
        }
        Ok(v)
    };
    let mut operators = Vec::new();
    for op in sg.operators().into_iter().flatten() {
        let ci = op.opcode_index() as usize;
        if ci >= codes.len() {
            return err(format!("operator names opcode {ci} of {}", codes.len()));
        }
        let c = codes.get(ci);
        // Files before schema 3a keep the code in the deprecated i8 field.
        let code = if c.builtin_code().0 == 0 && c.deprecated_builtin_code() != 0 {
            Op(i32::from(c.deprecated_builtin_code()))
        } else {
            c.builtin_code()
        };
        operators.push(Operator {
            code,
            inputs: check(
                op.inputs().map(|v| v.iter().collect()).unwrap_or_default(),
                "operator input",
                true,
            )?,
            outputs: check(
                op.outputs().map(|v| v.iter().collect()).unwrap_or_default(),
                "operator output",
                false,
            )?,
            options: read_options(&op)?,
        });
    }
    Ok(Graph {
        tensors,
        operators,
        inputs: check(
            sg.inputs().map(|v| v.iter().collect()).unwrap_or_default(),
            "graph input",
            false,
        )?,
        outputs: check(
            sg.outputs().map(|v| v.iter().collect()).unwrap_or_default(),
            "graph output",
            false,
        )?,
    })
}

/// IEEE 754 half to single precision (exact).
pub fn f16_to_f32(h: u16) -> f32 {
    let sign = u32::from(h >> 15) << 31;
    let exp = u32::from((h >> 10) & 0x1f);
    let man = u32::from(h & 0x3ff);
    let bits = match (exp, man) {
        (0, 0) => sign,
        (0, m) => {
            // Subnormal: normalise.
            let shift = m.leading_zeros() - 21; // bits above the 10-bit field
            let m = (m << shift) & 0x3ff;
            sign | ((127 - 15 + 1 - shift) << 23) | (m << 13)
        }
        (0x1f, m) => sign | 0x7f80_0000 | (m << 13),
        (e, m) => sign | ((e + 127 - 15) << 23) | (m << 13),
    };
    f32::from_bits(bits)
}

fn element_size(t: TensorType) -> Option<usize> {
    match t {
        TensorType::FLOAT32 | TensorType::INT32 => Some(4),
        TensorType::FLOAT16 | TensorType::INT16 => Some(2),
        TensorType::INT8 | TensorType::UINT8 | TensorType::BOOL => Some(1),
        TensorType::INT64 | TensorType::FLOAT64 => Some(8),
        _ => None,
    }
}

fn element_count(shape: &[i32]) -> Result<usize, PrepareError> {
    shape.iter().try_fold(1usize, |acc, &d| {
        usize::try_from(d)
            .ok()
            .and_then(|d| acc.checked_mul(d))
            .ok_or_else(|| PrepareError(format!("bad shape {shape:?}")))
    })
}

/// Expands a sparse constant to its dense form (row-major in `shape`),
/// following TFLite's format converter: traversed dimensions in
/// `traversal_order`, the last `block_map.len()` of them blocks of the
/// dimensions `block_map` names.
pub fn densify(values: &[u8], elem: usize, shape: &[i32], s: &Sparsity) -> Result<Vec<u8>, PrepareError> {
    let rank = shape.len();
    let n = s.traversal_order.len();
    if s.dims.len() != n || n != rank + s.block_map.len() || s.traversal_order.iter().any(|&d| d >= n) {
        return err("inconsistent sparsity parameters");
    }
    if s.block_map.iter().any(|&d| d >= rank) {
        return err("sparse block map names a dimension beyond the rank");
    }
    let dims: Vec<usize> = shape.iter().map(|&d| usize::try_from(d).unwrap_or(0)).collect();
    let total = element_count(shape)?;
    let mut block = vec![1usize; rank];
    for (k, &d) in s.block_map.iter().enumerate() {
        match s.dims.get(
            s.traversal_order
                .iter()
                .position(|&t| t == rank + k)
                .unwrap_or(usize::MAX),
        ) {
            Some(DimMeta::Dense(size)) if *size > 0 => block[d] = *size,
            _ => return err("a sparse block dimension must be dense"),
        }
    }
    let mut d = Densifier {
        s,
        dims: &dims,
        block: &block,
        values,
        elem,
        out: vec![0u8; total * elem],
        coords: vec![0; n],
    };
    d.walk(0, 0)?;
    Ok(d.out)
}

/// The state of [`densify`]'s depth-first walk over the traversed dimensions.
struct Densifier<'a> {
    s: &'a Sparsity,
    dims: &'a [usize],
    block: &'a [usize],
    values: &'a [u8],
    elem: usize,
    out: Vec<u8>,
    coords: Vec<usize>,
}

impl Densifier<'_> {
    fn level_of(&self, dim: usize) -> usize {
        self.s.traversal_order.iter().position(|&t| t == dim).unwrap_or(0)
    }

    /// At `level` with the parent's storage position `parent`.
    fn walk(&mut self, level: usize, parent: usize) -> Result<(), PrepareError> {
        let s = self.s;
        let rank = self.dims.len();
        if level == s.traversal_order.len() {
            let mut lin = 0usize;
            for d in 0..rank {
                let mut c = self.coords[self.level_of(d)];
                if let Some(k) = s.block_map.iter().position(|&b| b == d) {
                    c = c * self.block[d] + self.coords[self.level_of(rank + k)];
                }
                if c >= self.dims[d] {
                    return err("sparse index beyond the tensor's shape");
                }
                lin = lin * self.dims[d] + c;
            }
            let e = self.elem;
            let src = self
                .values
                .get(parent * e..(parent + 1) * e)
                .ok_or_else(|| PrepareError("sparse values too short".into()))?;
            self.out[lin * e..(lin + 1) * e].copy_from_slice(src);
            return Ok(());
        }
        match &s.dims[level] {
            DimMeta::Dense(size) => {
                for j in 0..*size {
                    self.coords[level] = j;
                    self.walk(level + 1, parent * size + j)?;
                }
            }
            DimMeta::Csr { segments, indices } => {
                let (a, b) = match (segments.get(parent), segments.get(parent + 1)) {
                    (Some(&a), Some(&b)) if a <= b && b <= indices.len() => (a, b),
                    _ => return err("sparse segments out of range"),
                };
                for (k, &idx) in indices.iter().enumerate().take(b).skip(a) {
                    self.coords[level] = idx;
                    self.walk(level + 1, k)?;
                }
            }
        }
        Ok(())
    }
}

/// Folds `DENSIFY` and f16 `DEQUANTIZE` of constants into f32 constants and
/// rewrites `DEPTH_TO_SPACE`. Returns how many operators were folded.
pub fn prepare(g: &mut Graph) -> Result<usize, PrepareError> {
    let mut kept = Vec::with_capacity(g.operators.len());
    let mut folded = 0;
    let ops = std::mem::take(&mut g.operators);
    for op in ops {
        let konst_in = op
            .inputs
            .first()
            .and_then(|&i| usize::try_from(i).ok())
            .filter(|&i| g.tensors[i].data.is_some());
        match (op.code, konst_in, op.outputs.as_slice()) {
            (Op::DENSIFY, Some(i), &[o]) => {
                let t = &g.tensors[i];
                let elem = element_size(t.dtype).ok_or_else(|| PrepareError(format!("DENSIFY of {:?}", t.dtype)))?;
                let sp = t
                    .sparsity
                    .as_ref()
                    .ok_or_else(|| PrepareError(format!("DENSIFY input {:?} is not sparse", t.name)))?;
                let dense = densify(t.data.as_deref().unwrap_or(&[]), elem, &t.shape, sp)?;
                let dtype = t.dtype;
                let out = &mut g.tensors[o as usize];
                out.data = Some(dense);
                out.dtype = dtype;
                folded += 1;
            }
            (Op::DEQUANTIZE, Some(i), &[o]) if g.tensors[i].dtype == TensorType::FLOAT16 => {
                let t = &g.tensors[i];
                if t.sparsity.is_some() {
                    return err(format!("DEQUANTIZE of sparse {:?}", t.name));
                }
                let raw = t.data.as_deref().unwrap_or(&[]);
                if raw.len() != element_count(&t.shape)? * 2 {
                    return err(format!(
                        "f16 tensor {:?} has {} bytes for shape {:?}",
                        t.name,
                        raw.len(),
                        t.shape
                    ));
                }
                let data: Vec<u8> = raw
                    .chunks_exact(2)
                    .flat_map(|c| f16_to_f32(u16::from_le_bytes([c[0], c[1]])).to_le_bytes())
                    .collect();
                let out = &mut g.tensors[o as usize];
                out.data = Some(data);
                out.dtype = TensorType::FLOAT32;
                folded += 1;
            }
            (Op::DEPTH_TO_SPACE, None, &[o]) => {
                let Options::DepthToSpace { block: b } = op.options else {
                    return err("DEPTH_TO_SPACE without its options");
                };
                let i = *op
                    .inputs
                    .first()
                    .ok_or_else(|| PrepareError("DEPTH_TO_SPACE without input".into()))?;
                let shape = g.tensors.get(i as usize).map(|t| t.shape.clone()).unwrap_or_default();
                let [n, h, w, c] = shape[..] else {
                    return err(format!("DEPTH_TO_SPACE of shape {shape:?}"));
                };
                let (Some(bb), Some(hb), Some(wb)) = (b.checked_mul(b), h.checked_mul(b), w.checked_mul(b)) else {
                    return err(format!("DEPTH_TO_SPACE block {b} overflows"));
                };
                if b <= 0 || c % bb != 0 {
                    return err(format!("DEPTH_TO_SPACE block {b} for {c} channels"));
                }
                let c2 = c / bb;
                let dtype = g.tensors[o as usize].dtype;
                let name = g.tensors[o as usize].name.clone();
                let add = |g: &mut Graph, suffix: &str, shape: Vec<i32>, dtype, data: Option<Vec<i32>>| {
                    g.tensors.push(Tensor {
                        name: format!("{name}/{suffix}"),
                        shape,
                        dtype,
                        data: data.map(|d| d.iter().flat_map(|v| v.to_le_bytes()).collect()),
                        sparsity: None,
                    });
                    (g.tensors.len() - 1) as i32
                };
                let s6 = add(g, "shape6", vec![6], TensorType::INT32, Some(vec![n, h, w, b, b, c2]));
                let t6 = add(g, "split", vec![n, h, w, b, b, c2], dtype, None);
                let perm = add(g, "perm", vec![6], TensorType::INT32, Some(vec![0, 1, 3, 2, 4, 5]));
                let p6 = add(g, "interleaved", vec![n, h, b, w, b, c2], dtype, None);
                let s4 = add(g, "shape4", vec![4], TensorType::INT32, Some(vec![n, hb, wb, c2]));
                kept.push(Operator {
                    code: Op::RESHAPE,
                    inputs: vec![i, s6],
                    outputs: vec![t6],
                    options: Options::None,
                });
                kept.push(Operator {
                    code: Op::TRANSPOSE,
                    inputs: vec![t6, perm],
                    outputs: vec![p6],
                    options: Options::None,
                });
                kept.push(Operator {
                    code: Op::RESHAPE,
                    inputs: vec![p6, s4],
                    outputs: vec![o],
                    options: Options::None,
                });
                folded += 1;
            }
            _ => kept.push(op),
        }
    }
    g.operators = kept;
    Ok(folded)
}

impl Graph {
    /// Keeps only the graph outputs at `keep` (in that order) and drops every
    /// operator that no longer leads to one, so that a runtime computes only
    /// what is used (BlazePose's segmentation mask, say).
    pub fn retain_outputs(&mut self, keep: &[usize]) -> Result<(), PrepareError> {
        let outs: Vec<i32> = keep
            .iter()
            .map(|&k| {
                self.outputs
                    .get(k)
                    .copied()
                    .ok_or_else(|| PrepareError(format!("no graph output {k}")))
            })
            .collect::<Result<_, _>>()?;
        let mut needed = vec![false; self.tensors.len()];
        for &o in &outs {
            needed[o as usize] = true;
        }
        let mut live = vec![false; self.operators.len()];
        for (k, op) in self.operators.iter().enumerate().rev() {
            if op.outputs.iter().any(|&o| usize::try_from(o).is_ok_and(|o| needed[o])) {
                live[k] = true;
                for &i in &op.inputs {
                    if let Ok(i) = usize::try_from(i) {
                        needed[i] = true;
                    }
                }
            }
        }
        let mut k = 0;
        self.operators.retain(|_| {
            k += 1;
            live[k - 1]
        });
        self.outputs = outs;
        Ok(())
    }
}

/// Writes the graph as a TFLite flatbuffer (one subgraph, no metadata).
pub fn write(g: &Graph) -> Vec<u8> {
    use flatbuffers::{FlatBufferBuilder, WIPOffset};
    let mut b = FlatBufferBuilder::with_capacity(1 << 20);
    // Only constants still used by an operator keep their data.
    let mut used = vec![false; g.tensors.len()];
    for op in &g.operators {
        for &i in &op.inputs {
            if let Ok(i) = usize::try_from(i) {
                used[i] = true;
            }
        }
    }
    let mut buffers = vec![fb::Buffer::create(&mut b, &fb::BufferArgs { data: None })];
    let mut tensors = Vec::with_capacity(g.tensors.len());
    for (k, t) in g.tensors.iter().enumerate() {
        let mut buffer = 0;
        if let (Some(d), true) = (&t.data, used[k]) {
            let data = b.create_vector(d);
            buffers.push(fb::Buffer::create(&mut b, &fb::BufferArgs { data: Some(data) }));
            buffer = (buffers.len() - 1) as u32;
        }
        let shape = b.create_vector(&t.shape);
        let name = b.create_string(&t.name);
        tensors.push(fb::Tensor::create(
            &mut b,
            &fb::TensorArgs {
                shape: Some(shape),
                type_: t.dtype,
                buffer,
                name: Some(name),
                has_rank: true,
                ..Default::default()
            },
        ));
    }
    let mut codes: Vec<Op> = Vec::new();
    let mut operators = Vec::with_capacity(g.operators.len());
    for op in &g.operators {
        let ci = codes.iter().position(|&c| c == op.code).unwrap_or_else(|| {
            codes.push(op.code);
            codes.len() - 1
        });
        use fb::BuiltinOptions as B;
        let (ty, opts): (B, Option<WIPOffset<flatbuffers::UnionWIPOffset>>) = match op.options {
            Options::None => (B::NONE, None),
            Options::Add { act } => (
                B::AddOptions,
                Some(
                    fb::AddOptions::create(
                        &mut b,
                        &fb::AddOptionsArgs {
                            fused_activation_function: act,
                            pot_scale_int16: true,
                        },
                    )
                    .as_union_value(),
                ),
            ),
            Options::Concat { axis, act } => (
                B::ConcatenationOptions,
                Some(
                    fb::ConcatenationOptions::create(
                        &mut b,
                        &fb::ConcatenationOptionsArgs {
                            axis,
                            fused_activation_function: act,
                        },
                    )
                    .as_union_value(),
                ),
            ),
            Options::Conv {
                padding,
                stride,
                act,
                dilation,
            } => (
                B::Conv2DOptions,
                Some(
                    fb::Conv2DOptions::create(
                        &mut b,
                        &fb::Conv2DOptionsArgs {
                            padding,
                            stride_w: stride[0],
                            stride_h: stride[1],
                            fused_activation_function: act,
                            dilation_w_factor: dilation[0],
                            dilation_h_factor: dilation[1],
                        },
                    )
                    .as_union_value(),
                ),
            ),
            Options::Depthwise {
                padding,
                stride,
                multiplier,
                act,
                dilation,
            } => (
                B::DepthwiseConv2DOptions,
                Some(
                    fb::DepthwiseConv2DOptions::create(
                        &mut b,
                        &fb::DepthwiseConv2DOptionsArgs {
                            padding,
                            stride_w: stride[0],
                            stride_h: stride[1],
                            depth_multiplier: multiplier,
                            fused_activation_function: act,
                            dilation_w_factor: dilation[0],
                            dilation_h_factor: dilation[1],
                        },
                    )
                    .as_union_value(),
                ),
            ),
            Options::Pad => (
                B::PadOptions,
                Some(fb::PadOptions::create(&mut b, &fb::PadOptionsArgs {}).as_union_value()),
            ),
            Options::Resize {
                align_corners,
                half_pixel_centers,
            } => (
                B::ResizeBilinearOptions,
                Some(
                    fb::ResizeBilinearOptions::create(
                        &mut b,
                        &fb::ResizeBilinearOptionsArgs {
                            align_corners,
                            half_pixel_centers,
                        },
                    )
                    .as_union_value(),
                ),
            ),
            Options::Pool {
                padding,
                stride,
                filter,
                act,
            } => (
                B::Pool2DOptions,
                Some(
                    fb::Pool2DOptions::create(
                        &mut b,
                        &fb::Pool2DOptionsArgs {
                            padding,
                            stride_w: stride[0],
                            stride_h: stride[1],
                            filter_width: filter[0],
                            filter_height: filter[1],
                            fused_activation_function: act,
                        },
                    )
                    .as_union_value(),
                ),
            ),
            Options::DepthToSpace { block } => (
                B::DepthToSpaceOptions,
                Some(
                    fb::DepthToSpaceOptions::create(&mut b, &fb::DepthToSpaceOptionsArgs { block_size: block })
                        .as_union_value(),
                ),
            ),
        };
        let inputs = b.create_vector(&op.inputs);
        let outputs = b.create_vector(&op.outputs);
        operators.push(fb::Operator::create(
            &mut b,
            &fb::OperatorArgs {
                opcode_index: ci as u32,
                inputs: Some(inputs),
                outputs: Some(outputs),
                builtin_options_type: ty,
                builtin_options: opts,
                ..Default::default()
            },
        ));
    }
    let codes: Vec<_> = codes
        .iter()
        .map(|&c| {
            fb::OperatorCode::create(
                &mut b,
                &fb::OperatorCodeArgs {
                    deprecated_builtin_code: i8::try_from(c.0).unwrap_or(127),
                    custom_code: None,
                    version: 1,
                    builtin_code: c,
                },
            )
        })
        .collect();
    let tensors = b.create_vector(&tensors);
    let operators = b.create_vector(&operators);
    let inputs = b.create_vector(&g.inputs);
    let outputs = b.create_vector(&g.outputs);
    let name = b.create_string("main");
    let sg = fb::SubGraph::create(
        &mut b,
        &fb::SubGraphArgs {
            tensors: Some(tensors),
            inputs: Some(inputs),
            outputs: Some(outputs),
            operators: Some(operators),
            name: Some(name),
        },
    );
    let subgraphs = b.create_vector(&[sg]);
    let codes = b.create_vector(&codes);
    let buffers = b.create_vector(&buffers);
    let desc = b.create_string("prepared for tract by deixis");
    let model = fb::Model::create(
        &mut b,
        &fb::ModelArgs {
            version: 3,
            operator_codes: Some(codes),
            subgraphs: Some(subgraphs),
            description: Some(desc),
            buffers: Some(buffers),
            ..Default::default()
        },
    );
    fb::finish_model_buffer(&mut b, model);
    b.finished_data().to_vec()
}

/// Reads, prepares and writes a model in one step; `outputs` keeps only
/// those graph outputs (all when `None`).
pub fn prepare_bytes(bytes: &[u8], outputs: Option<&[usize]>) -> Result<(Vec<u8>, usize), PrepareError> {
    let mut g = read(bytes)?;
    let n = prepare(&mut g)?;
    if let Some(keep) = outputs {
        g.retain_outputs(keep)?;
    }
    Ok((write(&g), n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_precision_values() {
        assert_eq!(f16_to_f32(0x3c00), 1.0);
        assert_eq!(f16_to_f32(0xc000), -2.0);
        assert_eq!(f16_to_f32(0x3555), 0.333_251_95);
        assert_eq!(f16_to_f32(0x7bff), 65504.0);
        assert_eq!(f16_to_f32(0x0001), 2f32.powi(-24)); // smallest subnormal
        assert_eq!(f16_to_f32(0x03ff), 1023.0 * 2f32.powi(-24)); // largest subnormal
        assert_eq!(f16_to_f32(0x7c00), f32::INFINITY);
        assert!(f16_to_f32(0x7e00).is_nan());
        assert_eq!(f16_to_f32(0x8000).to_bits(), (-0.0f32).to_bits());
    }

    #[test]
    fn densify_csr_matrix() {
        // The 3×4 matrix [[1,0,0,2],[0,0,0,0],[0,3,0,0]] as rows dense,
        // columns CSR (TFLite's documented example layout).
        let s = Sparsity {
            traversal_order: vec![0, 1],
            block_map: vec![],
            dims: vec![
                DimMeta::Dense(3),
                DimMeta::Csr {
                    segments: vec![0, 2, 2, 3],
                    indices: vec![0, 3, 1],
                },
            ],
        };
        let vals: Vec<u8> = [1i32, 2, 3].iter().flat_map(|v| v.to_le_bytes()).collect();
        let out = densify(&vals, 4, &[3, 4], &s).unwrap_or_default();
        let got: Vec<i32> = out
            .chunks_exact(4)
            .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        assert_eq!(got, vec![1, 0, 0, 2, 0, 0, 0, 0, 0, 3, 0, 0]);
    }

    #[test]
    fn densify_blocked() {
        // A 2×4 matrix in 1×2 blocks: block rows dense (2), block columns CSR,
        // then the block's own two dims dense. Blocks (0,1) and (1,0) stored.
        let s = Sparsity {
            traversal_order: vec![0, 1, 2, 3],
            block_map: vec![0, 1],
            dims: vec![
                DimMeta::Dense(2),
                DimMeta::Csr {
                    segments: vec![0, 1, 2],
                    indices: vec![1, 0],
                },
                DimMeta::Dense(1),
                DimMeta::Dense(2),
            ],
        };
        let vals: Vec<u8> = [5u8, 6, 7, 8].to_vec();
        let out = densify(&vals, 1, &[2, 4], &s).unwrap_or_default();
        assert_eq!(out, vec![0, 0, 5, 6, 7, 8, 0, 0]);
    }

    #[test]
    fn densify_rejects_bad_layouts() {
        let s = Sparsity {
            traversal_order: vec![0, 1],
            block_map: vec![],
            dims: vec![
                DimMeta::Dense(3),
                DimMeta::Csr {
                    segments: vec![0, 2, 9, 3],
                    indices: vec![0, 3, 1],
                },
            ],
        };
        assert!(densify(&[0; 12], 4, &[3, 4], &s).is_err());
        let s = Sparsity {
            traversal_order: vec![0, 1],
            block_map: vec![],
            dims: vec![DimMeta::Dense(3)],
        };
        assert!(densify(&[0; 12], 4, &[3, 4], &s).is_err());
        let s = Sparsity {
            traversal_order: vec![0, 1],
            block_map: vec![],
            dims: vec![
                DimMeta::Dense(3),
                DimMeta::Csr {
                    segments: vec![0, 1, 1, 1],
                    indices: vec![7],
                },
            ],
        };
        assert!(densify(&[0; 4], 4, &[3, 4], &s).is_err(), "index beyond the shape");
    }

    #[test]
    fn garbage_is_not_a_model() {
        assert!(read(b"not a flatbuffer at all").is_err());
        assert!(read(&[]).is_err());
    }
}
