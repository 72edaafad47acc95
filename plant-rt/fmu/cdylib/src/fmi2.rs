//! FMI 2.0 co-simulation (`fmi2FunctionTypes.h`, FMI 2.0.4; the "default"
//! types platform: `fmi2Boolean` an int).

use std::ffi::{c_char, c_int, c_uint, c_void, CString};
use std::panic::catch_unwind;

use plant_fmu::export::instance::Phase;

use super::{
    c_message, free_state, get_state, instance_for, set_state, slice, slice_mut, text, with,
    Component, Log, Status, DISCARD, ERROR,
};

type Fmi2Component = *mut c_void;
type Fmi2Boolean = c_int;
type Fmi2ValueReference = c_uint;
type Fmi2FmuState = *mut c_void;

const CO_SIMULATION: c_int = 1;

type Logger =
    unsafe extern "C" fn(*mut c_void, *const c_char, Status, *const c_char, *const c_char, ...);

/// `fmi2CallbackFunctions`.
#[repr(C)]
pub struct CallbackFunctions {
    logger: Option<Logger>,
    allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    step_finished: Option<unsafe extern "C" fn(*mut c_void, Status)>,
    component_environment: *mut c_void,
}

/// The importer's logger as a closure (a no-op without one).
fn logger(logger: Option<Logger>, env: *mut c_void, name: CString) -> Log {
    Box::new(move |status, message| {
        let Some(logger) = logger else { return };
        let message = c_message(message);
        // SAFETY: the logger is the importer's, called as FMI 2.0 defines
        // it; the message goes through "%s", so no '%' in it is a format.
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
    })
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
    let (log, environment) = if functions.is_null() {
        (None, std::ptr::null_mut())
    } else {
        // SAFETY: the callbacks struct is the importer's, valid for this call.
        let f = unsafe { &*functions };
        (f.logger, f.component_environment)
    };
    // SAFETY: FMI strings from the importer.
    let (name, guid) = unsafe { (text(instance_name), text(fmu_guid)) };
    let log = logger(log, environment, CString::new(name).unwrap_or_default());
    let instance = if fmu_type != CO_SIMULATION {
        Err("this FMU is for co-simulation only".to_string())
    } else {
        instance_for(&guid)
    };
    match instance {
        Ok(instance) => Component::into_handle(instance, log),
        Err(refusal) => {
            let _ = catch_unwind(std::panic::AssertUnwindSafe(|| log(ERROR, &refusal)));
            std::ptr::null_mut()
        }
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: Fmi2Component) {
    // SAFETY: a handle from fmi2Instantiate, freed once.
    unsafe { Component::free(c) }
}

#[no_mangle]
pub extern "C" fn fmi2SetDebugLogging(
    c: Fmi2Component,
    _logging_on: Fmi2Boolean,
    _n_categories: usize,
    _categories: *const *const c_char,
) -> Status {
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
) -> Status {
    with(c, |comp| {
        if comp.instance.phase() != Phase::Instantiated {
            return Err("fmi2SetupExperiment is allowed only after instantiation".into());
        }
        comp.instance.start_at(start_time)
    })
}

#[no_mangle]
pub extern "C" fn fmi2EnterInitializationMode(c: Fmi2Component) -> Status {
    with(c, |comp| comp.instance.enter_initialization())
}

#[no_mangle]
pub extern "C" fn fmi2ExitInitializationMode(c: Fmi2Component) -> Status {
    with(c, |comp| comp.instance.exit_initialization())
}

#[no_mangle]
pub extern "C" fn fmi2Terminate(c: Fmi2Component) -> Status {
    with(c, |comp| comp.instance.terminate())
}

#[no_mangle]
pub extern "C" fn fmi2Reset(c: Fmi2Component) -> Status {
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
        ) -> Status {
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
        ) -> Status {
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
) -> Status {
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
) -> Status {
    with(c, |comp| {
        // SAFETY: nvr elements at vr and value (FMI 2.0).
        let (vr, value) = unsafe { (slice(vr, nvr)?, slice(value, nvr)?) };
        for (r, v) in vr.iter().zip(value) {
            if v.is_null() {
                return Err("null string".into());
            }
            // SAFETY: a non-null fmi2String is NUL-terminated.
            let s = unsafe { text(*v) };
            comp.instance.set_string(*r, &s)?;
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: Fmi2Component, state: *mut Fmi2FmuState) -> Status {
    // SAFETY: the importer's state slot.
    with(c, |comp| unsafe { get_state(comp, state) })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: Fmi2Component, state: Fmi2FmuState) -> Status {
    // SAFETY: a state from fmi2GetFMUstate.
    with(c, |comp| unsafe { set_state(comp, state) })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: Fmi2Component, state: *mut Fmi2FmuState) -> Status {
    with(c, |_| {
        // SAFETY: the importer's state slot.
        unsafe { free_state(state) };
        Ok(())
    })
}

/// The capabilities the model description declares false.
macro_rules! unsupported {
    ($name:ident ( $($arg:ident : $ty:ty),* ), $what:literal) => {
        #[no_mangle]
        pub extern "C" fn $name(c: Fmi2Component, $($arg: $ty),*) -> Status {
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
) -> Status {
    with(c, |comp| {
        comp.instance
            .do_step(current_communication_point, communication_step_size)
    })
}

/// The asynchronous-step queries: the step is synchronous, so there is no
/// status to give (fmi2Discard, as FMI 2.0 says for that case).
macro_rules! no_status {
    ($name:ident, $ty:ty) => {
        #[no_mangle]
        pub extern "C" fn $name(c: Fmi2Component, _kind: c_int, _value: *mut $ty) -> Status {
            if c.is_null() {
                ERROR
            } else {
                DISCARD
            }
        }
    };
}

no_status!(fmi2GetStatus, Status);
no_status!(fmi2GetRealStatus, f64);
no_status!(fmi2GetIntegerStatus, c_int);
no_status!(fmi2GetBooleanStatus, Fmi2Boolean);
no_status!(fmi2GetStringStatus, *const c_char);
