//! The C ABI of the exported driveline FMU: FMI 2.0 co-simulation
//! (`fmi2.rs`, `binaries/linux64/clutch_driveline.so`) and FMI 3.0
//! co-simulation (`fmi3.rs`, `binaries/x86_64-linux/`), one library with
//! both function sets (their names differ). Every function converts
//! pointers and status codes and calls
//! [`plant_fmu::export::instance::Instance`], where the model and its life
//! cycle live; nothing else happens here.
//!
//! A call the instance refuses is logged through the importer's logger
//! (category `logStatusError`) and returns Error; a panic is caught and
//! returns Fatal, so none crosses the C boundary.

// Each exported function's contract is the FMI standard's for it: the
// pointers are the importer's, valid for the lengths it passes.
#![allow(clippy::missing_safety_doc)]

use std::ffi::{c_char, c_int, c_void, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

use plant_fmu::export::instance::Instance;

mod fmi2;
mod fmi3;

/// Status codes: the same numbers in FMI 2.0 and 3.0.
type Status = c_int;
const OK: Status = 0;
const DISCARD: Status = 2;
const ERROR: Status = 3;
const FATAL: Status = 4;

/// The importer's logger for one instance: (status, message).
type Log = Box<dyn Fn(Status, &str)>;

/// What an instance handle (`fmi2Component`, `fmi3Instance`) points to.
struct Component {
    instance: Instance,
    /// The importer's logger, for this instance.
    log: Log,
    /// Strings handed out by a get-string call (valid until the next one).
    strings: Vec<CString>,
}

impl Component {
    /// A new handle for `instance` (freed by [`Component::free`]).
    fn into_handle(instance: Instance, log: Log) -> *mut c_void {
        Box::into_raw(Box::new(Component {
            instance,
            log,
            strings: Vec::new(),
        })) as *mut c_void
    }

    /// Frees a handle made by [`Component::new`].
    unsafe fn free(c: *mut c_void) {
        if !c.is_null() {
            // SAFETY: the pointer came from Box::into_raw in `new` and is
            // freed once (the importer's contract).
            drop(unsafe { Box::from_raw(c as *mut Component) });
        }
    }
}

/// A message with no '%' read as a format and no NUL inside.
fn c_message(message: &str) -> CString {
    CString::new(message.replace('\0', " ")).expect("no NUL left")
}

/// Runs `f` on the component behind `c`: a refusal is logged and returns
/// Error, a panic Fatal.
fn with(c: *mut c_void, f: impl FnOnce(&mut Component) -> Result<(), String>) -> Status {
    if c.is_null() {
        return ERROR;
    }
    // SAFETY: a non-null handle is one an instantiate call returned (the
    // importer's contract), and calls on one instance are serialised.
    let comp = unsafe { &mut *(c as *mut Component) };
    match catch_unwind(AssertUnwindSafe(|| f(comp))) {
        Ok(Ok(())) => OK,
        Ok(Err(refusal)) => {
            (comp.log)(ERROR, &refusal);
            ERROR
        }
        Err(_) => {
            (comp.log)(FATAL, "internal error (panic)");
            FATAL
        }
    }
}

/// `n` elements at `p` (an empty slice for n = 0, whatever p is).
unsafe fn slice<'a, T>(p: *const T, n: usize) -> Result<&'a [T], String> {
    if n == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err("null array".into());
    }
    // SAFETY: the importer passes n valid elements at p.
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Result<&'a mut [T], String> {
    if n == 0 {
        return Ok(&mut []);
    }
    if p.is_null() {
        return Err("null array".into());
    }
    // SAFETY: as for `slice`, writable.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

/// A NUL-terminated string from C ("" for null).
unsafe fn text(p: *const c_char) -> String {
    if p.is_null() {
        String::new()
    } else {
        // SAFETY: a non-null FMI string is NUL-terminated.
        unsafe { std::ffi::CStr::from_ptr(p) }
            .to_string_lossy()
            .into_owned()
    }
}

/// A fresh instance for `token` (the model description's GUID or
/// instantiation token), or why not.
fn instance_for(token: &str) -> Result<Instance, String> {
    catch_unwind(|| Instance::for_token(token)).map_err(|_| "internal error (panic)".to_string())?
}

/// Copies the instance's state into an FMU state slot (null: a new one).
unsafe fn get_state(comp: &Component, state: *mut *mut c_void) -> Result<(), String> {
    if state.is_null() {
        return Err("null state pointer".into());
    }
    // SAFETY: state points to the importer's slot: null, or a state this
    // binary made earlier, which is overwritten in place.
    unsafe {
        if (*state).is_null() {
            *state = Box::into_raw(Box::new(comp.instance.clone())) as *mut c_void;
        } else {
            *(*state as *mut Instance) = comp.instance.clone();
        }
    }
    Ok(())
}

unsafe fn set_state(comp: &mut Component, state: *mut c_void) -> Result<(), String> {
    if state.is_null() {
        return Err("null state".into());
    }
    // SAFETY: a state made by `get_state` of this binary.
    comp.instance = unsafe { &*(state as *const Instance) }.clone();
    Ok(())
}

unsafe fn free_state(state: *mut *mut c_void) {
    if !state.is_null() {
        // SAFETY: a slot holding null or a state from `get_state`.
        unsafe {
            if !(*state).is_null() {
                drop(Box::from_raw(*state as *mut Instance));
            }
            *state = std::ptr::null_mut();
        }
    }
}
