//! The zenoh session each side opens: peer to peer over the one endpoint
//! given, with every kind of discovery off (no multicast scouting, no
//! gossip), so the rig listens on that address only and the ECU host
//! connects to it only and listens nowhere. A zenoh config file
//! (`--zenoh-config`, JSON5) is the base when given — that is where TLS
//! certificates and user/password authentication go (docs/bus.md, "Two
//! machines") —; the endpoint and discovery settings are applied over it.

use std::path::Path;

use crate::endpoint::Endpoint;
use crate::RemoteError;

/// Which side opens the session.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// Listens on the endpoint.
    Rig,
    /// Connects to it (retrying: the rig may start later, a link may drop).
    EcuHost,
}

pub fn config(
    side: Side,
    ep: &Endpoint,
    file: Option<&Path>,
) -> Result<zenoh::Config, RemoteError> {
    let mut c = match file {
        Some(p) => zenoh::Config::from_file(p).map_err(|e| RemoteError::Config {
            what: p.display().to_string(),
            reason: e.to_string(),
        })?,
        None => zenoh::Config::default(),
    };
    let locator = serde_json::to_string(&[ep.locator()]).expect("a string list");
    let mut set = |key: &str, value: &str| {
        c.insert_json5(key, value).map_err(|e| RemoteError::Config {
            what: format!("zenoh config {key}"),
            reason: e.to_string(),
        })
    };
    set("mode", "\"peer\"")?;
    set("scouting/multicast/enabled", "false")?;
    set("scouting/gossip/enabled", "false")?;
    match side {
        Side::Rig => {
            set("listen/endpoints", &locator)?;
            set("connect/endpoints", "[]")?;
        }
        Side::EcuHost => {
            set("listen/endpoints", "[]")?;
            set("connect/endpoints", &locator)?;
            // Open even while the rig is not there yet; keep retrying, fast,
            // so a link that comes back is used at once.
            set("connect/exit_on_failure", "false")?;
            set("connect/timeout_ms", "0")?;
            set(
                "connect/retry",
                r#"{"period_init_ms": 50, "period_max_ms": 500, "period_increase_factor": 2}"#,
            )?;
        }
    }
    Ok(c)
}

/// Opens the session (zenoh runs its own threads).
pub fn open(side: Side, ep: &Endpoint, file: Option<&Path>) -> Result<zenoh::Session, RemoteError> {
    use zenoh::Wait as _;
    let c = config(side, ep, file)?;
    zenoh::open(c).wait().map_err(|e| RemoteError::Open {
        endpoint: ep.to_string(),
        reason: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rig_listens_on_the_endpoint_only_and_discovers_nothing() {
        let ep: Endpoint = "tcp/127.0.0.1:7447".parse().unwrap();
        let c = config(Side::Rig, &ep, None).unwrap();
        let get = |k: &str| c.get_json(k).unwrap();
        assert_eq!(get("listen/endpoints"), r#"["tcp/127.0.0.1:7447"]"#);
        assert_eq!(get("connect/endpoints"), "[]");
        assert_eq!(get("scouting/multicast/enabled"), "false");
        assert_eq!(get("scouting/gossip/enabled"), "false");
        let e = config(Side::EcuHost, &ep, None).unwrap();
        assert_eq!(e.get_json("listen/endpoints").unwrap(), "[]");
        assert_eq!(
            e.get_json("connect/endpoints").unwrap(),
            r#"["tcp/127.0.0.1:7447"]"#
        );
    }

    #[test]
    fn a_bad_config_file_is_named() {
        let ep: Endpoint = "tcp/127.0.0.1:7447".parse().unwrap();
        let e = config(Side::Rig, &ep, Some(Path::new("/no/such/zenoh.json5"))).unwrap_err();
        assert!(e.to_string().starts_with("/no/such/zenoh.json5: "), "{e}");
    }
}
