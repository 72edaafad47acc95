//! clutch-hil-client: the bus of a clutch-hil rig for an ECU written in C or
//! C++ (iceoryx2's own C binding for 0.10 is not published). Built by cargo
//! as `libclutch_hil_client.a` / `.so`; the C API is
//! `bus/include/clutch_hil_client.h`, the payloads `bus/include/clutch_hil_bus.h`.
//!
//! It attaches exactly as docs/bus.md says an outside process must: the
//! iceoryx2 root path, prefix, session and every service's settings come
//! from the run's `connect.json`, the payload types (and so their iceoryx2
//! type names, sizes and alignments) from `hil_core::msg`, which the C header
//! mirrors field by field (`bus/tests/abi.rs`). What the library adds to a
//! message is only its bookkeeping: `header.seq` (its own count per topic)
//! and `header.sent_ns` (CLOCK_MONOTONIC at send); everything else is the
//! caller's, so an ECU can also send a wrong ABI version or session (and
//! see the rig refuse it).
//!
//! Every function returns a status (`CLUTCH_HIL_OK` = 0, a negative
//! `CLUTCH_HIL_E_*` on failure, whose reason [`clutch_hil_last_error`]
//! gives) and never unwinds into C.

use std::cell::RefCell;
use std::ffi::{c_char, c_int, CStr, CString};
use std::path::Path;
use std::time::{Duration, Instant};

use hil_bus::connect::{ConnectInfo, ServiceInfo};
use hil_core::msg::{
    ClutchCommand, ControllerState, RigControl, Sensors, TimingReport, Validate, ABI_VERSION,
};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use serde_json::Value;

/// Success.
pub const CLUTCH_HIL_OK: c_int = 0;
/// connect.json or the run spec it names is missing or malformed.
pub const CLUTCH_HIL_E_CONNECT_JSON: c_int = -1;
/// The rig speaks another bus ABI version, or a service's type differs.
pub const CLUTCH_HIL_E_ABI: c_int = -2;
/// iceoryx2 refused (a node, a service, a port).
pub const CLUTCH_HIL_E_BUS: c_int = -3;
/// Nothing within the timeout.
pub const CLUTCH_HIL_E_TIMEOUT: c_int = -4;
/// A bad argument (a null pointer, an unknown key).
pub const CLUTCH_HIL_E_ARG: c_int = -5;
/// A send failed.
pub const CLUTCH_HIL_E_SEND: c_int = -6;

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_error(code: c_int, msg: impl Into<String>) -> c_int {
    let msg = msg.into().replace('\0', " ");
    LAST_ERROR.with(|e| *e.borrow_mut() = CString::new(msg).unwrap_or_default());
    code
}

type Sub<T> = Subscriber<ipc::Service, T, ()>;
type Pub<T> = Publisher<ipc::Service, T, ()>;

/// One ECU attached to one rig run (opaque to C).
pub struct Client {
    /// Keeps the ports alive; dropped last.
    _node: Node<ipc::Service>,
    sensors: Sub<Sensors>,
    control: Sub<RigControl>,
    command: Pub<ClutchCommand>,
    state: Pub<ControllerState>,
    report: Pub<TimingReport>,
    /// Lockstep only: `lockstep/controller_tick` and `lockstep/controller_done`.
    tick: Option<Listener<ipc::Service>>,
    done: Option<Notifier<ipc::Service>>,
    session_id: u64,
    plant_period_ns: u64,
    controller_period_ns: u64,
    mode: CString,
    spec: Value,
    /// The next `header.seq` per topic: command, state, report.
    seq: [u32; 3],
    rejected: u64,
    start_mono_ns: u64,
    stop: bool,
}

/// The settings connect.json gives for one service, checked against our type.
fn service_settings<'a, T: ZeroCopySend>(
    info: &'a ConnectInfo,
    name: &str,
    file: &Path,
) -> Result<&'a ServiceInfo, (c_int, String)> {
    let s = info.service(name).ok_or_else(|| {
        (
            CLUTCH_HIL_E_CONNECT_JSON,
            format!("{}: services: no \"{name}\"", file.display()),
        )
    })?;
    // SAFETY: type_name() only returns a &'static str.
    let ours = unsafe { <T as ZeroCopySend>::type_name() };
    let (size, align) = (std::mem::size_of::<T>(), std::mem::align_of::<T>());
    if (s.type_name.as_str(), s.size, s.alignment) != (ours, size, align) {
        return Err((
            CLUTCH_HIL_E_ABI,
            format!(
                "{name}: the rig's payload is {} ({} bytes, align {}), this library's {ours} ({size} bytes, align {align})",
                s.type_name, s.size, s.alignment
            ),
        ));
    }
    Ok(s)
}

fn bus_err(what: &str) -> impl Fn(&dyn std::fmt::Debug) -> (c_int, String) + '_ {
    move |e| (CLUTCH_HIL_E_BUS, format!("{what}: {e:?}"))
}

fn topic<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    info: &ConnectInfo,
    name: &str,
    file: &Path,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    (c_int, String),
> {
    let s = service_settings::<T>(info, name, file)?;
    let service_name = ServiceName::new(name).map_err(|e| bus_err(name)(&e))?;
    node.service_builder(&service_name)
        .publish_subscribe::<T>()
        .history_size(s.history_size)
        .subscriber_max_buffer_size(s.subscriber_max_buffer_size)
        .max_publishers(s.max_publishers)
        .max_subscribers(s.max_subscribers)
        .max_nodes(s.max_nodes)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| bus_err(&format!("opening {name}"))(&e))
}

fn event(
    node: &Node<ipc::Service>,
    info: &ConnectInfo,
    name: &str,
    file: &Path,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, (c_int, String)> {
    let e = info.event(name).ok_or_else(|| {
        (
            CLUTCH_HIL_E_CONNECT_JSON,
            format!("{}: events: no \"{name}\"", file.display()),
        )
    })?;
    let service_name = ServiceName::new(name).map_err(|e| bus_err(name)(&e))?;
    node.service_builder(&service_name)
        .event()
        .max_notifiers(e.max_notifiers)
        .max_listeners(e.max_listeners)
        .max_nodes(e.max_nodes)
        .event_id_max_value(e.event_id_max_value)
        .notifier_created_event(EventId::new(e.notifier_created_event))
        .notifier_dropped_event(EventId::new(e.notifier_dropped_event))
        .notifier_dead_event(EventId::new(e.notifier_dead_event))
        .open_or_create()
        .map_err(|e| bus_err(&format!("opening {name}"))(&e))
}

/// connect.json's ABI version alone: read before the rest, so a rig of
/// another ABI (whose file may differ) is named as such.
#[derive(serde::Deserialize)]
struct AbiOnly {
    abi_version: u32,
}

/// connect.json at `path` (its ABI version checked first) and the run spec
/// it names.
fn read_connect_json(path: &Path) -> Result<(ConnectInfo, Value), (c_int, String)> {
    let cj = |m: String| (CLUTCH_HIL_E_CONNECT_JSON, m);
    let text = std::fs::read_to_string(path).map_err(|e| cj(format!("{}: {e}", path.display())))?;
    let abi = serde_json::from_str::<AbiOnly>(&text)
        .map_err(|e| cj(format!("{}: {e}", path.display())))?
        .abi_version;
    if abi != ABI_VERSION {
        return Err((
            CLUTCH_HIL_E_ABI,
            format!("the rig speaks bus ABI {abi}, this library {ABI_VERSION}"),
        ));
    }
    let info = ConnectInfo::read(path).map_err(|e| cj(e.to_string()))?;
    let spec: Value = std::fs::read_to_string(&info.spec)
        .map_err(|e| e.to_string())
        .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
        .map_err(|e| cj(format!("{}: {e}", info.spec.display())))?;
    Ok((info, spec))
}

/// The ECU's iceoryx2 node `node_name`, in the rig's root path and prefix.
fn open_node(info: &ConnectInfo, node_name: &str) -> Result<Node<ipc::Service>, (c_int, String)> {
    let cj = |m: String| (CLUTCH_HIL_E_CONNECT_JSON, m);
    set_log_level_from_env_or(LogLevel::Error);
    let mut cfg = Config::default();
    let (root, prefix) = (&info.iceoryx2_root_path, &info.iceoryx2_prefix);
    cfg.global.set_root_path(
        &iceoryx2::prelude::Path::new(root.as_bytes())
            .map_err(|e| cj(format!("iceoryx2_root_path {root}: {e:?}")))?,
    );
    cfg.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(|e| cj(format!("iceoryx2_prefix {prefix}: {e:?}")))?;
    let name = NodeName::new(node_name).map_err(|e| bus_err("node name")(&e))?;
    NodeBuilder::new()
        .name(&name)
        .config(&cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| bus_err("creating the node")(&e))
}

/// Lockstep's tick listener and done notifier.
fn lockstep_events(
    node: &Node<ipc::Service>,
    info: &ConnectInfo,
    path: &Path,
) -> Result<(Listener<ipc::Service>, Notifier<ipc::Service>), (c_int, String)> {
    let tick = event(node, info, "lockstep/controller_tick", path)?
        .listener_builder()
        .create()
        .map_err(|e| bus_err("lockstep/controller_tick listener")(&e))?;
    let done = event(node, info, "lockstep/controller_done", path)?
        .notifier_builder()
        .create()
        .map_err(|e| bus_err("lockstep/controller_done notifier")(&e))?;
    Ok((tick, done))
}

/// A subscriber on topic `name`.
fn subscriber<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    info: &ConnectInfo,
    name: &str,
    path: &Path,
) -> Result<Sub<T>, (c_int, String)> {
    topic::<T>(node, info, name, path)?
        .subscriber_builder()
        .create()
        .map_err(|e| bus_err(&format!("{name} subscriber"))(&e))
}

/// A publisher on topic `name` that never blocks (`DiscardData`).
fn discarding_publisher<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    info: &ConnectInfo,
    name: &str,
    path: &Path,
) -> Result<Pub<T>, (c_int, String)> {
    topic::<T>(node, info, name, path)?
        .publisher_builder()
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .create()
        .map_err(|e| bus_err(&format!("{name} publisher"))(&e))
}

impl Client {
    fn connect(path: &Path, node_name: &str) -> Result<Client, (c_int, String)> {
        let (info, spec) = read_connect_json(path)?;
        let mode = info.mode.clone();
        let node = open_node(&info, node_name)?;
        // Lockstep: the tick listener exists before the command publisher
        // (the rig starts the run once it sees the publisher; the plant then
        // waits for the ECU's listener).
        let (tick, done) = if mode == "lockstep" {
            let (tick, done) = lockstep_events(&node, &info, path)?;
            (Some(tick), Some(done))
        } else {
            (None, None)
        };
        let sensors = subscriber::<Sensors>(&node, &info, "plant/sensors", path)?;
        let control = subscriber::<RigControl>(&node, &info, "rig/control", path)?;
        let state =
            discarding_publisher::<ControllerState>(&node, &info, "controller/state", path)?;
        let report = discarding_publisher::<TimingReport>(&node, &info, "timing/report", path)?;
        let command =
            discarding_publisher::<ClutchCommand>(&node, &info, "controller/command", path)?;
        Ok(Client {
            _node: node,
            sensors,
            control,
            command,
            state,
            report,
            tick,
            done,
            session_id: info.session_id,
            plant_period_ns: info.plant_period_ns,
            controller_period_ns: info.controller_period_ns,
            mode: CString::new(mode).unwrap_or_default(),
            spec,
            seq: [0; 3],
            rejected: 0,
            start_mono_ns: 0,
            stop: false,
        })
    }

    /// Drains rig/control: the announcement's ABI check, the start time, stop.
    fn poll_control(&mut self) -> Result<(), (c_int, String)> {
        loop {
            match self.control.receive() {
                Ok(Some(s)) => {
                    let c = *s.payload();
                    if c.abi_version != ABI_VERSION {
                        return Err((
                            CLUTCH_HIL_E_ABI,
                            format!(
                                "refused rig/control: the rig speaks bus ABI {}, this library {ABI_VERSION}",
                                c.abi_version
                            ),
                        ));
                    }
                    if c.validate(self.session_id).is_err() {
                        self.rejected += 1;
                        continue;
                    }
                    if c.start_mono_ns != 0 {
                        self.start_mono_ns = c.start_mono_ns;
                    }
                    self.stop |= c.stop == 1;
                }
                Ok(None) => return Ok(()),
                Err(e) => return Err(bus_err("receiving rig/control")(&e)),
            }
        }
    }

    fn stamp<T>(
        &mut self,
        topic: usize,
        msg: &mut T,
        header: fn(&mut T) -> &mut hil_core::msg::Header,
    ) {
        let h = header(msg);
        h.seq = self.seq[topic];
        h.sent_ns = hil_bus::rt::now_ns();
        self.seq[topic] = self.seq[topic].wrapping_add(1);
    }
}

/// Runs `f` on the client, turning a panic into an error code.
fn with_client(c: *mut Client, f: impl FnOnce(&mut Client) -> c_int) -> c_int {
    if c.is_null() {
        return set_error(CLUTCH_HIL_E_ARG, "null client");
    }
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        // SAFETY: a non-null client comes from clutch_hil_connect and is not
        // yet freed (the header's contract); one thread uses it at a time.
        f(unsafe { &mut *c })
    }))
    .unwrap_or_else(|_| set_error(CLUTCH_HIL_E_BUS, "internal error (panic)"))
}

fn cstr<'a>(p: *const c_char, what: &str) -> Result<&'a str, c_int> {
    if p.is_null() {
        return Err(set_error(CLUTCH_HIL_E_ARG, format!("{what}: null")));
    }
    // SAFETY: the caller passes a NUL-terminated string (the header's contract).
    unsafe { CStr::from_ptr(p) }
        .to_str()
        .map_err(|_| set_error(CLUTCH_HIL_E_ARG, format!("{what}: not UTF-8")))
}

/// The reason of the last failure on this thread ("" if none). Valid until
/// the next call of this library on this thread.
#[no_mangle]
pub extern "C" fn clutch_hil_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

/// Attach to the run described by `connect_json` (the file `rig run
/// --external controller` writes) as an ECU with iceoryx2 node name
/// `node_name`. Returns the client, or null (see [`clutch_hil_last_error`]).
///
/// # Safety
/// Both arguments are NUL-terminated strings.
#[no_mangle]
pub unsafe extern "C" fn clutch_hil_connect(
    connect_json: *const c_char,
    node_name: *const c_char,
) -> *mut Client {
    let (path, name) = match (
        cstr(connect_json, "connect_json"),
        cstr(node_name, "node_name"),
    ) {
        (Ok(p), Ok(n)) => (p, n),
        _ => return std::ptr::null_mut(),
    };
    match std::panic::catch_unwind(|| Client::connect(Path::new(path), name)) {
        Ok(Ok(c)) => Box::into_raw(Box::new(c)),
        Ok(Err((code, msg))) => {
            set_error(code, msg);
            std::ptr::null_mut()
        }
        Err(_) => {
            set_error(CLUTCH_HIL_E_BUS, "internal error (panic)");
            std::ptr::null_mut()
        }
    }
}

/// Detach and free the client (null is ignored).
///
/// # Safety
/// `c` comes from [`clutch_hil_connect`] and is not used afterwards.
#[no_mangle]
pub unsafe extern "C" fn clutch_hil_disconnect(c: *mut Client) {
    if !c.is_null() {
        // SAFETY: the pointer came from Box::into_raw in clutch_hil_connect.
        drop(unsafe { Box::from_raw(c) });
    }
}

/// The run's session id (copy it into every header you send).
///
/// # Safety
/// `c` is a live client.
#[no_mangle]
pub unsafe extern "C" fn clutch_hil_session_id(c: *const Client) -> u64 {
    // SAFETY: the caller passes a live client (or null, read as 0).
    unsafe { c.as_ref() }.map_or(0, |c| c.session_id)
}

/// The ECU period [ns] (`controller_period_ns` of connect.json).
///
/// # Safety
/// `c` is a live client.
#[no_mangle]
pub unsafe extern "C" fn clutch_hil_controller_period_ns(c: *const Client) -> u64 {
    // SAFETY: as above.
    unsafe { c.as_ref() }.map_or(0, |c| c.controller_period_ns)
}

/// The plant tick [ns] (`plant_period_ns`).
///
/// # Safety
/// `c` is a live client.
#[no_mangle]
pub unsafe extern "C" fn clutch_hil_plant_period_ns(c: *const Client) -> u64 {
    // SAFETY: as above.
    unsafe { c.as_ref() }.map_or(0, |c| c.plant_period_ns)
}

/// 1 in lockstep mode (wait with [`clutch_hil_wait_tick`]), 0 in realtime.
///
/// # Safety
/// `c` is a live client.
#[no_mangle]
pub unsafe extern "C" fn clutch_hil_is_lockstep(c: *const Client) -> c_int {
    // SAFETY: as above.
    unsafe { c.as_ref() }.map_or(0, |c| c_int::from(c.tick.is_some()))
}

/// The run's mode, "realtime" or "lockstep" (valid while the client lives).
///
/// # Safety
/// `c` is a live client.
#[no_mangle]
pub unsafe extern "C" fn clutch_hil_mode(c: *const Client) -> *const c_char {
    // SAFETY: as above.
    unsafe { c.as_ref() }.map_or(c"".as_ptr(), |c| c.mode.as_ptr())
}

/// A number of the run spec (`run.json`, which connect.json names) by its
/// dotted path, array elements by index: `params.clutch.mu_stick`,
/// `drive.gear`, `params.transmission.gear_ratios.1`. Booleans read as 0/1.
///
/// # Safety
/// `c` is a live client, `path` a NUL-terminated string, `out` writable.
#[no_mangle]
pub unsafe extern "C" fn clutch_hil_spec_number(
    c: *const Client,
    path: *const c_char,
    out: *mut f64,
) -> c_int {
    // SAFETY: the caller passes a live client (or null).
    let Some(c) = (unsafe { c.as_ref() }) else {
        return set_error(CLUTCH_HIL_E_ARG, "null client");
    };
    let key = match cstr(path, "path") {
        Ok(k) => k,
        Err(code) => return code,
    };
    if out.is_null() {
        return set_error(CLUTCH_HIL_E_ARG, "out: null");
    }
    let mut v = &c.spec;
    for part in key.split('.') {
        v = match v {
            Value::Array(a) => match part.parse::<usize>().ok().and_then(|i| a.get(i)) {
                Some(x) => x,
                None => {
                    return set_error(
                        CLUTCH_HIL_E_ARG,
                        format!("run spec: {key}: no element {part}"),
                    )
                }
            },
            Value::Object(o) => match o.get(part) {
                Some(x) => x,
                None => {
                    return set_error(CLUTCH_HIL_E_ARG, format!("run spec: {key}: no key {part}"))
                }
            },
            _ => {
                return set_error(
                    CLUTCH_HIL_E_ARG,
                    format!("run spec: {key}: {part} is inside a value"),
                )
            }
        };
    }
    let n = match v {
        Value::Number(n) => n.as_f64(),
        Value::Bool(b) => Some(f64::from(u8::from(*b))),
        _ => None,
    };
    match n {
        Some(x) => {
            // SAFETY: checked non-null; the caller passes writable memory.
            unsafe { *out = x };
            CLUTCH_HIL_OK
        }
        None => set_error(CLUTCH_HIL_E_ARG, format!("run spec: {key}: not a number")),
    }
}

/// The session handshake: reads the rig's announcement on rig/control
/// (refusing a rig of another ABI version: `CLUTCH_HIL_E_ABI`) and waits up
/// to `timeout_s` for the start time (CLOCK_MONOTONIC ns of tick 0, written
/// to `start_mono_ns`). Returns 1 if the rig stopped before the start.
///
/// # Safety
/// `c` is a live client; `start_mono_ns` writable or null.
#[no_mangle]
pub unsafe extern "C" fn clutch_hil_wait_start(
    c: *mut Client,
    timeout_s: f64,
    start_mono_ns: *mut u64,
) -> c_int {
    with_client(c, |c| {
        let t0 = Instant::now();
        loop {
            if let Err((code, m)) = c.poll_control() {
                return set_error(code, m);
            }
            if c.stop {
                return 1;
            }
            if c.start_mono_ns != 0 {
                if !start_mono_ns.is_null() {
                    // SAFETY: checked non-null; the caller passes writable memory.
                    unsafe { *start_mono_ns = c.start_mono_ns };
                }
                return CLUTCH_HIL_OK;
            }
            if t0.elapsed().as_secs_f64() > timeout_s {
                return set_error(
                    CLUTCH_HIL_E_TIMEOUT,
                    format!("no start from the rig within {timeout_s} s"),
                );
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    })
}

/// 1 once the rig has sent stop (or the plant ended a lockstep run), else 0.
///
/// # Safety
/// `c` is a live client.
#[no_mangle]
pub unsafe extern "C" fn clutch_hil_stop_requested(c: *mut Client) -> c_int {
    with_client(c, |c| match c.poll_control() {
        Ok(()) => c_int::from(c.stop),
        Err((code, m)) => set_error(code, m),
    })
}

/// The next valid sensor sample (of this session and ABI, finite, in range)
/// into `out`: returns 1, or 0 when none is pending. Invalid samples are
/// skipped and counted ([`clutch_hil_rejected`]). Call until 0 for the newest.
///
/// # Safety
/// `c` is a live client, `out` writable.
#[no_mangle]
pub unsafe extern "C" fn clutch_hil_receive_sensors(c: *mut Client, out: *mut Sensors) -> c_int {
    if out.is_null() {
        return set_error(CLUTCH_HIL_E_ARG, "out: null");
    }
    with_client(c, |c| loop {
        match c.sensors.receive() {
            Ok(Some(s)) => {
                let v = *s.payload();
                if v.validate(c.session_id).is_err() {
                    c.rejected += 1;
                    continue;
                }
                // SAFETY: checked non-null; the caller passes writable memory.
                unsafe { *out = v };
                return 1;
            }
            Ok(None) => return 0,
            Err(e) => {
                return set_error(CLUTCH_HIL_E_BUS, format!("receiving plant/sensors: {e:?}"))
            }
        }
    })
}

/// Sensor samples and control messages skipped as invalid so far.
///
/// # Safety
/// `c` is a live client.
#[no_mangle]
pub unsafe extern "C" fn clutch_hil_rejected(c: *const Client) -> u64 {
    // SAFETY: as above.
    unsafe { c.as_ref() }.map_or(0, |c| c.rejected)
}

macro_rules! publish_fn {
    ($(#[$doc:meta])* $name:ident, $ty:ty, $port:ident, $topic:literal, $i:literal) => {
        $(#[$doc])*
        ///
        /// The library sets `header.seq` (its own count on this topic, from
        /// 0) and `header.sent_ns` (now); every other field is the caller's.
        ///
        /// # Safety
        /// `c` is a live client, `msg` readable.
        #[no_mangle]
        pub unsafe extern "C" fn $name(c: *mut Client, msg: *const $ty) -> c_int {
            if msg.is_null() {
                return set_error(CLUTCH_HIL_E_ARG, "msg: null");
            }
            // SAFETY: checked non-null; the caller passes a readable message.
            let mut m = unsafe { *msg };
            with_client(c, |c| {
                c.stamp($i, &mut m, |m| &mut m.header);
                match c.$port.send_copy(m) {
                    Ok(_) => CLUTCH_HIL_OK,
                    Err(e) => set_error(CLUTCH_HIL_E_SEND, format!("{}: {e:?}", $topic)),
                }
            })
        }
    };
}

publish_fn!(
    /// Publish one command on controller/command.
    clutch_hil_publish_command, ClutchCommand, command, "controller/command", 0
);
publish_fn!(
    /// Publish the ECU's internals on controller/state (optional: for the trace
    /// and the metrics that need the ECU's mode).
    clutch_hil_publish_state, ControllerState, state, "controller/state", 1
);
publish_fn!(
    /// Publish a timing report on timing/report (process = CLUTCH_HIL_PROCESS_CONTROLLER;
    /// at least a final one with is_final = 1).
    clutch_hil_publish_timing_report, TimingReport, report, "timing/report", 2
);

/// Lockstep: wait up to `timeout_s` on lockstep/controller_tick, which the
/// plant notifies after publishing the sensors of each of the ECU's ticks.
/// Returns 1 when woken (read the sensors then), 2 when the plant announced
/// the end of the run (event id 251) or the rig sent stop, 0 on timeout.
/// Not in lockstep mode: `CLUTCH_HIL_E_ARG`.
///
/// # Safety
/// `c` is a live client.
#[no_mangle]
pub unsafe extern "C" fn clutch_hil_wait_tick(c: *mut Client, timeout_s: f64) -> c_int {
    with_client(c, |c| {
        let Some(listener) = &c.tick else {
            return set_error(CLUTCH_HIL_E_ARG, "not a lockstep run");
        };
        let stop_id = hil_bus::services::EVENT_ID_STOP;
        let (mut tick, mut end) = (false, false);
        // Events coalesce: drain everything pending; ids above the stop id
        // are iceoryx2's own notifier events.
        let r = listener.timed_wait(
            |a| {
                let id = a.id.as_value();
                tick |= id < stop_id;
                end |= id == stop_id;
            },
            Duration::from_secs_f64(timeout_s.max(0.0)),
        );
        if let Err(e) = r {
            return set_error(
                CLUTCH_HIL_E_BUS,
                format!("waiting on lockstep/controller_tick: {e:?}"),
            );
        }
        if let Err((code, m)) = c.poll_control() {
            return set_error(code, m);
        }
        if end || c.stop {
            2
        } else {
            c_int::from(tick)
        }
    })
}

/// Lockstep: tell the plant the command for plant tick `tick` is published
/// (lockstep/controller_done, event id `tick % 250`).
///
/// # Safety
/// `c` is a live client.
#[no_mangle]
pub unsafe extern "C" fn clutch_hil_notify_done(c: *mut Client, tick: u64) -> c_int {
    with_client(c, |c| {
        let Some(done) = &c.done else {
            return set_error(CLUTCH_HIL_E_ARG, "not a lockstep run");
        };
        match done.notify_with_custom_event_id(hil_bus::services::tick_event_id(tick)) {
            Ok(_) => CLUTCH_HIL_OK,
            Err(e) => set_error(
                CLUTCH_HIL_E_SEND,
                format!("lockstep/controller_done: {e:?}"),
            ),
        }
    })
}

/// CLOCK_MONOTONIC [ns], the clock of every stamp on the bus.
#[no_mangle]
pub extern "C" fn clutch_hil_now_ns() -> u64 {
    hil_bus::rt::now_ns()
}

/// Sleep until CLOCK_MONOTONIC `deadline_ns` (absolute; returns at once if past).
#[no_mangle]
pub extern "C" fn clutch_hil_sleep_until_ns(deadline_ns: u64) {
    hil_bus::rt::sleep_until_ns(deadline_ns)
}

/// The bus ABI version this library speaks (`CLUTCH_HIL_ABI_VERSION`).
#[no_mangle]
pub extern "C" fn clutch_hil_abi_version() -> u32 {
    ABI_VERSION
}
