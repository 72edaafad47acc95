//! `connect.json`: what a process outside the rig needs to attach to a run
//! (docs/bus.md, "Attaching an external process"). The rig writes it
//! ([`connect_info`]); the C client and every other reader read it back
//! through the same [`ConnectInfo`] ([`ConnectInfo::read`]), so a key is
//! spelled once.

use std::path::{Path, PathBuf};

use hil_core::msg::ABI_VERSION;
use hil_core::topology::TaskId;
use serde::{Deserialize, Serialize};

use crate::files::ReadError;
use crate::services::{self, topic, Topic};

/// One service as an external process must open it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ServiceInfo {
    pub name: String,
    pub type_name: String,
    pub size: usize,
    pub alignment: usize,
    pub history_size: usize,
    pub subscriber_max_buffer_size: usize,
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
}

fn service<T: Topic>() -> ServiceInfo {
    let s = T::SPEC;
    ServiceInfo {
        name: s.name.into(),
        // SAFETY: type_name() only returns a &'static str.
        type_name: unsafe { <T::Payload as iceoryx2::prelude::ZeroCopySend>::type_name() }.into(),
        size: std::mem::size_of::<T::Payload>(),
        alignment: std::mem::align_of::<T::Payload>(),
        history_size: s.history_size,
        subscriber_max_buffer_size: s.subscriber_max_buffer_size,
        max_publishers: s.max_publishers,
        max_subscribers: s.max_subscribers,
        max_nodes: s.max_nodes,
    }
}

/// What an external process needs to attach (`connect.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ConnectInfo {
    pub abi_version: u32,
    pub instance: String,
    /// iceoryx2 config: `global.root-path` and `global.prefix`.
    pub iceoryx2_root_path: String,
    pub iceoryx2_prefix: String,
    pub session_id: u64,
    pub mode: String,
    /// The resolved run spec (parameters an ECU may calibrate from).
    pub spec: PathBuf,
    pub external: Vec<String>,
    pub connect_timeout_s: f64,
    pub plant_period_ns: u64,
    pub controller_period_ns: u64,
    pub services: Vec<ServiceInfo>,
    /// The lockstep event services, with who notifies whom and their settings.
    pub events: Vec<EventInfo>,
    pub event_id_stop: usize,
    pub tick_event_id_modulus: u64,
}

/// One lockstep event service as an external process must open it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EventInfo {
    pub name: String,
    /// Who notifies, who listens, when (a sentence).
    pub notifier: String,
    pub listener: String,
    pub max_notifiers: usize,
    pub max_listeners: usize,
    pub max_nodes: usize,
    pub event_id_max_value: usize,
    pub notifier_created_event: usize,
    pub notifier_dropped_event: usize,
    pub notifier_dead_event: usize,
}

fn event_info(e: &services::EventSpec, notifier: &str, listener: &str) -> EventInfo {
    EventInfo {
        name: e.name.into(),
        notifier: notifier.into(),
        listener: listener.into(),
        max_notifiers: e.max_notifiers,
        max_listeners: e.max_listeners,
        max_nodes: e.max_nodes,
        event_id_max_value: services::EVENT_ID_MAX,
        notifier_created_event: services::EVENT_ID_NOTIFIER_CREATED,
        notifier_dropped_event: services::EVENT_ID_NOTIFIER_DROPPED,
        notifier_dead_event: services::EVENT_ID_NOTIFIER_DEAD,
    }
}

/// `connect.json` for a run of `instance` whose `external` tasks attach
/// from outside.
#[allow(clippy::too_many_arguments)]
pub fn connect_info(
    cfg: &iceoryx2::config::Config,
    instance: &str,
    session_id: u64,
    mode: &str,
    spec: &Path,
    external: &[TaskId],
    connect_timeout_s: f64,
    controller_period_ns: u64,
) -> ConnectInfo {
    use services::events;
    ConnectInfo {
        abi_version: ABI_VERSION,
        instance: instance.into(),
        iceoryx2_root_path: cfg.global.root_path().to_string(),
        iceoryx2_prefix: cfg.global.prefix.to_string(),
        session_id,
        mode: mode.into(),
        spec: spec.to_path_buf(),
        external: external.iter().map(|t| t.name().to_string()).collect(),
        connect_timeout_s,
        plant_period_ns: services::PLANT_PERIOD_NS,
        controller_period_ns,
        services: vec![
            service::<topic::PlantSensors>(),
            service::<topic::PlantState>(),
            service::<topic::ActuatorState>(),
            service::<topic::ControllerCommand>(),
            service::<topic::ControllerState>(),
            service::<topic::TimingReport>(),
            service::<topic::RigControl>(),
        ],
        events: vec![
            event_info(
                &events::PLANT_TICK,
                "plant: after publishing the sensors of every tick k (id k % 250; 251 at the end)",
                "actuator (and an ECU that wants every tick)",
            ),
            event_info(
                &events::CONTROLLER_TICK,
                "plant: after publishing the sensors of every ECU tick k (k a multiple of the ECU period; id k % 250; 251 at the end)",
                "the ECU, the rig's or an external one (the plant waits for two listeners on plant_tick and controller_tick together)",
            ),
            event_info(
                &events::ACTUATOR_DONE,
                "actuator: after publishing its state for tick k (id k % 250)",
                "plant",
            ),
            event_info(
                &events::CONTROLLER_DONE,
                "controller: after publishing its command for ECU tick k (id k % 250)",
                "plant",
            ),
            event_info(
                &events::VIEWER_DONE,
                "viewer: flow control, every 512 ticks",
                "plant",
            ),
        ],
        event_id_stop: services::EVENT_ID_STOP,
        tick_event_id_modulus: services::TICK_EVENT_ID_MODULUS,
    }
}

impl ConnectInfo {
    /// `connect.json` read back through the type that wrote it; an error
    /// names the file.
    pub fn read(path: &Path) -> Result<ConnectInfo, ReadError> {
        let text = std::fs::read_to_string(path).map_err(|e| ReadError::io(path, e))?;
        serde_json::from_str(&text).map_err(|e| ReadError::parse(path, e))
    }

    /// The service called `name`.
    pub fn service(&self, name: &str) -> Option<&ServiceInfo> {
        self.services.iter().find(|s| s.name == name)
    }

    /// The event service called `name`.
    pub fn event(&self, name: &str) -> Option<&EventInfo> {
        self.events.iter().find(|e| e.name == name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn connect_json_reads_back_as_written_and_a_damaged_one_names_the_file() {
        let dir = std::env::temp_dir().join(format!("hil-bus-connect-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("connect.json");
        let info = connect_info(
            &iceoryx2::config::Config::default(),
            "rig0",
            7,
            "lockstep",
            Path::new("run.json"),
            &[TaskId::Controller],
            30.0,
            services::CONTROLLER_PERIOD_NS,
        );
        crate::files::write_atomic(
            &path,
            serde_json::to_string_pretty(&info).unwrap().as_bytes(),
        )
        .unwrap();
        let back = ConnectInfo::read(&path).unwrap();
        assert_eq!(
            serde_json::to_value(&back).unwrap(),
            serde_json::to_value(&info).unwrap()
        );
        assert_eq!(back.external, ["controller"]);
        assert!(back.service(topic::PlantSensors::SPEC.name).is_some());
        assert!(back.event(services::events::CONTROLLER_TICK.name).is_some());
        std::fs::write(&path, "{\"abi_version\": 1}").unwrap();
        let e = ConnectInfo::read(&path).unwrap_err().to_string();
        assert!(
            e.starts_with(&format!("{}: not valid: ", path.display())),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
