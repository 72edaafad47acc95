//! The FMI 2.0 co-simulation C ABI of the exported driveline FMU
//! (`binaries/linux64/clutch_driveline.so`). Every function converts
//! pointers and status codes and calls [`plant_fmu::export::instance::Instance`],
//! where the model and its life cycle live; nothing else happens here.
//!
//! Written against the FMI 2.0.4 headers (`fmi2FunctionTypes.h`,
//! `fmi2TypesPlatform.h`: "default" platform, `fmi2Boolean` an int). A call
//! the instance refuses is logged through the importer's logger (category
//! `logStatusError`) and returns `fmi2Error`; a panic is caught and returns
//! `fmi2Fatal`, so none crosses the C boundary.

// Each exported function's contract is the FMI 2.0 standard's for it: the
// pointers are the importer's, valid for the lengths it passes.
#![allow(clippy::missing_safety_doc)]

use std::ffi::{c_char, c_int, c_uint, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

use plant_fmu::export::instance::{Instance, Phase};

type Fmi2Component = *mut c_void;
type Fmi2Status = c_int;
type Fmi2Boolean = c_int;
type Fmi2ValueReference = c_uint;
type Fmi2FmuState = *mut c_void;

const OK: Fmi2Status = 0;
const DISCARD: Fmi2Status = 2;
const ERROR: Fmi2Status = 3;
const FATAL: Fmi2Status = 4;
const CO_SIMULATION: c_int = 1;

type Logger =
    unsafe extern "C" fn(*mut c_void, *const c_char, Fmi2Status, *const c_char, *const c_char, ...);

/// `fmi2CallbackFunctions`.
#[repr(C)]
pub struct CallbackFunctions {
    logger: Option<Logger>,
    allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    step_finished: Option<unsafe extern "C" fn(*mut c_void, Fmi2Status)>,
    component_environment: *mut c_void,
}

/// What an `fmi2Component` points to.
struct Component {
    instance: Instance,
    name: CString,
    logger: Option<Logger>,
    environment: *mut c_void,
    /// Strings handed out by fmi2GetString (valid until the next call).
    strings: Vec<CString>,
}

impl Component {
    fn log_error(&self, message: &str) {
        log(self.logger, self.environment, &self.name, ERROR, message);
    }
}

fn log(logger: Option<Logger>, env: *mut c_void, name: &CStr, status: Fmi2Status, message: &str) {
    let Some(logger) = logger else { return };
    let message = CString::new(message.replace('\0', " ")).expect("no NUL left");
    // SAFETY: the logger is the importer's, called as FMI 2.0 defines it; the
    // message goes through "%s", so no '%' in it is read as a format.
    unsafe {
        logger(
            env,
            name.as_ptr(),
            status,
            c"logStatusError".as_ptr(),
            c"%s".as_ptr(),
            message.as_ptr(),
        )
    }
}

/// Runs `f` on the component behind `c`: a refusal is logged and returns
/// `fmi2Error`, a panic `fmi2Fatal`.
fn with(c: Fmi2Component, f: impl FnOnce(&mut Component) -> Result<(), String>) -> Fmi2Status {
    if c.is_null() {
        return ERROR;
    }
    // SAFETY: a non-null component is one fmi2Instantiate returned (the
    // importer's contract), and FMI calls on one component are serialised.
    let comp = unsafe { &mut *(c as *mut Component) };
    match catch_unwind(AssertUnwindSafe(|| f(comp))) {
        Ok(Ok(())) => OK,
        Ok(Err(refusal)) => {
            comp.log_error(&refusal);
            ERROR
        }
        Err(_) => {
            comp.log_error("internal error (panic)");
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
    // SAFETY: the importer passes n valid elements at p (FMI 2.0).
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

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    fmu_guid: *const c_char,
    _resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: Fmi2Boolean,
    _logging_on: Fmi2Boolean,
) -> Fmi2Component {
    let text = |p: *const c_char| {
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: a non-null fmi2String is a NUL-terminated string.
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    let (logger, environment) = if functions.is_null() {
        (None, std::ptr::null_mut())
    } else {
        // SAFETY: the callbacks struct is the importer's, valid for this call.
        let f = unsafe { &*functions };
        (f.logger, f.component_environment)
    };
    let name = CString::new(text(instance_name)).unwrap_or_default();
    let result = catch_unwind(|| {
        let instance = Instance::new();
        let guid = text(fmu_guid);
        if fmu_type != CO_SIMULATION {
            return Err("this FMU is for co-simulation only".to_string());
        }
        if guid != instance.guid() {
            return Err(format!(
                "GUID {guid} is not this binary's {} (another model description)",
                instance.guid()
            ));
        }
        Ok(instance)
    });
    match result {
        Ok(Ok(instance)) => Box::into_raw(Box::new(Component {
            instance,
            name,
            logger,
            environment,
            strings: Vec::new(),
        })) as Fmi2Component,
        Ok(Err(refusal)) => {
            log(logger, environment, &name, ERROR, &refusal);
            std::ptr::null_mut()
        }
        Err(_) => std::ptr::null_mut(),
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: Fmi2Component) {
    if !c.is_null() {
        // SAFETY: the pointer came from Box::into_raw in fmi2Instantiate and
        // is freed once (the importer's contract).
        drop(unsafe { Box::from_raw(c as *mut Component) });
    }
}

#[no_mangle]
pub extern "C" fn fmi2SetDebugLogging(
    c: Fmi2Component,
    _logging_on: Fmi2Boolean,
    _n_categories: usize,
    _categories: *const *const c_char,
) -> Fmi2Status {
    // Errors are always logged; there is nothing else to log.
    with(c, |_| Ok(()))
}

#[no_mangle]
pub extern "C" fn fmi2SetupExperiment(
    c: Fmi2Component,
    _tolerance_defined: Fmi2Boolean,
    _tolerance: f64,
    start_time: f64,
    _stop_time_defined: Fmi2Boolean,
    _stop_time: f64,
) -> Fmi2Status {
    with(c, |comp| {
        if comp.instance.phase() != Phase::Instantiated {
            return Err("fmi2SetupExperiment is allowed only after instantiation".into());
        }
        if start_time != 0.0 {
            // The driveline's time only counts ticks; say so rather than shift.
            return Err(format!("startTime must be 0 (the plant starts at its equilibrium at t = 0), got {start_time}"));
        }
        Ok(())
    })
}

#[no_mangle]
pub extern "C" fn fmi2EnterInitializationMode(c: Fmi2Component) -> Fmi2Status {
    with(c, |comp| comp.instance.enter_initialization())
}

#[no_mangle]
pub extern "C" fn fmi2ExitInitializationMode(c: Fmi2Component) -> Fmi2Status {
    with(c, |comp| comp.instance.exit_initialization())
}

#[no_mangle]
pub extern "C" fn fmi2Terminate(c: Fmi2Component) -> Fmi2Status {
    with(c, |comp| comp.instance.terminate())
}

#[no_mangle]
pub extern "C" fn fmi2Reset(c: Fmi2Component) -> Fmi2Status {
    with(c, |comp| {
        comp.instance.reset();
        Ok(())
    })
}

macro_rules! get_set {
    ($get:ident, $set:ident, $ty:ty, $iget:ident, $iset:ident, $to:expr, $from:expr) => {
        #[no_mangle]
        pub unsafe extern "C" fn $get(
            c: Fmi2Component,
            vr: *const Fmi2ValueReference,
            nvr: usize,
            value: *mut $ty,
        ) -> Fmi2Status {
            with(c, |comp| {
                // SAFETY: nvr elements at vr and value (FMI 2.0).
                let (vr, value) = unsafe { (slice(vr, nvr)?, slice_mut(value, nvr)?) };
                for (r, v) in vr.iter().zip(value) {
                    *v = $to(comp.instance.$iget(*r)?);
                }
                Ok(())
            })
        }

        #[no_mangle]
        pub unsafe extern "C" fn $set(
            c: Fmi2Component,
            vr: *const Fmi2ValueReference,
            nvr: usize,
            value: *const $ty,
        ) -> Fmi2Status {
            with(c, |comp| {
                // SAFETY: nvr elements at vr and value (FMI 2.0).
                let (vr, value) = unsafe { (slice(vr, nvr)?, slice(value, nvr)?) };
                for (r, v) in vr.iter().zip(value) {
                    comp.instance.$iset(*r, $from(*v))?;
                }
                Ok(())
            })
        }
    };
}

get_set!(
    fmi2GetReal,
    fmi2SetReal,
    f64,
    get_real,
    set_real,
    |x| x,
    |x| x
);
get_set!(
    fmi2GetInteger,
    fmi2SetInteger,
    c_int,
    get_integer,
    set_integer,
    |x| x,
    |x| x
);
get_set!(
    fmi2GetBoolean,
    fmi2SetBoolean,
    Fmi2Boolean,
    get_boolean,
    set_boolean,
    |b: bool| Fmi2Boolean::from(b),
    |b: Fmi2Boolean| b != 0
);

#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut *const c_char,
) -> Fmi2Status {
    with(c, |comp| {
        // SAFETY: nvr elements at vr and value (FMI 2.0).
        let (vr, value) = unsafe { (slice(vr, nvr)?, slice_mut(value, nvr)?) };
        comp.strings.clear();
        for r in vr {
            let s = comp.instance.get_string(*r)?;
            comp.strings
                .push(CString::new(s).map_err(|e| e.to_string())?);
        }
        for (v, s) in value.iter_mut().zip(&comp.strings) {
            *v = s.as_ptr();
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const *const c_char,
) -> Fmi2Status {
    with(c, |comp| {
        // SAFETY: nvr elements at vr and value (FMI 2.0).
        let (vr, value) = unsafe { (slice(vr, nvr)?, slice(value, nvr)?) };
        for (r, v) in vr.iter().zip(value) {
            if v.is_null() {
                return Err("null string".into());
            }
            // SAFETY: a non-null fmi2String is a NUL-terminated string.
            let s = unsafe { CStr::from_ptr(*v) }.to_string_lossy().into_owned();
            comp.instance.set_string(*r, &s)?;
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: Fmi2Component, state: *mut Fmi2FmuState) -> Fmi2Status {
    with(c, |comp| {
        if state.is_null() {
            return Err("null state pointer".into());
        }
        // SAFETY: state points to the importer's fmi2FMUstate slot: null, or
        // a state this binary made earlier, which is overwritten in place.
        unsafe {
            if (*state).is_null() {
                *state = Box::into_raw(Box::new(comp.instance.clone())) as Fmi2FmuState;
            } else {
                *(*state as *mut Instance) = comp.instance.clone();
            }
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: Fmi2Component, state: Fmi2FmuState) -> Fmi2Status {
    with(c, |comp| {
        if state.is_null() {
            return Err("null state".into());
        }
        // SAFETY: a state made by fmi2GetFMUstate of this binary.
        comp.instance = unsafe { &*(state as *const Instance) }.clone();
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(
    c: Fmi2Component,
    state: *mut Fmi2FmuState,
) -> Fmi2Status {
    with(c, |_| {
        if !state.is_null() {
            // SAFETY: a slot holding null or a state from fmi2GetFMUstate.
            unsafe {
                if !(*state).is_null() {
                    drop(Box::from_raw(*state as *mut Instance));
                }
                *state = std::ptr::null_mut();
            }
        }
        Ok(())
    })
}

/// The capabilities the model description declares false.
macro_rules! unsupported {
    ($name:ident ( $($arg:ident : $ty:ty),* ), $what:literal) => {
        #[no_mangle]
        pub extern "C" fn $name(c: Fmi2Component, $($arg: $ty),*) -> Fmi2Status {
            $(let _ = $arg;)*
            with(c, |_| Err(concat!($what, " is not supported by this FMU").into()))
        }
    };
}

unsupported!(fmi2SerializedFMUstateSize(s: Fmi2FmuState, size: *mut usize), "serializing the FMU state");
unsupported!(fmi2SerializeFMUstate(s: Fmi2FmuState, b: *mut c_char, n: usize), "serializing the FMU state");
unsupported!(fmi2DeSerializeFMUstate(b: *const c_char, n: usize, s: *mut Fmi2FmuState), "serializing the FMU state");
unsupported!(
    fmi2GetDirectionalDerivative(u: *const Fmi2ValueReference, nu: usize, k: *const Fmi2ValueReference, nk: usize, dk: *const f64, du: *mut f64),
    "directional derivatives"
);
unsupported!(
    fmi2SetRealInputDerivatives(vr: *const Fmi2ValueReference, n: usize, order: *const c_int, v: *const f64),
    "input derivatives (canInterpolateInputs is false)"
);
unsupported!(
    fmi2GetRealOutputDerivatives(vr: *const Fmi2ValueReference, n: usize, order: *const c_int, v: *mut f64),
    "output derivatives (maxOutputDerivativeOrder is 0)"
);
unsupported!(fmi2CancelStep(), "fmi2CancelStep (the step is synchronous)");

#[no_mangle]
pub extern "C" fn fmi2DoStep(
    c: Fmi2Component,
    current_communication_point: f64,
    communication_step_size: f64,
    _no_set_fmu_state_prior: Fmi2Boolean,
) -> Fmi2Status {
    with(c, |comp| {
        let r = comp
            .instance
            .do_step(current_communication_point, communication_step_size);
        if r.is_err() && comp.instance.phase() == Phase::Stepping {
            comp.instance.fail();
        }
        r
    })
}

/// The asynchronous-step queries: the step is synchronous, so there is no
/// status to give (fmi2Discard, as FMI 2.0 says for that case).
macro_rules! no_status {
    ($name:ident, $ty:ty) => {
        #[no_mangle]
        pub extern "C" fn $name(c: Fmi2Component, _kind: c_int, _value: *mut $ty) -> Fmi2Status {
            if c.is_null() {
                ERROR
            } else {
                DISCARD
            }
        }
    };
}

no_status!(fmi2GetStatus, Fmi2Status);
no_status!(fmi2GetRealStatus, f64);
no_status!(fmi2GetIntegerStatus, c_int);
no_status!(fmi2GetBooleanStatus, Fmi2Boolean);
no_status!(fmi2GetStringStatus, *const c_char);
