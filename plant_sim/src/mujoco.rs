//! A minimal owning wrapper around one MuJoCo model and its data.
//!
//! mujoco-rs supplies the FFI bindings and the link to libmujoco 3.17.0. We own the raw
//! `mjModel`/`mjData` pair here rather than through its `MjData<&MjModel>` because the
//! exact timing model must change `opt.timestep` for a remainder step, which needs the
//! model mutable while the data exists; owning both in one struct keeps that sound.
//! Each `Sim` is independent (its own model copy), so plants can run on separate threads.

use std::ffi::{CStr, CString, c_char, c_int};
use std::path::Path;
use std::ptr::NonNull;
use std::sync::Once;

use mujoco_rs::mujoco_c as ffi;

use crate::scene::{Shape, UNBOUNDED_PLANE_HALF, Visual};

/// The integration state: everything `mj_step` reads that is not derived (time, qpos,
/// qvel, act, warm start, controls, applied forces, mocap, user data, plugin state).
const STATE_SPEC: c_int = ffi::mjtState::mjSTATE_INTEGRATION as c_int;

static INSTALL_WARNING_HANDLER: Once = Once::new();

/// MuJoCo's default warning handler prints to stdout, which would corrupt `--json`
/// output. Warnings are still counted in `mjData.warning`, which [`Sim::warnings`] reads.
unsafe extern "C" fn quiet_warning(_msg: *const c_char) {}

pub(crate) struct Sim {
    model: NonNull<ffi::mjModel>,
    data: NonNull<ffi::mjData>,
    nq: usize,
    nv: usize,
    nu: usize,
    state_size: usize,
}

// SAFETY: a Sim exclusively owns its model and data; MuJoCo keeps no thread-local state
// for them, so moving the pair to another thread is sound. It is not Sync.
unsafe impl Send for Sim {}

impl std::fmt::Debug for Sim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sim").field("nq", &self.nq).field("nv", &self.nv).field("nu", &self.nu).finish()
    }
}

impl Sim {
    /// Compiles an MJCF file. The error string is MuJoCo's own compiler message.
    pub(crate) fn load(path: &Path) -> Result<Sim, String> {
        INSTALL_WARNING_HANDLER.call_once(|| {
            // SAFETY: written once, before any simulation runs in this process.
            unsafe { ffi::mju_user_warning = Some(quiet_warning) };
        });
        let c_path =
            CString::new(path.as_os_str().as_encoded_bytes()).map_err(|_| "path contains a NUL byte".to_string())?;
        let mut err = [0 as c_char; 1024];
        // SAFETY: valid NUL-terminated path and error buffer of the stated size.
        let model = unsafe { ffi::mj_loadXML(c_path.as_ptr(), std::ptr::null(), err.as_mut_ptr(), err.len() as c_int) };
        let Some(model) = NonNull::new(model) else {
            // SAFETY: MuJoCo NUL-terminates the message within the buffer.
            let msg = unsafe { CStr::from_ptr(err.as_ptr()) }.to_string_lossy().into_owned();
            return Err(if msg.is_empty() { "MuJoCo could not load the model".into() } else { msg });
        };
        // SAFETY: model is a valid compiled model.
        let data = unsafe { ffi::mj_makeData(model.as_ptr()) };
        let Some(data) = NonNull::new(data) else {
            // SAFETY: we own the model and nothing else refers to it.
            unsafe { ffi::mj_deleteModel(model.as_ptr()) };
            return Err("MuJoCo could not allocate mjData".into());
        };
        // SAFETY: valid model.
        let (m, state_size) = unsafe { (model.as_ref(), ffi::mj_stateSize(model.as_ptr(), STATE_SPEC)) };
        Ok(Sim {
            model,
            data,
            nq: m.nq as usize,
            nv: m.nv as usize,
            nu: m.nu as usize,
            state_size: state_size as usize,
        })
    }

    fn m(&self) -> &ffi::mjModel {
        // SAFETY: the model lives as long as self and is only mutated through &mut self.
        unsafe { self.model.as_ref() }
    }

    fn d(&self) -> &ffi::mjData {
        // SAFETY: as for the model.
        unsafe { self.data.as_ref() }
    }

    pub(crate) fn nq(&self) -> usize {
        self.nq
    }
    pub(crate) fn nv(&self) -> usize {
        self.nv
    }
    pub(crate) fn nu(&self) -> usize {
        self.nu
    }
    pub(crate) fn nbody(&self) -> usize {
        self.m().nbody as usize
    }
    pub(crate) fn state_size(&self) -> usize {
        self.state_size
    }

    pub(crate) fn timestep(&self) -> f64 {
        self.m().opt.timestep
    }

    pub(crate) fn set_timestep(&mut self, h: f64) {
        // SAFETY: &mut self gives exclusive access to the model.
        unsafe { self.model.as_mut().opt.timestep = h };
    }

    pub(crate) fn time(&self) -> f64 {
        self.d().time
    }

    pub(crate) fn qpos(&self) -> &[f64] {
        // SAFETY: qpos has nq entries for the data's lifetime.
        unsafe { std::slice::from_raw_parts(self.d().qpos, self.nq) }
    }
    pub(crate) fn qvel(&self) -> &[f64] {
        // SAFETY: qvel has nv entries.
        unsafe { std::slice::from_raw_parts(self.d().qvel, self.nv) }
    }
    pub(crate) fn qpos_mut(&mut self) -> &mut [f64] {
        // SAFETY: exclusive through &mut self.
        unsafe { std::slice::from_raw_parts_mut(self.data.as_mut().qpos, self.nq) }
    }
    pub(crate) fn qvel_mut(&mut self) -> &mut [f64] {
        // SAFETY: exclusive through &mut self.
        unsafe { std::slice::from_raw_parts_mut(self.data.as_mut().qvel, self.nv) }
    }
    pub(crate) fn ctrl_mut(&mut self) -> &mut [f64] {
        // SAFETY: ctrl has nu entries.
        unsafe { std::slice::from_raw_parts_mut(self.data.as_mut().ctrl, self.nu) }
    }
    pub(crate) fn qpos0(&self) -> &[f64] {
        // SAFETY: model.qpos0 has nq entries.
        unsafe { std::slice::from_raw_parts(self.m().qpos0, self.nq) }
    }
    /// Cartesian frame positions, 3 per body (world first).
    pub(crate) fn xpos(&self) -> &[f64] {
        // SAFETY: xpos has 3·nbody entries.
        unsafe { std::slice::from_raw_parts(self.d().xpos, 3 * self.nbody()) }
    }
    /// Frame orientations as quaternions (w, x, y, z), 4 per body.
    pub(crate) fn xquat(&self) -> &[f64] {
        // SAFETY: xquat has 4·nbody entries.
        unsafe { std::slice::from_raw_parts(self.d().xquat, 4 * self.nbody()) }
    }
    /// Control ranges, (low, high) per actuator.
    pub(crate) fn ctrlrange(&self) -> &[f64] {
        // SAFETY: 2·nu entries.
        unsafe { std::slice::from_raw_parts(self.m().actuator_ctrlrange, 2 * self.nu) }
    }

    /// Every geom as a [`Visual`]: its type, size, pose in its body's frame and colour (the
    /// material's when it has one, as MuJoCo's renderer does).
    pub(crate) fn visuals(&self) -> Vec<Visual> {
        let m = self.m();
        let n = m.ngeom as usize;
        // SAFETY: the geom arrays hold ngeom entries of the documented widths, mat_rgba 4·nmat.
        let (kind, body, mat, size, pos, quat, rgba, mat_rgba) = unsafe {
            (
                std::slice::from_raw_parts(m.geom_type, n),
                std::slice::from_raw_parts(m.geom_bodyid, n),
                std::slice::from_raw_parts(m.geom_matid, n),
                std::slice::from_raw_parts(m.geom_size, 3 * n),
                std::slice::from_raw_parts(m.geom_pos, 3 * n),
                std::slice::from_raw_parts(m.geom_quat, 4 * n),
                std::slice::from_raw_parts(m.geom_rgba, 4 * n),
                std::slice::from_raw_parts(m.mat_rgba, 4 * m.nmat as usize),
            )
        };
        (0..n)
            .map(|g| {
                let s = &size[3 * g..3 * g + 3];
                let shape = match kind[g] {
                    k if k == ffi::mjtGeom::mjGEOM_PLANE as c_int => {
                        let half = |v: f64| if v > 0.0 { v } else { UNBOUNDED_PLANE_HALF };
                        Shape::Plane { half: [half(s[0]), half(s[1])] }
                    }
                    k if k == ffi::mjtGeom::mjGEOM_SPHERE as c_int => Shape::Sphere { radius: s[0] },
                    k if k == ffi::mjtGeom::mjGEOM_CAPSULE as c_int => {
                        Shape::Capsule { radius: s[0], half_length: s[1] }
                    }
                    k if k == ffi::mjtGeom::mjGEOM_ELLIPSOID as c_int => Shape::Ellipsoid { radii: [s[0], s[1], s[2]] },
                    k if k == ffi::mjtGeom::mjGEOM_CYLINDER as c_int => {
                        Shape::Cylinder { radius: s[0], half_length: s[1] }
                    }
                    // Boxes, and the types the shipped models do not use (meshes, height
                    // fields: MuJoCo's size is then their bounding box's half-extents).
                    _ => Shape::Box { half: [s[0], s[1], s[2]] },
                };
                let color = match usize::try_from(mat[g]) {
                    Ok(id) if 4 * id + 4 <= mat_rgba.len() => &mat_rgba[4 * id..4 * id + 4],
                    _ => &rgba[4 * g..4 * g + 4],
                };
                Visual {
                    name: self
                        .id_to_name(ffi::mjtObj::mjOBJ_GEOM, g)
                        .filter(|n| !n.is_empty())
                        .unwrap_or(format!("geom{g}")),
                    body: body[g] as usize,
                    shape,
                    pos: [pos[3 * g], pos[3 * g + 1], pos[3 * g + 2]],
                    quat: [quat[4 * g], quat[4 * g + 1], quat[4 * g + 2], quat[4 * g + 3]],
                    rgba: [color[0], color[1], color[2], color[3]],
                }
            })
            .collect()
    }

    /// Every body's name, world first (empty for unnamed bodies).
    pub(crate) fn body_names(&self) -> Vec<String> {
        (0..self.nbody()).map(|i| self.id_to_name(ffi::mjtObj::mjOBJ_BODY, i).unwrap_or_default()).collect()
    }

    /// An actuator's name, else "JOINT motor" after the joint it drives (gymnasium's models
    /// leave most actuators unnamed), else its index.
    pub(crate) fn actuator_label(&self, index: usize) -> String {
        let named = self.id_to_name(ffi::mjtObj::mjOBJ_ACTUATOR, index).filter(|n| !n.is_empty());
        let joint = || self.actuator_joint(index).and_then(|j| self.id_to_name(ffi::mjtObj::mjOBJ_JOINT, j));
        named.or_else(|| joint().map(|j| format!("{j} motor"))).unwrap_or_else(|| format!("#{index}"))
    }

    /// Integrates the current controls for `steps` steps of `h`, restoring the timestep
    /// `own` afterwards if `h` differs (the exact timing model's remainder step).
    pub(crate) fn integrate(&mut self, own: f64, steps: u32, h: f64) {
        if h != own {
            self.set_timestep(h);
        }
        for _ in 0..steps {
            self.step();
        }
        if h != own {
            self.set_timestep(own);
        }
    }

    pub(crate) fn name_to_id(&self, kind: ffi::mjtObj, name: &str) -> Option<usize> {
        let c = CString::new(name).ok()?;
        // SAFETY: valid model and NUL-terminated name.
        let id = unsafe { ffi::mj_name2id(self.model.as_ptr(), kind as c_int, c.as_ptr()) };
        (id >= 0).then_some(id as usize)
    }

    pub(crate) fn id_to_name(&self, kind: ffi::mjtObj, id: usize) -> Option<String> {
        // SAFETY: valid model; MuJoCo returns NULL for an id out of range.
        let p = unsafe { ffi::mj_id2name(self.model.as_ptr(), kind as c_int, id as c_int) };
        (!p.is_null()).then(|| unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
    }

    /// The joint an actuator drives (gymnasium's models leave most actuators unnamed).
    pub(crate) fn actuator_joint(&self, actuator: usize) -> Option<usize> {
        if actuator >= self.nu {
            return None;
        }
        // SAFETY: actuator_trnid has 2·nu entries.
        let id = unsafe { *self.m().actuator_trnid.add(2 * actuator) };
        (id >= 0).then_some(id as usize)
    }

    /// One of `mjData`'s (or `mjModel.body_mass`'s) arrays, whole and flat.
    pub(crate) fn array(&self, which: Array) -> &[f64] {
        let (m, d) = (self.m(), self.d());
        let (nbody, nv) = (m.nbody as usize, self.nv);
        let (ptr, len) = match which {
            Array::Qpos => (d.qpos, self.nq),
            Array::Qvel => (d.qvel, nv),
            Array::Ctrl => (d.ctrl, self.nu),
            Array::QfrcConstraint => (d.qfrc_constraint, nv),
            Array::QfrcActuator => (d.qfrc_actuator, nv),
            Array::Cinert => (d.cinert, 10 * nbody),
            Array::Cvel => (d.cvel, 6 * nbody),
            Array::CfrcExt => (d.cfrc_ext, 6 * nbody),
            Array::Sensordata => (d.sensordata, m.nsensordata as usize),
            Array::Xpos => (d.xpos, 3 * nbody),
            Array::Xipos => (d.xipos, 3 * nbody),
            Array::SiteXpos => (d.site_xpos, 3 * m.nsite as usize),
            Array::BodyMass => (m.body_mass, nbody),
        };
        if len == 0 {
            return &[];
        }
        // SAFETY: each array holds the documented number of entries for the pair's lifetime.
        unsafe { std::slice::from_raw_parts(ptr, len) }
    }

    /// `mj_rnePostConstraint`: fills `cfrc_ext` (and `cacc`, `cfrc_int`), as gymnasium does
    /// after every `do_simulation`.
    pub(crate) fn rne_post_constraint(&mut self) {
        // SAFETY: valid model/data pair.
        unsafe { ffi::mj_rnePostConstraint(self.model.as_ptr(), self.data.as_ptr()) };
    }

    pub(crate) fn reset_data(&mut self) {
        // SAFETY: valid model/data pair.
        unsafe { ffi::mj_resetData(self.model.as_ptr(), self.data.as_ptr()) };
    }

    pub(crate) fn forward(&mut self) {
        // SAFETY: valid model/data pair.
        unsafe { ffi::mj_forward(self.model.as_ptr(), self.data.as_ptr()) };
    }

    pub(crate) fn step(&mut self) {
        // SAFETY: valid model/data pair.
        unsafe { ffi::mj_step(self.model.as_ptr(), self.data.as_ptr()) };
    }

    /// Times MuJoCo flagged an unstable simulation (NaN/Inf/huge qacc) and reset it.
    pub(crate) fn divergences(&self) -> u64 {
        self.d().warning[ffi::mjtWarning::mjWARN_BADQACC as usize].number.max(0) as u64
    }

    pub(crate) fn clear_warnings(&mut self) {
        // SAFETY: exclusive through &mut self.
        for w in unsafe { self.data.as_mut() }.warning.iter_mut() {
            w.number = 0;
            w.lastinfo = 0;
        }
    }

    pub(crate) fn get_state(&self, out: &mut [f64]) {
        assert_eq!(out.len(), self.state_size);
        // SAFETY: out holds exactly mj_stateSize(STATE_SPEC) values.
        unsafe { ffi::mj_getState(self.model.as_ptr(), self.data.as_ptr(), out.as_mut_ptr(), STATE_SPEC) };
    }

    pub(crate) fn set_state(&mut self, state: &[f64]) {
        assert_eq!(state.len(), self.state_size);
        // SAFETY: state holds exactly mj_stateSize(STATE_SPEC) values.
        unsafe { ffi::mj_setState(self.model.as_ptr(), self.data.as_ptr(), state.as_ptr(), STATE_SPEC) };
    }
}

/// The arrays [`Sim::array`] reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Array {
    Qpos,
    Qvel,
    Ctrl,
    QfrcConstraint,
    QfrcActuator,
    Cinert,
    Cvel,
    CfrcExt,
    Sensordata,
    Xpos,
    Xipos,
    SiteXpos,
    BodyMass,
}

impl Drop for Sim {
    fn drop(&mut self) {
        // SAFETY: we own both; data first, as it was made from the model.
        unsafe {
            ffi::mj_deleteData(self.data.as_ptr());
            ffi::mj_deleteModel(self.model.as_ptr());
        }
    }
}

/// The version string of the linked libmujoco, e.g. "3.17.0".
pub fn mujoco_version() -> String {
    mujoco_rs::mujoco_version().to_string()
}
