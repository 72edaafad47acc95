//! FMI 3.0 co-simulation (`fmi3FunctionTypes.h`, FMI 3.0.1): every function
//! of the common and co-simulation interfaces; model exchange and scheduled
//! execution instantiate to NULL, and the calls this FMU has no use for
//! (clocks, events, derivatives, binaries) return fmi3Error with a message.
//! The model's Float64 variables are `fmi3Float64`, its Integers `fmi3Int32`;
//! value reference 0 is the independent variable `time`.

use std::ffi::{c_char, c_void, CString};

use plant_fmu::export::instance::Instance as Model;

use super::{
    c_message, free_state, get_state, instance_for, set_state, slice, slice_mut, text, with,
    Component, Log, Status, ERROR,
};

type Instance = *mut c_void;
type Vr = u32;
type FmuState = *mut c_void;
type LogMessage = unsafe extern "C" fn(*mut c_void, Status, *const c_char, *const c_char);

/// The value reference of the independent variable.
const TIME_VR: Vr = 0;

fn logger(log: Option<LogMessage>, env: *mut c_void) -> Log {
    Box::new(move |status, message| {
        let Some(log) = log else { return };
        let message = c_message(message);
        // SAFETY: the callback is the importer's, called as FMI 3.0 defines it.
        unsafe { log(env, status, c"logStatusError".as_ptr(), message.as_ptr()) }
    })
}

#[no_mangle]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi3SetDebugLogging(
    c: Instance,
    _logging_on: bool,
    _n: usize,
    _categories: *const *const c_char,
) -> Status {
    with(c, |_| Ok(()))
}

#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    _instance_name: *const c_char,
    instantiation_token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    _event_mode_used: bool,
    _early_return_allowed: bool,
    _required_intermediate: *const Vr,
    _n_required_intermediate: usize,
    environment: *mut c_void,
    log_message: Option<LogMessage>,
    _intermediate_update: *const c_void,
) -> Instance {
    let log = logger(log_message, environment);
    // SAFETY: an FMI string from the importer.
    let token = unsafe { text(instantiation_token) };
    match instance_for(&token) {
        Ok(instance) => Component::into_handle(instance, log),
        Err(refusal) => {
            log(ERROR, &refusal);
            std::ptr::null_mut()
        }
    }
}

/// An interface this FMU does not offer: NULL, with the reason logged.
unsafe fn refuse_instance(
    environment: *mut c_void,
    log: Option<LogMessage>,
    what: &str,
) -> Instance {
    logger(log, environment)(
        ERROR,
        &format!("{what} is not offered: this FMU is for co-simulation"),
    );
    std::ptr::null_mut()
}

#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateModelExchange(
    _instance_name: *const c_char,
    _token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    environment: *mut c_void,
    log_message: Option<LogMessage>,
) -> Instance {
    // SAFETY: the importer's callback.
    unsafe { refuse_instance(environment, log_message, "model exchange") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
    _instance_name: *const c_char,
    _token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    environment: *mut c_void,
    log_message: Option<LogMessage>,
    _clock_update: *const c_void,
    _lock_preemption: *const c_void,
    _unlock_preemption: *const c_void,
) -> Instance {
    // SAFETY: the importer's callback.
    unsafe { refuse_instance(environment, log_message, "scheduled execution") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3FreeInstance(c: Instance) {
    // SAFETY: a handle from fmi3InstantiateCoSimulation, freed once.
    unsafe { Component::free(c) }
}

#[no_mangle]
pub extern "C" fn fmi3EnterInitializationMode(
    c: Instance,
    _tolerance_defined: bool,
    _tolerance: f64,
    start_time: f64,
    _stop_time_defined: bool,
    _stop_time: f64,
) -> Status {
    with(c, |comp| {
        comp.instance.start_at(start_time)?;
        comp.instance.enter_initialization()
    })
}

#[no_mangle]
pub extern "C" fn fmi3ExitInitializationMode(c: Instance) -> Status {
    with(c, |comp| comp.instance.exit_initialization())
}

#[no_mangle]
pub extern "C" fn fmi3Terminate(c: Instance) -> Status {
    with(c, |comp| comp.instance.terminate())
}

#[no_mangle]
pub extern "C" fn fmi3Reset(c: Instance) -> Status {
    with(c, |comp| {
        comp.instance.reset();
        Ok(())
    })
}

/// Step mode is the only mode after initialization (no event mode is used).
#[no_mangle]
pub extern "C" fn fmi3EnterStepMode(c: Instance) -> Status {
    with(c, |_| Ok(()))
}

/// Float64 by value reference: reference 0 is the independent variable.
fn get_float64(instance: &mut Model, vr: Vr) -> Result<f64, String> {
    if vr == TIME_VR {
        Ok(instance.time_s())
    } else {
        instance.get_real(vr)
    }
}

fn set_float64(instance: &mut Model, vr: Vr, x: f64) -> Result<(), String> {
    if vr == TIME_VR {
        Err("time is the independent variable".into())
    } else {
        instance.set_real(vr, x)
    }
}

macro_rules! get_set_scalar {
    ($get:ident, $set:ident, $ty:ty, $iget:expr, $iset:expr) => {
        #[no_mangle]
        pub unsafe extern "C" fn $get(
            c: Instance,
            vr: *const Vr,
            nvr: usize,
            values: *mut $ty,
            n_values: usize,
        ) -> Status {
            with(c, |comp| {
                // SAFETY: nvr references, n_values values.
                let (vr, values) = unsafe { (slice(vr, nvr)?, slice_mut(values, n_values)?) };
                if vr.len() != values.len() {
                    return Err(
                        "every variable is a scalar: nValues must equal nValueReferences".into(),
                    );
                }
                for (r, v) in vr.iter().zip(values) {
                    *v = $iget(&mut comp.instance, *r)?;
                }
                Ok(())
            })
        }

        #[no_mangle]
        pub unsafe extern "C" fn $set(
            c: Instance,
            vr: *const Vr,
            nvr: usize,
            values: *const $ty,
            n_values: usize,
        ) -> Status {
            with(c, |comp| {
                // SAFETY: nvr references, n_values values.
                let (vr, values) = unsafe { (slice(vr, nvr)?, slice(values, n_values)?) };
                if vr.len() != values.len() {
                    return Err(
                        "every variable is a scalar: nValues must equal nValueReferences".into(),
                    );
                }
                for (r, v) in vr.iter().zip(values) {
                    $iset(&mut comp.instance, *r, *v)?;
                }
                Ok(())
            })
        }
    };
}

get_set_scalar!(
    fmi3GetFloat64,
    fmi3SetFloat64,
    f64,
    get_float64,
    set_float64
);
get_set_scalar!(
    fmi3GetInt32,
    fmi3SetInt32,
    i32,
    Model::get_integer,
    Model::set_integer
);
get_set_scalar!(
    fmi3GetBoolean,
    fmi3SetBoolean,
    bool,
    Model::get_boolean,
    Model::set_boolean
);

#[no_mangle]
pub unsafe extern "C" fn fmi3GetString(
    c: Instance,
    vr: *const Vr,
    nvr: usize,
    values: *mut *const c_char,
    n_values: usize,
) -> Status {
    with(c, |comp| {
        // SAFETY: nvr references, n_values values.
        let (vr, values) = unsafe { (slice(vr, nvr)?, slice_mut(values, n_values)?) };
        if vr.len() != values.len() {
            return Err("every variable is a scalar: nValues must equal nValueReferences".into());
        }
        comp.strings.clear();
        for r in vr {
            let s = comp.instance.get_string(*r)?;
            comp.strings
                .push(CString::new(s).map_err(|e| e.to_string())?);
        }
        for (v, s) in values.iter_mut().zip(&comp.strings) {
            *v = s.as_ptr();
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetString(
    c: Instance,
    vr: *const Vr,
    nvr: usize,
    values: *const *const c_char,
    n_values: usize,
) -> Status {
    with(c, |comp| {
        // SAFETY: nvr references, n_values values.
        let (vr, values) = unsafe { (slice(vr, nvr)?, slice(values, n_values)?) };
        if vr.len() != values.len() {
            return Err("every variable is a scalar: nValues must equal nValueReferences".into());
        }
        for (r, v) in vr.iter().zip(values) {
            if v.is_null() {
                return Err("null string".into());
            }
            // SAFETY: a non-null fmi3String is NUL-terminated.
            let s = unsafe { text(*v) };
            comp.instance.set_string(*r, &s)?;
        }
        Ok(())
    })
}

/// A get or set of `nvr` variables of type `name`, of which this FMU has none:
/// only the empty call is fine.
fn none_of(c: Instance, nvr: usize, name: &str) -> Status {
    with(c, |_| {
        if nvr == 0 {
            Ok(())
        } else {
            Err(format!("this FMU has no {name} variable"))
        }
    })
}

/// Get/set of a type the FMU has no variable of: only the empty call is fine.
macro_rules! no_variables_of {
    ($get:ident, $set:ident, $ty:ty, $name:literal) => {
        #[no_mangle]
        pub extern "C" fn $get(
            c: Instance,
            _vr: *const Vr,
            nvr: usize,
            _v: *mut $ty,
            _n: usize,
        ) -> Status {
            none_of(c, nvr, $name)
        }
        #[no_mangle]
        pub extern "C" fn $set(
            c: Instance,
            _vr: *const Vr,
            nvr: usize,
            _v: *const $ty,
            _n: usize,
        ) -> Status {
            none_of(c, nvr, $name)
        }
    };
}

no_variables_of!(fmi3GetFloat32, fmi3SetFloat32, f32, "Float32");
no_variables_of!(fmi3GetInt8, fmi3SetInt8, i8, "Int8");
no_variables_of!(fmi3GetUInt8, fmi3SetUInt8, u8, "UInt8");
no_variables_of!(fmi3GetInt16, fmi3SetInt16, i16, "Int16");
no_variables_of!(fmi3GetUInt16, fmi3SetUInt16, u16, "UInt16");
no_variables_of!(fmi3GetUInt32, fmi3SetUInt32, u32, "UInt32");
no_variables_of!(fmi3GetInt64, fmi3SetInt64, i64, "Int64");
no_variables_of!(fmi3GetUInt64, fmi3SetUInt64, u64, "UInt64");

#[no_mangle]
pub extern "C" fn fmi3GetBinary(
    c: Instance,
    _vr: *const Vr,
    nvr: usize,
    _sizes: *mut usize,
    _values: *mut *const u8,
    _n: usize,
) -> Status {
    none_of(c, nvr, "Binary")
}

#[no_mangle]
pub extern "C" fn fmi3SetBinary(
    c: Instance,
    _vr: *const Vr,
    nvr: usize,
    _sizes: *const usize,
    _values: *const *const u8,
    _n: usize,
) -> Status {
    none_of(c, nvr, "Binary")
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetFMUState(c: Instance, state: *mut FmuState) -> Status {
    // SAFETY: the importer's state slot.
    with(c, |comp| unsafe { get_state(comp, state) })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetFMUState(c: Instance, state: FmuState) -> Status {
    // SAFETY: a state from fmi3GetFMUState.
    with(c, |comp| unsafe { set_state(comp, state) })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3FreeFMUState(c: Instance, state: *mut FmuState) -> Status {
    with(c, |_| {
        // SAFETY: the importer's state slot.
        unsafe { free_state(state) };
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3DoStep(
    c: Instance,
    current_communication_point: f64,
    communication_step_size: f64,
    _no_set_fmu_state_prior: bool,
    event_handling_needed: *mut bool,
    terminate_simulation: *mut bool,
    early_return: *mut bool,
    last_successful_time: *mut f64,
) -> Status {
    with(c, |comp| {
        let r = comp
            .instance
            .do_step(current_communication_point, communication_step_size);
        // SAFETY: the importer's out-parameters (each may be null).
        unsafe {
            for flag in [event_handling_needed, terminate_simulation, early_return] {
                if !flag.is_null() {
                    *flag = false;
                }
            }
            if !last_successful_time.is_null() {
                *last_successful_time = comp.instance.time_s();
            }
        }
        r
    })
}

/// What this FMU does not do, each with its real parameter list.
macro_rules! unsupported {
    ($name:ident ( $($arg:ident : $ty:ty),* ), $what:literal) => {
        #[no_mangle]
        pub extern "C" fn $name(c: Instance, $($arg: $ty),*) -> Status {
            $(let _ = $arg;)*
            with(c, |_| Err(concat!($what, " is not supported by this FMU").into()))
        }
    };
}

unsupported!(fmi3EnterEventMode(), "event mode (the FMU has no events)");
unsupported!(
    fmi3EnterConfigurationMode(),
    "configuration mode (no structural parameters)"
);
unsupported!(
    fmi3ExitConfigurationMode(),
    "configuration mode (no structural parameters)"
);
unsupported!(fmi3EvaluateDiscreteStates(), "discrete states (none)");
unsupported!(
    fmi3UpdateDiscreteStates(a: *mut bool, b: *mut bool, d: *mut bool, e: *mut bool, f: *mut bool, t: *mut f64),
    "discrete states (none)"
);
unsupported!(fmi3GetClock(vr: *const Vr, n: usize, v: *mut bool), "clocks (none)");
unsupported!(fmi3SetClock(vr: *const Vr, n: usize, v: *const bool), "clocks (none)");
unsupported!(fmi3GetIntervalDecimal(vr: *const Vr, n: usize, i: *mut f64, q: *mut i32), "clocks (none)");
unsupported!(fmi3GetIntervalFraction(vr: *const Vr, n: usize, k: *mut u64, r: *mut u64, q: *mut i32), "clocks (none)");
unsupported!(fmi3GetShiftDecimal(vr: *const Vr, n: usize, s: *mut f64), "clocks (none)");
unsupported!(fmi3GetShiftFraction(vr: *const Vr, n: usize, k: *mut u64, r: *mut u64), "clocks (none)");
unsupported!(fmi3SetIntervalDecimal(vr: *const Vr, n: usize, i: *const f64), "clocks (none)");
unsupported!(fmi3SetIntervalFraction(vr: *const Vr, n: usize, k: *const u64, r: *const u64), "clocks (none)");
unsupported!(fmi3SetShiftDecimal(vr: *const Vr, n: usize, s: *const f64), "clocks (none)");
unsupported!(fmi3SetShiftFraction(vr: *const Vr, n: usize, k: *const u64, r: *const u64), "clocks (none)");
unsupported!(fmi3ActivateModelPartition(clock: Vr, t: f64), "scheduled execution");
unsupported!(fmi3GetNumberOfVariableDependencies(vr: Vr, n: *mut usize), "variable dependencies");
unsupported!(
    fmi3GetVariableDependencies(d: Vr, ed: *mut usize, i: *mut Vr, ei: *mut usize, k: *mut i32, n: usize),
    "variable dependencies"
);
unsupported!(fmi3SerializedFMUStateSize(s: FmuState, n: *mut usize), "serializing the FMU state");
unsupported!(fmi3SerializeFMUState(s: FmuState, b: *mut u8, n: usize), "serializing the FMU state");
unsupported!(fmi3DeserializeFMUState(b: *const u8, n: usize, s: *mut FmuState), "serializing the FMU state");
unsupported!(
    fmi3GetDirectionalDerivative(u: *const Vr, nu: usize, k: *const Vr, nk: usize, s: *const f64, ns: usize, r: *mut f64, nr: usize),
    "directional derivatives"
);
unsupported!(
    fmi3GetAdjointDerivative(u: *const Vr, nu: usize, k: *const Vr, nk: usize, s: *const f64, ns: usize, r: *mut f64, nr: usize),
    "adjoint derivatives"
);
unsupported!(
    fmi3GetOutputDerivatives(vr: *const Vr, n: usize, o: *const i32, v: *mut f64, nv: usize),
    "output derivatives (maxOutputDerivativeOrder is 0)"
);
unsupported!(fmi3EnterContinuousTimeMode(), "model exchange");
unsupported!(fmi3CompletedIntegratorStep(p: bool, e: *mut bool, t: *mut bool), "model exchange");
unsupported!(fmi3SetTime(t: f64), "model exchange");
unsupported!(fmi3SetContinuousStates(x: *const f64, n: usize), "model exchange");
unsupported!(fmi3GetContinuousStateDerivatives(x: *mut f64, n: usize), "model exchange");
unsupported!(fmi3GetEventIndicators(x: *mut f64, n: usize), "model exchange");
unsupported!(fmi3GetContinuousStates(x: *mut f64, n: usize), "model exchange");
unsupported!(fmi3GetNominalsOfContinuousStates(x: *mut f64, n: usize), "model exchange");
unsupported!(fmi3GetNumberOfEventIndicators(n: *mut usize), "model exchange");
unsupported!(fmi3GetNumberOfContinuousStates(n: *mut usize), "model exchange");
