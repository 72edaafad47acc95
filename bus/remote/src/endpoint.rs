//! `tcp/ADDR:PORT`: where the rig listens and the ECU host connects (zenoh's
//! locator syntax). The rig listens on exactly this address: an unspecified
//! address (`0.0.0.0`, `[::]`) would accept every network the host is on and
//! is refused.

use std::fmt;
use std::net::{IpAddr, SocketAddr};

/// A parsed `tcp/ADDR:PORT` (or `tls/ADDR:PORT` with the `tls` feature).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Endpoint {
    pub scheme: Scheme,
    pub addr: SocketAddr,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scheme {
    Tcp,
    Tls,
}

impl Scheme {
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Tcp => "tcp",
            Scheme::Tls => "tls",
        }
    }
}

impl fmt::Display for Endpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.scheme.name(), self.addr)
    }
}

impl std::str::FromStr for Endpoint {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (scheme, rest) = s
            .split_once('/')
            .ok_or_else(|| format!("\"{s}\": expected tcp/ADDR:PORT"))?;
        let scheme = match scheme {
            "tcp" => Scheme::Tcp,
            "tls" if cfg!(feature = "tls") => Scheme::Tls,
            "tls" => {
                return Err(format!(
                    "\"{s}\": this rig was built without TLS (build with --features hil-remote/tls)"
                ))
            }
            other => return Err(format!("\"{s}\": unknown transport \"{other}\" (tcp)")),
        };
        let addr: SocketAddr = rest.parse().map_err(|_| {
            format!("\"{s}\": \"{rest}\" is not an IP address and port (e.g. 10.0.0.1:7447)")
        })?;
        if addr.port() == 0 {
            return Err(format!(
                "\"{s}\": port 0 (give the port the ECU host connects to)"
            ));
        }
        Ok(Endpoint { scheme, addr })
    }
}

impl Endpoint {
    /// For a listening rig: one address, never every interface.
    pub fn check_listen(&self) -> Result<(), String> {
        let unspecified = match self.addr.ip() {
            IpAddr::V4(a) => a.is_unspecified(),
            IpAddr::V6(a) => a.is_unspecified(),
        };
        if unspecified {
            return Err(format!(
                "\"{self}\": listen on one address of the network the ECU is on, not on every interface"
            ));
        }
        Ok(())
    }

    /// zenoh's locator for this endpoint.
    pub fn locator(&self) -> String {
        self.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_tcp_and_names_what_is_wrong() {
        let e: Endpoint = "tcp/10.0.0.1:7447".parse().unwrap();
        assert_eq!(e.to_string(), "tcp/10.0.0.1:7447");
        assert_eq!(e.locator(), "tcp/10.0.0.1:7447");
        let v6: Endpoint = "tcp/[::1]:7447".parse().unwrap();
        assert_eq!(v6.to_string(), "tcp/[::1]:7447");
        for (bad, says) in [
            ("10.0.0.1:7447", "expected tcp/ADDR:PORT"),
            ("udp/10.0.0.1:7447", "unknown transport \"udp\""),
            ("tcp/localhost:7447", "not an IP address and port"),
            ("tcp/10.0.0.1", "not an IP address and port"),
            ("tcp/10.0.0.1:0", "port 0"),
        ] {
            let e = bad.parse::<Endpoint>().unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }

    #[test]
    fn a_rig_never_listens_on_every_interface() {
        for any in ["tcp/0.0.0.0:7447", "tcp/[::]:7447"] {
            let e: Endpoint = any.parse().unwrap();
            assert!(e
                .check_listen()
                .unwrap_err()
                .contains("not on every interface"));
        }
        let one: Endpoint = "tcp/127.0.0.1:7447".parse().unwrap();
        one.check_listen().unwrap();
    }
}
