//! The controller's side of the real-time loop for C and C++ programs: a shared library
//! (`libzo_controller.so`, header `include/zo_controller.h`) over the same client our own
//! controller process uses (`schedules::contract::ControllerLink`), so a controller written
//! in C keeps the contract of `schedules/IPC.md` without writing any Rust or iceoryx2 code.
//!
//! Errors never cross the boundary as panics: each call returns a status, and
//! `zo_last_error` says what went wrong on the calling thread.

use std::cell::RefCell;
use std::ffi::{CString, c_char, c_int};
use std::panic::{AssertUnwindSafe, catch_unwind};

use schedules::contract::{CONTRACT_VERSION, ControllerLink, Delivered, LinkConfig, Next};
use schedules::ipc::{TuningRequest, monotonic_ns, tune_current_thread};

/// A connection to a run (opaque to C).
#[derive(Debug)]
pub struct ZoLink {
    link: ControllerLink,
    /// The observation being answered, held in shared memory until the action is sent.
    current: Option<Delivered>,
}

/// One observation, as C reads it: `z` points into shared memory and stays valid until
/// the next `zo_send_action` or `zo_next_observation` on the same link.
#[repr(C)]
#[derive(Debug)]
pub struct ZoObservation {
    pub seq: u64,
    pub z: *const f64,
    pub z_len: u32,
    pub release_ns: u64,
    pub next_due_ns: u64,
    pub arrived_ns: u64,
}

pub const ZO_OK: c_int = 0;
pub const ZO_STOP: c_int = 1;
pub const ZO_TIMEOUT: c_int = 2;
pub const ZO_ERROR: c_int = -1;

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_error(message: impl std::fmt::Display) {
    let text = message.to_string().replace('\0', " ");
    LAST_ERROR.with(|e| *e.borrow_mut() = CString::new(text).expect("NULs were replaced"));
}

/// Runs `f`, turning an error or a panic into `fallback` and the thread's last error.
fn guarded<T>(fallback: T, f: impl FnOnce() -> Result<T, String>) -> T {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => v,
        Ok(Err(message)) => {
            set_error(message);
            fallback
        }
        Err(_) => {
            set_error("internal error (a panic in libzo_controller)");
            fallback
        }
    }
}

/// The contract version this library speaks.
#[unsafe(no_mangle)]
pub extern "C" fn zo_contract_version() -> u32 {
    CONTRACT_VERSION
}

/// CLOCK_MONOTONIC in ns: the clock of every timestamp in the messages.
#[unsafe(no_mangle)]
pub extern "C" fn zo_monotonic_ns() -> u64 {
    monotonic_ns()
}

/// The last error on this thread (empty if none); valid until the next failing call.
#[unsafe(no_mangle)]
pub extern "C" fn zo_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

/// Connects to the run named by the environment `zo` started this process with (ZO_SESSION
/// and the rest, schedules/IPC.md), tuning the calling thread as the built-in controller
/// does (timer slack 1 ns, SCHED_FIFO 50 where allowed, the CPU in ZO_CPU). NULL on error.
#[unsafe(no_mangle)]
pub extern "C" fn zo_connect() -> *mut ZoLink {
    guarded(std::ptr::null_mut(), || {
        let config = LinkConfig::from_env().map_err(|e| e.to_string())?;
        let cpu = match std::env::var(schedules::contract::ENV_CPU) {
            Ok(v) => Some(v.trim().parse::<usize>().map_err(|e| format!("ZO_CPU '{v}': {e}"))?),
            Err(_) => None,
        };
        tune_current_thread(&TuningRequest { cpu, ..TuningRequest::default() });
        let link = ControllerLink::connect(config).map_err(|e| e.to_string())?;
        Ok(Box::into_raw(Box::new(ZoLink { link, current: None })))
    })
}

/// # Safety
/// `link` is NULL or a pointer `zo_connect` returned and `zo_close` has not freed.
unsafe fn link_mut<'a>(link: *mut ZoLink) -> Result<&'a mut ZoLink, String> {
    // SAFETY: the caller's contract.
    unsafe { link.as_mut() }.ok_or_else(|| "a NULL link".to_string())
}

/// The observation width (z's entries) and the action width of the run; -1 for NULL.
///
/// # Safety
/// `link` is NULL or a live link.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn zo_obs_width(link: *const ZoLink) -> c_int {
    // SAFETY: NULL or a live link (the header's contract).
    unsafe { link.as_ref() }.map_or(-1, |l| l.link.config().obs_width as c_int)
}

/// # Safety
/// `link` is NULL or a live link.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn zo_act_width(link: *const ZoLink) -> c_int {
    // SAFETY: NULL or a live link (the header's contract).
    unsafe { link.as_ref() }.map_or(-1, |l| l.link.config().act_width as c_int)
}

/// Waits for the next observation until `deadline_ns` (CLOCK_MONOTONIC; 0: the run's
/// silence limit from now). ZO_OK fills `out`; ZO_STOP: the run is over (close and exit
/// 0); ZO_TIMEOUT: nothing by the deadline; ZO_ERROR: see zo_last_error.
///
/// # Safety
/// `link` as for every call; `out` is NULL or points to a writable `zo_observation`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn zo_next_observation(link: *mut ZoLink, deadline_ns: u64, out: *mut ZoObservation) -> c_int {
    guarded(ZO_ERROR, || {
        // SAFETY: the caller's contract.
        let l = unsafe { link_mut(link) }?;
        // SAFETY: the caller's contract.
        let out = unsafe { out.as_mut() }.ok_or("a NULL zo_observation")?;
        l.current = None;
        let deadline = match deadline_ns {
            0 => monotonic_ns() + l.link.config().timeout.as_nanos() as u64,
            d => d,
        };
        match l.link.next(deadline).map_err(|e| e.to_string())? {
            Next::Stop => Ok(ZO_STOP),
            Next::Timeout => Ok(ZO_TIMEOUT),
            Next::Observation(d) => {
                let o = &d.observation;
                let z = o.perturbed().map_err(|e| e.to_string())?;
                *out = ZoObservation {
                    seq: o.seq,
                    z: z.as_ptr(),
                    z_len: z.len() as u32,
                    release_ns: o.release_ns,
                    next_due_ns: o.next_due_ns,
                    arrived_ns: d.arrived_ns,
                };
                l.current = Some(d);
                Ok(ZO_OK)
            }
        }
    })
}

/// Sends the action answering the last observation (`len` must be the action width).
/// ZO_OK or ZO_ERROR.
///
/// # Safety
/// `link` as for every call; `action` points to `len` readable doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn zo_send_action(link: *mut ZoLink, action: *const f64, len: usize) -> c_int {
    guarded(ZO_ERROR, || {
        // SAFETY: the caller's contract.
        let l = unsafe { link_mut(link) }?;
        if action.is_null() {
            return Err("a NULL action".into());
        }
        // SAFETY: `action` points to `len` doubles (the caller's contract).
        let values = unsafe { std::slice::from_raw_parts(action, len) };
        // Its slot in shared memory is released first: the observation is answered.
        l.current = None;
        l.link.send(values).map_err(|e| e.to_string())?;
        Ok(ZO_OK)
    })
}

/// Closes the link and frees it (NULL is ignored).
///
/// # Safety
/// `link` is NULL or a live link, not used again afterwards.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn zo_close(link: *mut ZoLink) {
    if !link.is_null() {
        // SAFETY: it came from Box::into_raw in zo_connect (the caller's contract).
        drop(unsafe { Box::from_raw(link) });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::CStr;

    fn last_error() -> String {
        // SAFETY: zo_last_error returns a valid NUL-terminated string.
        unsafe { CStr::from_ptr(zo_last_error()) }.to_string_lossy().into_owned()
    }

    #[test]
    fn null_links_and_a_missing_environment_are_errors_not_crashes() {
        assert_eq!(zo_contract_version(), CONTRACT_VERSION);
        // SAFETY: NULL is allowed everywhere; nothing is dereferenced.
        unsafe {
            assert_eq!(zo_obs_width(std::ptr::null()), -1);
            assert_eq!(zo_act_width(std::ptr::null()), -1);
            let mut o =
                ZoObservation { seq: 0, z: std::ptr::null(), z_len: 0, release_ns: 0, next_due_ns: 0, arrived_ns: 0 };
            assert_eq!(zo_next_observation(std::ptr::null_mut(), 0, &mut o), ZO_ERROR);
            assert!(last_error().contains("NULL link"), "{}", last_error());
            assert_eq!(zo_send_action(std::ptr::null_mut(), [0.0].as_ptr(), 1), ZO_ERROR);
            zo_close(std::ptr::null_mut());
        }
        // The test runs outside zo: no ZO_* environment.
        if std::env::var_os(schedules::contract::ENV_CONTRACT_VERSION).is_none() {
            assert!(zo_connect().is_null());
            assert!(last_error().contains("ZO_CONTRACT_VERSION"), "{}", last_error());
        }
    }
}
