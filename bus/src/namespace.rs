//! The namespace of one rig instance (`crate::services`' "Namespaces" and
//! "Per-user runtime directory"): instance ids and their iceoryx2 prefixes,
//! this user's runtime directory, the instance's iceoryx2 config, its nodes
//! and the clean-up of dead ones. Re-exported by [`crate::services`].

use std::sync::Once;

use iceoryx2::node::{NodeCleanupFailure, NodeView};
use iceoryx2::prelude::*;

use crate::services::{ice, BusError};

pub const INSTANCE_ID_MAX_LEN: usize = 32;

/// Checks an instance id: 1..=32 characters from `[A-Za-z0-9_-]`.
pub fn validate_instance_id(id: &str) -> Result<(), BusError> {
    let err = |reason| {
        Err(BusError::InvalidInstanceId {
            id: id.to_string(),
            reason,
        })
    };
    if id.is_empty() {
        return err("must not be empty");
    }
    if id.len() > INSTANCE_ID_MAX_LEN {
        return err("must be at most 32 characters");
    }
    if !id
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
    {
        return err("may only contain A-Z, a-z, 0-9, '_' and '-'");
    }
    Ok(())
}

/// The real user id of this process.
pub fn uid() -> u32 {
    // SAFETY: getuid cannot fail.
    unsafe { libc::getuid() }
}

/// The iceoryx2 file prefix of an instance of this user: `clutch-hil.<uid>.<id>.`.
pub fn instance_prefix(instance_id: &str) -> String {
    format!("clutch-hil.{}.{instance_id}.", uid())
}

/// This user's clutch-hil runtime directory, `<tmp>/clutch-hil-<uid>/`
/// (`<tmp>` = `$TMPDIR` or `/tmp`), created with mode 0700 if missing. An
/// existing one must be a real directory owned by this user (not a symlink);
/// group/other permissions are removed. Errors name the path.
pub fn runtime_dir() -> Result<std::path::PathBuf, BusError> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
    let path = std::env::temp_dir().join(format!("clutch-hil-{}", uid()));
    let err = |reason: String| BusError::RuntimeDir {
        path: path.display().to_string(),
        reason,
    };
    match std::fs::DirBuilder::new().mode(0o700).create(&path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(err(format!("cannot create: {e}"))),
    }
    let meta = std::fs::symlink_metadata(&path).map_err(|e| err(e.to_string()))?;
    if !meta.file_type().is_dir() {
        return Err(err("exists and is not a directory (remove it)".into()));
    }
    if meta.uid() != uid() {
        return Err(err(format!(
            "owned by uid {}, not by this user (uid {}): remove it or set TMPDIR",
            meta.uid(),
            uid()
        )));
    }
    if meta.mode() & 0o077 != 0 {
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o700))
            .map_err(|e| err(format!("cannot chmod 0700: {e}")))?;
    }
    Ok(path)
}

/// A sub-directory of [`runtime_dir`] (e.g. `locks`), created 0700 if missing.
pub fn runtime_subdir(name: &str) -> Result<std::path::PathBuf, BusError> {
    use std::os::unix::fs::DirBuilderExt;
    let path = runtime_dir()?.join(name);
    match std::fs::DirBuilder::new().mode(0o700).create(&path) {
        Ok(()) => Ok(path),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(path),
        Err(e) => Err(BusError::RuntimeDir {
            path: path.display().to_string(),
            reason: format!("cannot create: {e}"),
        }),
    }
}

/// The iceoryx2 root directory of this user (inside [`runtime_dir`]; kept
/// short: iceoryx2's event sockets live there and socket paths are limited to
/// 108 bytes).
pub fn iceoryx_root() -> Result<std::path::PathBuf, BusError> {
    runtime_subdir("iox2")
}

/// Sets iceoryx2's log level to `Error` once per process (an `IOX2_LOG_LEVEL`
/// environment variable still wins). Without it, iceoryx2 prints "No config
/// file was loaded" on every start. Called by [`instance_config`].
pub fn quiet_iceoryx_logs() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| set_log_level_from_env_or(LogLevel::Error));
}

/// The iceoryx2 config of one rig instance: the global config (an iceoryx2
/// config file is honoured if present) with the instance's own prefix. Pass
/// it everywhere — nodes, [`cleanup_stale`], [`list_nodes`].
pub fn instance_config(instance_id: &str) -> Result<Config, BusError> {
    validate_instance_id(instance_id)?;
    quiet_iceoryx_logs();
    let mut cfg = Config::global_config().clone();
    let prefix = instance_prefix(instance_id);
    cfg.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| BusError::InvalidName {
        what: "instance prefix",
        name: prefix.clone(),
        reason: format!("{e:?}"),
    })?;
    let root = iceoryx_root()?;
    // iceoryx2 wants a trailing separator on directories.
    let root_s = format!("{}/", root.display());
    let root_path =
        iceoryx2::prelude::Path::new(root_s.as_bytes()).map_err(|e| BusError::RuntimeDir {
            path: root_s.clone(),
            reason: format!("not usable as the iceoryx2 root ({e:?})"),
        })?;
    cfg.global.set_root_path(&root_path);
    Ok(cfg)
}

/// Liveness of a node as iceoryx2 sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeLiveness {
    Alive,
    /// Its process died without cleaning up (SIGKILL, crash).
    Dead,
    /// No permission to tell.
    Inaccessible,
    /// Inconsistent resources.
    Undefined,
}

/// One node of an instance.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    pub name: Option<String>,
    pub pid: Option<i32>,
    pub liveness: NodeLiveness,
}

/// All nodes of the instance `cfg` belongs to.
pub fn list_nodes(cfg: &Config) -> Result<Vec<NodeInfo>, BusError> {
    let mut out = Vec::new();
    Node::<ipc::Service>::list(cfg, |state| {
        let (liveness, details) = match &state {
            NodeState::Alive(v) => (NodeLiveness::Alive, v.details().clone()),
            NodeState::Dead(v) => (NodeLiveness::Dead, v.details().clone()),
            NodeState::Inaccessible(_) => (NodeLiveness::Inaccessible, None),
            NodeState::Undefined(_) => (NodeLiveness::Undefined, None),
        };
        out.push(NodeInfo {
            name: details.as_ref().map(|d| d.name().as_str().to_string()),
            pid: details.as_ref().map(|d| d.process_id().value()),
            liveness,
        });
        CallbackProgression::Continue
    })
    .map_err(ice("listing iceoryx2 nodes"))?;
    Ok(out)
}

/// What [`cleanup_stale`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CleanupReport {
    /// Dead nodes whose resources were removed.
    pub removed: usize,
    /// Dead nodes that could not be cleaned (permissions, version mismatch).
    pub failed: usize,
}

/// Removes the resources of dead nodes of this instance (e.g. left by a
/// SIGKILLed earlier run). Dead nodes someone else is already cleaning are
/// skipped silently. Note: a child that died but was never reaped (zombie)
/// still looks alive — reap children first.
pub fn cleanup_stale(cfg: &Config) -> Result<CleanupReport, BusError> {
    let mut report = CleanupReport::default();
    Node::<ipc::Service>::list(cfg, |state| {
        if let NodeState::Dead(view) = state {
            match view.try_remove_stale_resources() {
                Ok(()) => report.removed += 1,
                Err(NodeCleanupFailure::ResourcesAlreadyCleanedUp)
                | Err(NodeCleanupFailure::AnotherInstanceIsCleaningUpTheNode) => {}
                Err(_) => report.failed += 1,
            }
        }
        CallbackProgression::Continue
    })
    .map_err(ice("listing iceoryx2 nodes for clean-up"))?;
    Ok(report)
}
