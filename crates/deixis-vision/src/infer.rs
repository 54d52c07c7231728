//! Running a neural network on the CPU behind one small trait, so that the
//! pose and detection stages do not care which runtime executes the model.
//! [`Tract`] is pure Rust and always available; ONNX Runtime comes behind the
//! `ort` cargo feature.

use std::path::Path;
use std::sync::Arc;

use tract_onnx::prelude::InferenceModelExt;
use tract_tflite::prelude::*;

/// A failure to load or run a model.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InferError(pub String);

/// Reads the model file `path`, sized before it is read: a regular file of
/// at most `max` bytes. Errors read "cannot read PATH: WHY{hint}", and a
/// file too large "N bytes, more than {whose} MAX".
pub fn read_model_file(path: &Path, max: u64, whose: &str, hint: &str) -> Result<Vec<u8>, InferError> {
    let cannot = |e: String| InferError(format!("cannot read {}: {e}{hint}", path.display()));
    let m = std::fs::metadata(path).map_err(|e| cannot(e.to_string()))?;
    if !m.is_file() {
        return Err(cannot("not a regular file".into()));
    }
    if m.len() > max {
        return Err(cannot(format!("{} bytes, more than {whose} {max}", m.len())));
    }
    std::fs::read(path).map_err(|e| cannot(e.to_string()))
}

/// A loaded model that maps one f32 input tensor to its f32 outputs.
pub trait Backend: Send {
    /// The runtime's name, for reports.
    fn name(&self) -> &'static str;
    /// The input tensor's shape (NHWC for the models here).
    fn input_shape(&self) -> &[usize];
    /// Runs the model on `input` (row-major, `input_shape` elements) and
    /// writes every output, flattened, into `outputs` (resized to the
    /// model's output count; the vectors are reused between calls).
    fn run(&mut self, input: &[f32], outputs: &mut Vec<Vec<f32>>) -> Result<(), InferError>;
    /// The shape of output `i` for the current input shape, when the runtime
    /// knows it (ONNX Runtime knows a free one only after a run).
    fn output_shape(&self, i: usize) -> Option<Vec<usize>>;
    /// Whether the input's height and width (NCHW) may be set per run: a
    /// fully convolutional model exported with free spatial dimensions.
    fn free_size(&self) -> bool {
        false
    }
    /// Sets the input shape of the next runs; a model of fixed size takes
    /// only its own.
    fn set_input_shape(&mut self, shape: &[usize]) -> Result<(), InferError> {
        if shape == self.input_shape() {
            Ok(())
        } else {
            Err(InferError(format!(
                "the model takes {:?}, not {shape:?}",
                self.input_shape()
            )))
        }
    }
}

/// Whether an NCHW input shape leaves its height and width free (`None` or
/// unknown there) and fixes the rest.
fn spatially_free<T>(dims: &[Option<T>]) -> bool {
    matches!(dims, [Some(_), Some(_), None, None])
}

/// Whether a free-size model now at input `current` may take `shape`: the
/// same batch and channels, a height and a width.
fn takes_free_shape(current: &[usize], shape: &[usize]) -> bool {
    shape.len() == 4 && current.len() == 4 && shape[..2] == current[..2] && shape[2] > 0 && shape[3] > 0
}

/// The most input shapes a free-size [`Tract`] model keeps a plan for (a
/// video needs one; a folder of photos of a few aspects a few).
const PLANS_KEPT: usize = 16;

/// Which runtime to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Runtime {
    /// tract (pure Rust).
    #[default]
    Tract,
    /// ONNX Runtime through the `ort` crate (cargo feature `ort`).
    Ort,
}

impl std::str::FromStr for Runtime {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "tract" => Ok(Runtime::Tract),
            "ort" | "onnxruntime" => Ok(Runtime::Ort),
            _ => Err(format!("unknown backend {s:?} (tract, ort)")),
        }
    }
}

/// A model run by tract.
pub struct Tract {
    plan: Arc<TypedRunnableModel>,
    shape: Vec<usize>,
    out_shapes: Vec<Option<Vec<usize>>>,
    /// An ONNX model with a free input height and width: its bytes, and a
    /// plan for each shape run so far (oldest first).
    free: Option<FreeSize>,
}

/// A plan with its input shape and its outputs' shapes.
type Plan = (Vec<usize>, Arc<TypedRunnableModel>, Vec<Option<Vec<usize>>>);

struct FreeSize {
    bytes: Arc<[u8]>,
    plans: Vec<Plan>,
}

/// An ONNX model as tract reads it.
fn read_onnx(bytes: &[u8]) -> Result<tract_onnx::prelude::InferenceModel, InferError> {
    tract_onnx::onnx()
        .model_for_read(&mut &bytes[..])
        .map_err(|e| InferError(format!("tract cannot read the ONNX model: {e:#}")))
}

/// tract's plan for a read ONNX model at input shape `s`, with its input
/// and output shapes.
fn onnx_plan(model: tract_onnx::prelude::InferenceModel, s: &[usize]) -> Result<Plan, InferError> {
    let typed = model
        .with_input_fact(0, f32::fact(s).into())
        .map_err(|e| InferError(format!("the ONNX model does not take {s:?}: {e:#}")))?
        .into_typed()
        .map_err(|e| InferError(format!("tract cannot read the ONNX model: {e:#}")))?;
    Tract::plan(typed)
}

impl Tract {
    /// Loads a TFLite model, preparing MediaPipe's f16/sparse weights on the
    /// way; `outputs` keeps only those of the model's outputs.
    pub fn from_tflite_bytes(bytes: &[u8], outputs: Option<&[usize]>) -> Result<Self, InferError> {
        let (prepared, _) = crate::tflite::prepare_bytes(bytes, outputs).map_err(|e| InferError(e.0))?;
        let model = tract_tflite::tflite()
            .model_for_read(&mut &prepared[..])
            .map_err(|e| InferError(format!("tract cannot read the model: {e:#}")))?;
        Self::from_typed(model)
    }

    /// Loads an ONNX model. One whose input is `[N, C, height, width]` with
    /// the height and width free (a fully convolutional detector exported
    /// so) starts at `nominal` (`[N, C, H, W]`; the model's N and C are
    /// kept) and takes any other through [`Backend::set_input_shape`].
    pub fn from_onnx_bytes_sized(bytes: &[u8], nominal: [usize; 4]) -> Result<Self, InferError> {
        let model = read_onnx(bytes)?;
        let dims: Vec<Option<usize>> = model
            .input_fact(0)
            .ok()
            .map(|f| {
                f.shape
                    .dims()
                    .map(|d| {
                        tract_onnx::tract_hir::infer::Factoid::concretize(d)
                            .and_then(|t| t.to_i64().ok().and_then(|v| usize::try_from(v).ok()))
                    })
                    .collect()
            })
            .unwrap_or_default();
        if spatially_free(&dims) {
            let (n, c) = (dims[0].unwrap_or(1), dims[1].unwrap_or(3));
            let bytes: Arc<[u8]> = Arc::from(bytes);
            let (shape, plan, out_shapes) = onnx_plan(model, &[n, c, nominal[2], nominal[3]])?;
            return Ok(Tract {
                plan: plan.clone(),
                shape: shape.clone(),
                out_shapes: out_shapes.clone(),
                free: Some(FreeSize {
                    bytes,
                    plans: vec![(shape, plan, out_shapes)],
                }),
            });
        }
        let typed = model
            .into_typed()
            .map_err(|e| InferError(format!("tract cannot read the ONNX model: {e:#}")))?;
        Self::from_typed(typed)
    }

    /// Loads an ONNX model (one of free size at 640 × 640 to begin with).
    pub fn from_onnx_bytes(bytes: &[u8]) -> Result<Self, InferError> {
        Self::from_onnx_bytes_sized(bytes, [1, 3, 640, 640])
    }

    fn from_typed(model: TypedModel) -> Result<Self, InferError> {
        let (shape, plan, out_shapes) = Self::plan(model)?;
        Ok(Tract {
            plan,
            shape,
            out_shapes,
            free: None,
        })
    }

    /// The optimised plan of a typed model of fixed shapes, with its input
    /// shape and its outputs' shapes.
    fn plan(model: TypedModel) -> Result<Plan, InferError> {
        let fact = model
            .input_fact(0)
            .map_err(|e| InferError(format!("model has no input: {e}")))?;
        let shape: Vec<usize> = fact
            .shape
            .as_concrete()
            .ok_or_else(|| InferError(format!("model input shape {:?} is not fixed", fact.shape)))?
            .to_vec();
        let out_shapes = (0..model.outputs.len())
            .map(|i| {
                model
                    .output_fact(i)
                    .ok()
                    .and_then(|f| f.shape.as_concrete().map(|s| s.to_vec()))
            })
            .collect();
        let plan = model
            .into_optimized()
            .and_then(|m| m.into_runnable())
            .map_err(|e| InferError(format!("tract cannot optimise the model: {e:#}")))?;
        Ok((shape, plan, out_shapes))
    }

    /// Loads a model file (`.tflite` or `.onnx`, by extension).
    pub fn load(path: &Path) -> Result<Self, InferError> {
        let bytes =
            std::fs::read(path).map_err(|e| InferError(format!("cannot read model {}: {e}", path.display())))?;
        let r = if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("onnx")) {
            Self::from_onnx_bytes(&bytes)
        } else {
            Self::from_tflite_bytes(&bytes, None)
        };
        r.map_err(|e| InferError(format!("{}: {}", path.display(), e.0)))
    }

    /// Loads an ONNX model file, whatever its name ends with; a file that is
    /// not ONNX says so.
    pub fn load_onnx(path: &Path) -> Result<Self, InferError> {
        let bytes =
            std::fs::read(path).map_err(|e| InferError(format!("cannot read model {}: {e}", path.display())))?;
        Self::from_onnx_bytes(&bytes)
            .map_err(|e| InferError(format!("{}: not an ONNX model tract can run ({})", path.display(), e.0)))
    }
}

impl Backend for Tract {
    fn name(&self) -> &'static str {
        "tract"
    }
    fn input_shape(&self) -> &[usize] {
        &self.shape
    }
    fn output_shape(&self, i: usize) -> Option<Vec<usize>> {
        self.out_shapes.get(i).cloned().flatten()
    }
    fn free_size(&self) -> bool {
        self.free.is_some()
    }
    fn set_input_shape(&mut self, shape: &[usize]) -> Result<(), InferError> {
        if shape == self.shape.as_slice() {
            return Ok(());
        }
        let Some(free) = self.free.as_mut() else {
            return Err(InferError(format!("the model takes {:?}, not {shape:?}", self.shape)));
        };
        if !takes_free_shape(&self.shape, shape) {
            return Err(InferError(format!(
                "the model takes [{}, {}, height, width], not {shape:?}",
                self.shape[0], self.shape[1]
            )));
        }
        let k = match free.plans.iter().position(|p| p.0 == shape) {
            Some(k) => k,
            None => {
                let p = onnx_plan(read_onnx(&free.bytes)?, shape)?;
                if free.plans.len() >= PLANS_KEPT {
                    free.plans.remove(0);
                }
                free.plans.push(p);
                free.plans.len() - 1
            }
        };
        let (s, plan, outs) = &free.plans[k];
        self.shape.clone_from(s);
        self.plan = plan.clone();
        self.out_shapes.clone_from(outs);
        Ok(())
    }
    fn run(&mut self, input: &[f32], outputs: &mut Vec<Vec<f32>>) -> Result<(), InferError> {
        let n: usize = self.shape.iter().product();
        if input.len() != n {
            return Err(InferError(format!(
                "input has {} values, the model takes {n}",
                input.len()
            )));
        }
        let t = Tensor::from_shape(&self.shape, input).map_err(|e| InferError(format!("{e}")))?;
        let res = self
            .plan
            .run(tvec![t.into()])
            .map_err(|e| InferError(format!("tract: {e:#}")))?;
        outputs.resize_with(res.len(), Vec::new);
        for (o, r) in outputs.iter_mut().zip(res.iter()) {
            let view = r
                .try_as_plain_ram()
                .map_err(|e| InferError(format!("model output: {e}")))?;
            let v = view
                .as_slice::<f32>()
                .map_err(|e| InferError(format!("model output is not f32: {e}")))?;
            o.clear();
            o.extend_from_slice(v);
        }
        Ok(())
    }
}

/// Where ONNX Runtime's shared library is looked for: `$ORT_DYLIB_PATH`, else
/// `libonnxruntime.so` in the model folder (`scripts/fetch-models.sh --ort`
/// puts the one of the pinned PyPI wheel there).
pub fn ort_library(model_dir: &Path) -> std::path::PathBuf {
    std::env::var_os("ORT_DYLIB_PATH").map_or_else(|| model_dir.join("libonnxruntime.so"), std::path::PathBuf::from)
}

/// A model run by ONNX Runtime (loaded at run time from its shared library).
#[cfg(feature = "ort")]
pub struct Ort {
    session: ort::session::Session,
    shape: Vec<usize>,
    /// The input's height and width are free (set per run).
    free: bool,
    /// The outputs' shapes: fixed ones from the model, the others from the
    /// last run.
    out_shapes: Vec<Option<Vec<usize>>>,
}

/// A tensor's shape when every dimension is fixed.
#[cfg(feature = "ort")]
fn fixed_shape(t: &ort::value::ValueType) -> Option<Vec<usize>> {
    t.tensor_shape()
        .map(|s| s.iter().map(|&d| usize::try_from(d).unwrap_or(0)).collect::<Vec<_>>())
        .filter(|s| !s.is_empty() && s.iter().all(|&d| d > 0))
}

#[cfg(feature = "ort")]
static ORT_ENV: std::sync::OnceLock<Result<ort::environment::Environment, String>> = std::sync::OnceLock::new();

#[cfg(feature = "ort")]
impl Ort {
    /// Loads an ONNX model from memory; `threads` intra-op threads.
    pub fn from_onnx_bytes(library: &Path, bytes: &[u8], threads: usize) -> Result<Self, InferError> {
        Self::from_onnx_bytes_sized(library, bytes, threads, [1, 3, 640, 640])
    }

    /// As [`Ort::from_onnx_bytes`]; a model whose input height and width
    /// are free starts at `nominal` (as [`Tract::from_onnx_bytes_sized`]).
    pub fn from_onnx_bytes_sized(
        library: &Path,
        bytes: &[u8],
        threads: usize,
        nominal: [usize; 4],
    ) -> Result<Self, InferError> {
        use ort::session::builder::GraphOptimizationLevel;
        let env = ORT_ENV.get_or_init(|| {
            if !library.exists() {
                return Err(format!(
                    "ONNX Runtime library {} not found: run scripts/fetch-models.sh --ort, or set ORT_DYLIB_PATH",
                    library.display()
                ));
            }
            ort::init_from(library)
                .map_err(|e| format!("cannot load ONNX Runtime from {}: {e}", library.display()))?
                .build()
                .map_err(|e| format!("ONNX Runtime: {e}"))
        });
        let env = env.as_ref().map_err(|e| InferError(e.clone()))?;
        let e = |e: ort::Error| InferError(format!("ONNX Runtime: {e}"));
        let session = ort::session::Session::builder(env)
            .map_err(e)?
            .with_optimization_level(GraphOptimizationLevel::All)
            .map_err(|x| InferError(format!("ONNX Runtime: {x}")))?
            .with_intra_threads(threads.max(1))
            .map_err(|x| InferError(format!("ONNX Runtime: {x}")))?
            // Its pool's threads wait without spinning: they share the cores
            // with the SLAM's thread and the other stages (the live bench:
            // medians 39.7, 27.6, 30.0 ms a frame without, 34.3, 37.3, 32.2
            // with, in turns).
            .with_intra_op_spinning(false)
            .map_err(|x| InferError(format!("ONNX Runtime: {x}")))?
            .commit_from_memory(bytes)
            .map_err(e)?;
        let dims: Vec<Option<usize>> = session
            .inputs()
            .first()
            .and_then(|i| i.dtype().tensor_shape())
            .map(|s| s.iter().map(|&d| usize::try_from(d).ok().filter(|&d| d > 0)).collect())
            .unwrap_or_default();
        let free = spatially_free(&dims);
        let shape = if free {
            vec![dims[0].unwrap_or(1), dims[1].unwrap_or(3), nominal[2], nominal[3]]
        } else {
            session
                .inputs()
                .first()
                .and_then(|i| fixed_shape(i.dtype()))
                .ok_or_else(|| InferError("the ONNX model's input shape is not fixed".into()))?
        };
        let out_shapes = session.outputs().iter().map(|o| fixed_shape(o.dtype())).collect();
        Ok(Ort {
            session,
            shape,
            free,
            out_shapes,
        })
    }

    /// Loads a MediaPipe TFLite model, converted to ONNX in memory (keeping
    /// only `outputs`, when given).
    pub fn from_tflite_bytes(
        library: &Path,
        bytes: &[u8],
        outputs: Option<&[usize]>,
        threads: usize,
    ) -> Result<Self, InferError> {
        let onnx = crate::onnx::tflite_to_onnx(bytes, outputs).map_err(|e| InferError(e.0))?;
        Self::from_onnx_bytes(library, &onnx, threads)
    }
}

#[cfg(feature = "ort")]
impl Backend for Ort {
    fn name(&self) -> &'static str {
        "ort"
    }
    fn input_shape(&self) -> &[usize] {
        &self.shape
    }
    fn output_shape(&self, i: usize) -> Option<Vec<usize>> {
        self.out_shapes.get(i).cloned().flatten()
    }
    fn free_size(&self) -> bool {
        self.free
    }
    fn set_input_shape(&mut self, shape: &[usize]) -> Result<(), InferError> {
        if shape == self.shape.as_slice() {
            return Ok(());
        }
        if !self.free || !takes_free_shape(&self.shape, shape) {
            return Err(InferError(format!("the model takes {:?}, not {shape:?}", self.shape)));
        }
        self.shape = shape.to_vec();
        // Free outputs are known again after the next run.
        for (o, m) in self.out_shapes.iter_mut().zip(self.session.outputs()) {
            *o = fixed_shape(m.dtype());
        }
        Ok(())
    }
    fn run(&mut self, input: &[f32], outputs: &mut Vec<Vec<f32>>) -> Result<(), InferError> {
        let e = |e: ort::Error| InferError(format!("ONNX Runtime: {e}"));
        let shape: Vec<i64> = self.shape.iter().map(|&d| d as i64).collect();
        let t = ort::value::TensorRef::from_array_view((shape, input)).map_err(e)?;
        let res = self.session.run(ort::inputs![t]).map_err(e)?;
        outputs.resize_with(res.len(), Vec::new);
        self.out_shapes.resize(res.len(), None);
        for (k, o) in outputs.iter_mut().enumerate() {
            let (s, v) = res[k].try_extract_tensor::<f32>().map_err(e)?;
            // The shape this run gave, in the buffer of the last one.
            let known = self.out_shapes[k].get_or_insert_with(Vec::new);
            known.clear();
            known.extend(s.iter().map(|&d| usize::try_from(d).unwrap_or(0)));
            o.clear();
            o.extend_from_slice(v);
        }
        Ok(())
    }
}
