//! Python bindings of the ballbot robot model and simulator (PyO3 + rust-numpy), built by
//! maturin into the extension module `ballbot._native` and re-exported by the pure-Python
//! package `ballbot`. The simulator (`ballbot.Sim`) is in `sim.rs`, the scenario runner
//! (`ballbot.scenario`) in `scenario.rs`.
//!
//! Every algorithm call reuses the `Data` workspace held by the Python `Model` object: the only
//! allocation per call is the returned numpy array. Inputs are 1-D float64 numpy arrays; a
//! contiguous, aligned array is read in place (no copy), a strided one is gathered once.

use std::borrow::Cow;

mod client;
mod controller;
mod plan;
mod progress;
mod scenario;
mod sim;
mod taskspace;

use ballbot_model::ballbot::Variant;
use ballbot_model::{Data, FrameId, Model as RsModel, ModelError as RsModelError, ReferenceFrame};
use nalgebra::{DMatrix, Vector3};
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyInt, PyList, PyString, PyTuple, PyType};

pyo3::create_exception!(
    ballbot,
    ModelError,
    PyValueError,
    "Invalid URDF or invalid algorithm input (a ValueError). The message is the Rust model's\n\
     error text and names the offending element: link, joint, frame or argument (for a wrong\n\
     length: the argument, its length and the expected one)."
);

pyo3::create_exception!(
    ballbot,
    UrdfWarning,
    pyo3::exceptions::PyRuntimeWarning,
    "A defect in a URDF that the lenient loader accepted (a RuntimeWarning): a link inertia\n\
     invalid within the tolerance, or welded to the fixed root. The message names the link, the\n\
     defect and by how much; the values are loaded as given. ``strict=True`` refuses them."
);

/// One `warnings.warn(message, ballbot.UrdfWarning)` per loader warning (an exception when
/// the warnings filter turns them into errors).
fn warn_urdf(py: Python<'_>, warnings: &[ballbot_model::UrdfWarning]) -> PyResult<()> {
    let category = py.get_type::<UrdfWarning>();
    for w in warnings {
        let message = std::ffi::CString::new(w.to_string()).map_err(|e| PyValueError::new_err(e.to_string()))?;
        PyErr::warn(py, &category, &message, 1)?;
    }
    Ok(())
}

/// `ballbot.UnknownFrameError(ModelError, KeyError)`: created at import (PyO3's
/// `create_exception!` takes a single base class).
static UNKNOWN_FRAME_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();

fn unknown_frame_error_type(py: Python<'_>) -> PyResult<&Bound<'_, PyType>> {
    UNKNOWN_FRAME_ERROR
        .get_or_try_init(py, || {
            let builtins = py.import("builtins")?;
            let dict = PyDict::new(py);
            dict.set_item("__module__", "ballbot")?;
            dict.set_item(
                "__doc__",
                "No frame with this name (or index) in the model. Both a ballbot.ModelError\n\
                 (so a ValueError) and a KeyError; str() gives the plain message.",
            )?;
            // KeyError.__str__ would quote the message: use the plain one.
            dict.set_item("__str__", builtins.getattr("BaseException")?.getattr("__str__")?)?;
            let bases = PyTuple::new(py, [py.get_type::<ModelError>().into_any(), builtins.getattr("KeyError")?])?;
            let ty = builtins.getattr("type")?.call1(("UnknownFrameError", bases, dict))?;
            Ok::<_, PyErr>(ty.cast_into::<PyType>()?.unbind())
        })
        .map(|t| t.bind(py))
}

/// Convert a Rust model error into the Python exception of its kind.
fn to_py_err(e: RsModelError) -> PyErr {
    match e {
        RsModelError::UnknownFrame { .. } | RsModelError::FrameOutOfRange { .. } => {
            Python::attach(|py| match unknown_frame_error_type(py) {
                Ok(ty) => PyErr::from_type(ty.clone(), (e.to_string(),)),
                Err(err) => err,
            })
        }
        other => ModelError::new_err(other.to_string()),
    }
}

/// The `reference` argument: None (LOCAL_WORLD_ALIGNED), a name (any case; `ballbot.ReferenceFrame`
/// members are str) or an enum member whose `.name` is one (e.g. `pinocchio.ReferenceFrame`).
fn reference_arg(reference: Option<&Bound<'_, PyAny>>) -> PyResult<ReferenceFrame> {
    let Some(obj) = reference.filter(|r| !r.is_none()) else { return Ok(ReferenceFrame::LocalWorldAligned) };
    let name = if let Ok(s) = obj.cast::<PyString>() {
        s.to_cow()?.into_owned()
    } else if let Ok(name) = obj.getattr("name").and_then(|n| n.extract::<String>()) {
        name
    } else {
        return Err(PyTypeError::new_err(format!(
            "argument `reference` must be \"LOCAL\", \"WORLD\" or \"LOCAL_WORLD_ALIGNED\" (or a ballbot.ReferenceFrame), got {}",
            describe(obj)
        )));
    };
    ReferenceFrame::parse(&name).map_err(to_py_err)
}

/// Describe a non-conforming argument for a TypeError message.
fn describe(obj: &Bound<'_, PyAny>) -> String {
    if let Ok(arr) = obj.cast::<PyUntypedArray>() {
        let dtype = arr.dtype().str().map(|s| s.to_string()).unwrap_or_else(|_| "?".into());
        let shape: Vec<String> = arr.shape().iter().map(|n| n.to_string()).collect();
        let shape = if shape.len() == 1 { format!("({},)", shape[0]) } else { format!("({})", shape.join(", ")) };
        format!("a numpy array of dtype {dtype} and shape {shape}")
    } else {
        let name = obj.get_type().name().map(|s| s.to_string()).unwrap_or_else(|_| "?".into());
        format!("an object of type {name}")
    }
}

/// An array-like converted as numpy converts it, `numpy.asarray(obj, dtype=float64)` (a list, a
/// tuple, an integer or float32 array); `None` when numpy refuses it or for `None` itself.
pub(crate) fn as_float64<'py>(obj: &Bound<'py, PyAny>) -> Option<Bound<'py, PyAny>> {
    if obj.is_none() {
        return None;
    }
    let kwargs = PyDict::new(obj.py());
    kwargs.set_item("dtype", "float64").ok()?;
    PyModule::import(obj.py(), "numpy").ok()?.getattr("asarray").ok()?.call((obj,), Some(&kwargs)).ok()
}

/// Borrow a 1-D float64 numpy array as a slice: in place when it is contiguous and aligned,
/// gathered into a Vec when it is strided, copied by numpy when it is unaligned. Any other
/// 1-D array-like is converted as numpy converts it (`as_float64`) and copied.
fn vec_arg<'a>(name: &str, obj: &'a Bound<'_, PyAny>) -> PyResult<Cow<'a, [f64]>> {
    let arr = match obj.cast::<PyArray1<f64>>() {
        Ok(a) => a,
        Err(_) => {
            if let Some(converted) = as_float64(obj) {
                if let Ok(a) = converted.cast::<PyArray1<f64>>() {
                    // SAFETY: a fresh array numpy just made, not shared with any Python code.
                    return Ok(Cow::Owned(unsafe { a.as_array().iter().copied().collect() }));
                }
            }
            return Err(PyTypeError::new_err(format!(
                "argument `{name}` must be a 1-D array of numbers (float64, or what numpy converts to it), got {}",
                describe(obj)
            )));
        }
    };
    // SAFETY: the GIL is held for the whole call (abi3 builds exclude free-threaded Python), no
    // Python code runs while the slice is alive and this module never writes to its inputs, so
    // nothing mutates the array's memory during the borrow. `as_slice` checks alignment and
    // contiguity; the slice lives as long as the borrow of the array object.
    unsafe {
        if let Ok(s) = arr.as_slice() {
            return Ok(Cow::Borrowed(s));
        }
        if arr.is_aligned() {
            return Ok(Cow::Owned(arr.as_array().iter().copied().collect()));
        }
    }
    let copy = obj.call_method0("copy")?;
    let arr = copy.cast::<PyArray1<f64>>()?;
    // SAFETY: a fresh private copy, aligned and contiguous.
    unsafe { Ok(Cow::Owned(arr.as_slice().map_err(|e| PyValueError::new_err(e.to_string()))?.to_vec())) }
}

fn vec_out<'py>(py: Python<'py>, x: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, x)
}

/// A C-ordered numpy copy of a (column-major) nalgebra matrix.
fn mat_out<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    let (r, c) = m.shape();
    // SAFETY: the fresh array is C-contiguous, aligned, not shared, and every entry is written
    // before it is returned.
    unsafe {
        let out = PyArray2::<f64>::new(py, [r, c], false);
        let dst = out.as_slice_mut().expect("fresh array is contiguous");
        let src = m.as_slice();
        for j in 0..c {
            for i in 0..r {
                dst[i * c + j] = src[j * r + i];
            }
        }
        out
    }
}

/// Write the 4x4 homogeneous matrix of `pose` into `dst` (row-major).
fn write_pose(dst: &mut [f64], pose: &ballbot_model::Se3) {
    for i in 0..3 {
        for j in 0..3 {
            dst[4 * i + j] = pose.rot[(i, j)];
        }
        dst[4 * i + 3] = pose.trans[i];
    }
    dst[12] = 0.0;
    dst[13] = 0.0;
    dst[14] = 0.0;
    dst[15] = 1.0;
}

fn pose_out<'py>(py: Python<'py>, pose: &ballbot_model::Se3) -> Bound<'py, PyArray2<f64>> {
    // SAFETY: fresh contiguous array, fully written.
    unsafe {
        let out = PyArray2::<f64>::new(py, [4, 4], false);
        write_pose(out.as_slice_mut().expect("fresh array is contiguous"), pose);
        out
    }
}

/// A robot model and its algorithm workspace.
///
/// Conventions (SPEC.md section 3, Pinocchio's where it has one): SI units (m, kg, s, rad, N,
/// N m); one coordinate per moving joint, so ``nq == nv`` and a continuous joint is one angle
/// (not Pinocchio's (cos, sin) pair); joints in depth-first URDF order, children in document
/// order (see ``joint_names``); spatial vectors and Jacobians ``[linear; angular]``; frame
/// Jacobians LOCAL_WORLD_ALIGNED (origin of the frame, axes of the world) unless a
/// ``reference`` says LOCAL or WORLD; centroidal
/// quantities ``[l; k]`` with the angular part about the centre of mass; the fixed root link
/// is not counted in the mass or the COM (as in Pinocchio).
///
/// Inputs ``q``, ``v``, ``a``, ``tau`` are 1-D numpy float64 arrays of length ``nv``
/// (contiguous or strided; float32 or integer arrays and lists raise TypeError, a wrong length
/// raises ModelError, a ValueError, naming the argument). NaN or inf inputs are not checked:
/// they propagate into the outputs. Every call returns a fresh array; the model keeps one
/// workspace, so a Model object must not be shared by threads that call it at the same time.
#[pyclass(name = "Model", module = "ballbot")]
pub struct PyModel {
    model: RsModel,
    data: Data,
    /// The last frame name looked up and its id: Python strings are immutable, so the same
    /// string object (a literal in a loop) resolves without hashing.
    last_frame: Option<(Py<PyString>, FrameId)>,
    /// Keys of `fk`'s dict, made on its first call: (frame index, name) for every frame that
    /// its name resolves to (a link shadows a joint of the same name, as in `frame_id`).
    fk_keys: Option<Vec<(FrameId, Py<PyString>)>>,
}

impl PyModel {
    fn wrap(model: RsModel) -> PyModel {
        let data = Data::new(&model);
        PyModel { model, data, last_frame: None, fk_keys: None }
    }

    fn frame(&mut self, frame: &Bound<'_, PyAny>) -> PyResult<FrameId> {
        if let Ok(s) = frame.cast::<PyString>() {
            if let Some((cached, id)) = &self.last_frame {
                if s.is(cached) {
                    return Ok(*id);
                }
            }
            let name = s.to_cow()?;
            let id = self.model.frame(&name).map_err(to_py_err)?;
            self.last_frame = Some((s.clone().unbind(), id));
            Ok(id)
        } else if let Ok(i) = frame.cast::<PyInt>() {
            let n = self.model.frames().len();
            match i.extract::<i64>() {
                Ok(k) if k >= 0 && (k as usize) < n => Ok(k as usize),
                _ => {
                    let ty = unknown_frame_error_type(frame.py())?;
                    Err(PyErr::from_type(
                        ty.clone(),
                        (format!("frame index {i} is out of range (the model has {n} frames)"),),
                    ))
                }
            }
        } else {
            Err(PyTypeError::new_err(format!(
                "argument `frame` must be a frame name (str) or index (int), got {}",
                describe(frame)
            )))
        }
    }
}

#[pymethods]
impl PyModel {
    /// Load a model from a URDF file (``str`` or ``os.PathLike``).
    ///
    /// Raises ModelError (naming the link or joint) for an unreadable file, malformed XML or an
    /// invalid model (unsupported joint type, missing limit, invalid inertia, cycle, several
    /// roots, ...). Lenient by default: a link inertia invalid by at most
    /// max(1e-6 kg m^2, 1e-6 * the sum of its principal moments), or by any amount on a link
    /// welded to the fixed root, loads as given with a ``UrdfWarning`` (``warnings.warn``) naming
    /// the link, the defect and its size; ``strict=True`` raises ModelError for it instead.
    #[staticmethod]
    #[pyo3(signature = (path, strict = false))]
    fn from_urdf(py: Python<'_>, path: std::path::PathBuf, strict: bool) -> PyResult<PyModel> {
        let (model, warnings) =
            RsModel::from_urdf_file_with(&path, ballbot_model::UrdfOptions { strict }).map_err(to_py_err)?;
        warn_urdf(py, &warnings)?;
        Ok(PyModel::wrap(model))
    }

    /// Load a model from URDF text. Raises ModelError naming the offending element; lenient
    /// or ``strict`` about invalid inertias as ``from_urdf``.
    #[staticmethod]
    #[pyo3(signature = (text, strict = false))]
    fn from_urdf_string(py: Python<'_>, text: &Bound<'_, PyString>, strict: bool) -> PyResult<PyModel> {
        let text = text.to_cow()?;
        let (model, warnings) =
            RsModel::from_urdf_str_with(&text, ballbot_model::UrdfOptions { strict }).map_err(to_py_err)?;
        warn_urdf(py, &warnings)?;
        Ok(PyModel::wrap(model))
    }

    /// The CMU ballbot model embedded in the package: ``"7dof"`` (ball, body lean, two 7-DOF
    /// arms, turret and head) or ``"2dof"`` (ball and body lean only). Same as
    /// ``Model.from_urdf("robots/cmu_ballbot_<variant>.urdf")`` of the repository.
    #[staticmethod]
    #[pyo3(signature = (variant = String::from("7dof")), text_signature = "(variant='7dof')")]
    fn cmu_ballbot(variant: String) -> PyResult<PyModel> {
        let Some(variant) = Variant::parse(&variant) else {
            return Err(PyValueError::new_err(format!(
                "unknown ballbot variant {variant:?}: expected \"7dof\" or \"2dof\""
            )));
        };
        RsModel::from_urdf_str(variant.urdf()).map(PyModel::wrap).map_err(to_py_err)
    }

    fn __repr__(&self) -> String {
        format!(
            "<ballbot.Model '{}': nq={}, nv={}, {} frames, mass {:.3} kg>",
            self.model.name(),
            self.model.nq(),
            self.model.nv(),
            self.model.frames().len(),
            self.model.total_mass()
        )
    }

    /// An independent copy (own workspace), e.g. one per thread.
    fn copy(&self) -> PyModel {
        PyModel::wrap(self.model.clone())
    }

    fn __copy__(&self) -> PyModel {
        self.copy()
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> PyModel {
        self.copy()
    }

    /// Robot name from the URDF ``<robot name=...>``.
    #[getter]
    fn name(&self) -> &str {
        self.model.name()
    }

    /// Name of the root link, fixed to the world.
    #[getter]
    fn root_link(&self) -> &str {
        self.model.root_link()
    }

    /// Number of position coordinates (equal to ``nv``: a continuous joint is one angle).
    #[getter]
    fn nq(&self) -> usize {
        self.model.nq()
    }

    /// Number of velocity coordinates.
    #[getter]
    fn nv(&self) -> usize {
        self.model.nv()
    }

    /// Number of frames (every URDF link and every URDF joint, fixed ones included).
    #[getter]
    fn nframes(&self) -> usize {
        self.model.frames().len()
    }

    /// Names of the moving joints in coordinate order (index ``i`` of ``q``, ``v``, ``tau``).
    #[getter]
    fn joint_names<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        PyList::new(py, self.model.joint_names())
    }

    /// Kind of each moving joint in coordinate order: "revolute", "continuous" or "prismatic".
    #[getter]
    fn joint_types<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        PyList::new(py, self.model.joints().iter().map(|j| j.kind.as_str()))
    }

    /// Names of all frames in frame-index order: every URDF link and joint. A name that is both
    /// a link and a joint resolves to the link.
    #[getter]
    fn frame_names<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        PyList::new(py, self.model.frame_names())
    }

    /// Index of the frame called ``name`` (accepted wherever a frame is, like a name).
    /// Raises UnknownFrameError (a KeyError) if there is none.
    fn frame_id(&self, name: &Bound<'_, PyString>) -> PyResult<usize> {
        self.model.frame(&name.to_cow()?).map_err(to_py_err)
    }

    /// Coordinate index of the moving joint called ``name``. Raises KeyError if there is none.
    fn joint_index(&self, name: &Bound<'_, PyString>) -> PyResult<usize> {
        let name = name.to_cow()?;
        self.model
            .joint_index(&name)
            .ok_or_else(|| pyo3::exceptions::PyKeyError::new_err(format!("no moving joint named `{name}`")))
    }

    /// Total mass of the moving bodies in kg (the fixed root link is not counted).
    #[getter]
    fn total_mass(&self) -> f64 {
        self.model.total_mass()
    }

    /// Gravity acceleration in the world frame, m/s^2, shape (3,) (default [0, 0, -9.81]).
    /// Settable with a float64 array of length 3.
    #[getter]
    fn gravity_vector<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vec_out(py, self.model.gravity().as_slice())
    }

    #[setter]
    fn set_gravity_vector(&mut self, g: &Bound<'_, PyAny>) -> PyResult<()> {
        let g = vec_arg("gravity_vector", g)?;
        if g.len() != 3 {
            return Err(ModelError::new_err(format!("argument `gravity_vector` has length {}, expected 3", g.len())));
        }
        self.model.set_gravity(Vector3::new(g[0], g[1], g[2]));
        Ok(())
    }

    /// Lower position limits in coordinate order, shape (nv,) (rad or m; -inf for continuous).
    #[getter]
    fn lower_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vec_out(py, &self.model.lower_limits())
    }

    /// Upper position limits in coordinate order, shape (nv,) (rad or m; +inf for continuous).
    #[getter]
    fn upper_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vec_out(py, &self.model.upper_limits())
    }

    /// Effort limits from the URDF in coordinate order, shape (nv,) (N m or N).
    #[getter]
    fn effort_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vec_out(py, &self.model.effort_limits())
    }

    /// Velocity limits from the URDF in coordinate order, shape (nv,) (rad/s or m/s).
    #[getter]
    fn velocity_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vec_out(py, &self.model.velocity_limits())
    }

    /// Forward kinematics: world pose of every frame at ``q``, as a dict frame name -> 4x4
    /// homogeneous matrix ``[[R, p], [0, 1]]`` (p in m), in ``frame_names`` order; a name
    /// shared by a link and a joint maps to the link's frame (as ``frame_pose``). See
    /// ``frame_poses`` for one array, which is several times faster.
    fn fk<'py>(&mut self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        let q = vec_arg("q", q)?;
        self.model.forward_kinematics(&mut self.data, &q).map_err(to_py_err)?;
        let model = &self.model;
        let keys = self.fk_keys.get_or_insert_with(|| {
            model
                .frames()
                .iter()
                .enumerate()
                .filter(|(i, f)| model.frame_id(&f.name) == Some(*i))
                .map(|(i, f)| (i, PyString::intern(py, &f.name).unbind()))
                .collect()
        });
        let out = PyDict::new(py);
        for (i, name) in keys.iter() {
            let pose = self.data.frame_placement(*i).expect("frame index in range");
            out.set_item(name.bind(py), pose_out(py, pose))?;
        }
        Ok(out)
    }

    /// Forward kinematics: world poses of all frames at ``q`` as one array of shape
    /// (nframes, 4, 4), in ``frame_names`` order (faster than ``fk``: one array, no dict).
    fn frame_poses<'py>(&mut self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let q = vec_arg("q", q)?;
        self.model.forward_kinematics(&mut self.data, &q).map_err(to_py_err)?;
        let n = self.model.frames().len();
        // SAFETY: fresh contiguous array, fully written.
        unsafe {
            let out = PyArray3::<f64>::new(py, [n, 4, 4], false);
            let dst = out.as_slice_mut().expect("fresh array is contiguous");
            for i in 0..n {
                write_pose(&mut dst[16 * i..16 * i + 16], self.data.frame_placement(i).expect("frame index in range"));
            }
            Ok(out)
        }
    }

    /// World pose of one frame (name or index) at ``q``: 4x4 homogeneous matrix, p in m.
    /// Raises UnknownFrameError (a KeyError) naming an unknown frame.
    fn frame_pose<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        frame: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = vec_arg("q", q)?;
        let id = self.frame(frame)?;
        self.model.forward_kinematics(&mut self.data, &q).map_err(to_py_err)?;
        Ok(pose_out(py, self.data.frame_placement(id).expect("frame index in range")))
    }

    /// Jacobian of a frame (name or index) at ``q``: shape (6, nv), rows ``[linear (m/s);
    /// angular (rad/s)]`` per unit joint velocity, in ``reference`` (Pinocchio's
    /// ``computeFrameJacobian(model, data, q, id, rf)``): ``"LOCAL_WORLD_ALIGNED"`` (default)
    /// the velocity of the frame origin and the angular velocity in world axes; ``"WORLD"`` the
    /// spatial velocity in world axes (linear part: the velocity of the point at the world
    /// origin moving with the frame, ``v_p + p x w``); ``"LOCAL"`` both in the frame's axes.
    /// ``reference`` is a name (any case) or a ``ballbot.ReferenceFrame``.
    #[pyo3(signature = (q, frame, reference = None), text_signature = "($self, q, frame, reference='LOCAL_WORLD_ALIGNED')")]
    fn frame_jacobian<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        frame: &Bound<'py, PyAny>,
        reference: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = vec_arg("q", q)?;
        let id = self.frame(frame)?;
        let rf = reference_arg(reference)?;
        let j = self.model.frame_jacobian_in(&mut self.data, &q, id, rf).map_err(to_py_err)?;
        Ok(mat_out(py, j))
    }

    /// The acceleration of a frame (name or index) at zero joint acceleration, ``dJ/dt v``,
    /// shape (6,), so that the frame's acceleration is ``J a + dJ/dt v`` in the same
    /// ``reference``. ``"LOCAL_WORLD_ALIGNED"`` (default): ``[classical acceleration of the
    /// frame origin (m/s^2); angular acceleration (rad/s^2)]`` in world axes; ``"WORLD"`` and
    /// ``"LOCAL"``: the spatial acceleration (not the classical one), in world axes at the world
    /// origin or in the frame's axes. Equals ``frame_jacobian_time_variation(q, v, frame,
    /// reference) @ v``.
    #[pyo3(signature = (q, v, frame, reference = None), text_signature = "($self, q, v, frame, reference='LOCAL_WORLD_ALIGNED')")]
    fn frame_bias_acceleration<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
        frame: &Bound<'py, PyAny>,
        reference: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = vec_arg("q", q)?;
        let v = vec_arg("v", v)?;
        let id = self.frame(frame)?;
        let rf = reference_arg(reference)?;
        let x = self.model.frame_bias_acceleration(&mut self.data, &q, &v, id, rf).map_err(to_py_err)?;
        Ok(vec_out(py, x.as_slice()))
    }

    /// Time derivative ``dJ/dt`` of the frame Jacobian in ``reference`` at ``(q, v)``, shape
    /// (6, nv), as Pinocchio's ``computeJointJacobiansTimeVariation`` then
    /// ``getFrameJacobianTimeVariation(model, data, id, rf)``. ``dJ/dt @ v`` is
    /// ``frame_bias_acceleration``.
    #[pyo3(signature = (q, v, frame, reference = None), text_signature = "($self, q, v, frame, reference='LOCAL_WORLD_ALIGNED')")]
    fn frame_jacobian_time_variation<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
        frame: &Bound<'py, PyAny>,
        reference: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = vec_arg("q", q)?;
        let v = vec_arg("v", v)?;
        let id = self.frame(frame)?;
        let rf = reference_arg(reference)?;
        let dj = self.model.frame_jacobian_time_variation(&mut self.data, &q, &v, id, rf).map_err(to_py_err)?;
        Ok(mat_out(py, dj))
    }

    /// Inverse dynamics (recursive Newton-Euler): ``tau = M(q) a + C(q, v) v + g(q)``,
    /// shape (nv,), N m or N.
    fn rnea<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
        a: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, v, a) = (vec_arg("q", q)?, vec_arg("v", v)?, vec_arg("a", a)?);
        let tau = self.model.rnea(&mut self.data, &q, &v, &a).map_err(to_py_err)?;
        Ok(vec_out(py, tau.as_slice()))
    }

    /// Joint-space mass matrix ``M(q)`` (composite rigid body algorithm), shape (nv, nv),
    /// full and symmetric (Pinocchio's ``crba`` fills only the upper triangle).
    fn crba<'py>(&mut self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = vec_arg("q", q)?;
        let m = self.model.crba(&mut self.data, &q).map_err(to_py_err)?;
        Ok(mat_out(py, m))
    }

    /// Forward dynamics (articulated body algorithm): joint accelerations
    /// ``M(q)^-1 (tau - C(q, v) v - g(q))``, shape (nv,). Raises ModelError if a joint's
    /// articulated inertia is singular.
    fn aba<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, v, tau) = (vec_arg("q", q)?, vec_arg("v", v)?, vec_arg("tau", tau)?);
        let ddq = self.model.aba(&mut self.data, &q, &v, &tau).map_err(to_py_err)?;
        Ok(vec_out(py, ddq.as_slice()))
    }

    /// Generalized gravity ``g(q)`` (joint torques that hold the robot still), shape (nv,).
    /// The gravity acceleration itself is the property ``gravity_vector``.
    fn gravity<'py>(&mut self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = vec_arg("q", q)?;
        let g = self.model.generalized_gravity(&mut self.data, &q).map_err(to_py_err)?;
        Ok(vec_out(py, g.as_slice()))
    }

    /// Nonlinear effects ``C(q, v) v + g(q)``, shape (nv,).
    fn nonlinear_effects<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, v) = (vec_arg("q", q)?, vec_arg("v", v)?);
        let n = self.model.nonlinear_effects(&mut self.data, &q, &v).map_err(to_py_err)?;
        Ok(vec_out(py, n.as_slice()))
    }

    /// Coriolis matrix ``C(q, v)``, shape (nv, nv), Pinocchio's factorisation: ``C v`` is the
    /// Coriolis and centrifugal torque and ``dM/dt = C + C^T``.
    fn coriolis_matrix<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (q, v) = (vec_arg("q", q)?, vec_arg("v", v)?);
        let c = self.model.coriolis_matrix(&mut self.data, &q, &v).map_err(to_py_err)?;
        Ok(mat_out(py, c))
    }

    /// Centre of mass of the moving bodies in the world frame, shape (3,), m.
    fn com<'py>(&mut self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = vec_arg("q", q)?;
        let c = self.model.center_of_mass(&mut self.data, &q).map_err(to_py_err)?;
        Ok(vec_out(py, c.as_slice()))
    }

    /// Velocity of the centre of mass in the world frame, shape (3,), m/s.
    fn com_velocity<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, v) = (vec_arg("q", q)?, vec_arg("v", v)?);
        let c = self.model.center_of_mass_velocity(&mut self.data, &q, &v).map_err(to_py_err)?;
        Ok(vec_out(py, c.as_slice()))
    }

    /// Jacobian of the centre of mass, shape (3, nv): ``com_velocity = com_jacobian @ v``.
    fn com_jacobian<'py>(&mut self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = vec_arg("q", q)?;
        let j = self.model.com_jacobian(&mut self.data, &q).map_err(to_py_err)?;
        Ok(mat_out(py, j))
    }

    /// Centroidal momentum matrix ``A(q)``, shape (6, nv): ``[l; k] = A v`` with ``l`` the
    /// linear momentum (kg m/s) and ``k`` the angular momentum about the COM (kg m^2/s), world
    /// axes (Pinocchio's ``ccrba`` ``data.Ag``).
    fn centroidal_momentum_matrix<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = vec_arg("q", q)?;
        let a = self.model.centroidal_momentum_matrix(&mut self.data, &q).map_err(to_py_err)?;
        Ok(mat_out(py, a))
    }

    /// Centroidal momentum ``h = A(q) v = [l; k]`` (about the COM), shape (6,).
    fn centroidal_momentum<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, v) = (vec_arg("q", q)?, vec_arg("v", v)?);
        let h = self.model.centroidal_momentum(&mut self.data, &q, &v).map_err(to_py_err)?;
        Ok(vec_out(py, h.as_slice()))
    }

    /// Time variation of the centroidal momentum at zero joint acceleration,
    /// ``dA/dt(q, v) v = [dl/dt; dk/dt]`` (about the COM), shape (6,); the full rate is
    /// ``A a + dA/dt v`` (Pinocchio's ``computeCentroidalMomentumTimeVariation`` ``data.dhg``
    /// with ``a = 0``).
    fn centroidal_momentum_time_variation<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, v) = (vec_arg("q", q)?, vec_arg("v", v)?);
        let h = self.model.centroidal_momentum_time_variation(&mut self.data, &q, &v).map_err(to_py_err)?;
        Ok(vec_out(py, h.as_slice()))
    }
}

/// Native part of the `ballbot` package (import `ballbot`, not this module).
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<PyModel>()?;
    m.add("ModelError", py.get_type::<ModelError>())?;
    m.add("UrdfWarning", py.get_type::<UrdfWarning>())?;
    m.add("UnknownFrameError", unknown_frame_error_type(py)?)?;
    sim::add_to_module(m)?;
    scenario::add_to_module(m)?;
    taskspace::add_to_module(m)?;
    client::add_to_module(m)?;
    controller::add_to_module(m)?;
    plan::add_to_module(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    // The CMU ballbot URDFs, embedded so that an installed wheel needs no repository checkout.
    m.add("CMU_BALLBOT_7DOF_URDF", Variant::SevenDof.urdf())?;
    m.add("CMU_BALLBOT_2DOF_URDF", Variant::TwoDof.urdf())?;
    Ok(())
}
