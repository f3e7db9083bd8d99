//! Which `Host` a request may name. A web page can point a DNS name it controls at
//! 127.0.0.1 (DNS rebinding); the browser then treats the API as that page's own origin
//! and sends its requests with `Host: the-page's-name`. Answering only to the names and
//! addresses this server really is closes that door, token or not.
//!
//! Allowed: the bound address itself; `localhost` and every loopback address when bound
//! to loopback; any IP address when bound to every interface (an address is never a
//! rebinding, only a name is); and the names in `server.allowed_hosts`. A port, when the
//! `Host` has one, must be the one the server listens on (or the one an allowed name
//! gives).

use std::net::{IpAddr, SocketAddr};
use thiserror::Error;

/// A `Host` value (or `server.allowed_hosts` entry) that is not `name[:port]`.
#[derive(Debug, Error, PartialEq)]
#[error(
    "'{value}' is not a host like 'ripley.local', 'ripley.local:8080' or '[::1]:8080': {problem}"
)]
pub struct BadHost {
    /// What was given.
    pub value: String,
    /// What is wrong with it.
    pub problem: &'static str,
}

/// A host with an optional port, the host lower-cased (IPv6 in brackets).
#[derive(Clone, Debug, PartialEq)]
pub struct Authority {
    /// The name or address, lower case; an IPv6 address keeps its brackets.
    pub host: String,
    /// The port, when given.
    pub port: Option<u16>,
}

impl Authority {
    /// Parses `name`, `name:port`, `1.2.3.4:port`, `[::1]:port`.
    pub fn parse(value: &str) -> Result<Self, BadHost> {
        let bad = |problem| BadHost {
            value: value.to_string(),
            problem,
        };
        let (host, port) = if let Some(rest) = value.strip_prefix('[') {
            let (inside, after) = rest.split_once(']').ok_or(bad("an unclosed '['"))?;
            if inside.parse::<std::net::Ipv6Addr>().is_err() {
                return Err(bad("not an IPv6 address inside the brackets"));
            }
            let port = match after {
                "" => None,
                p => Some(p.strip_prefix(':').ok_or(bad("text after ']'"))?),
            };
            (format!("[{inside}]"), port)
        } else {
            match value.split_once(':') {
                Some((h, p)) => (h.to_string(), Some(p)),
                None => (value.to_string(), None),
            }
        };
        let port = port
            .map(|p| p.parse::<u16>().map_err(|_| bad("the port is not 0-65535")))
            .transpose()?;
        let name_ok = |c: char| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_');
        if host.is_empty() {
            return Err(bad("no host"));
        }
        if !host.starts_with('[') && !host.chars().all(name_ok) {
            return Err(bad(
                "a host name has only letters, digits, '.', '-' and '_'",
            ));
        }
        Ok(Self {
            host: host.to_ascii_lowercase(),
            port,
        })
    }

    fn ip(&self) -> Option<IpAddr> {
        let bare = self
            .host
            .strip_prefix('[')
            .and_then(|h| h.strip_suffix(']'))
            .unwrap_or(&self.host);
        bare.parse().ok()
    }
}

/// The hosts a server bound to one address answers to.
#[derive(Clone, Debug)]
pub struct HostPolicy {
    bound: SocketAddr,
    names: Vec<Authority>,
}

impl HostPolicy {
    /// The policy of a server listening on `bound` with `server.allowed_hosts`.
    pub fn new(bound: SocketAddr, allowed_hosts: &[String]) -> Result<Self, BadHost> {
        let names = allowed_hosts
            .iter()
            .map(|h| Authority::parse(h))
            .collect::<Result<_, _>>()?;
        Ok(Self { bound, names })
    }

    /// The address the server listens on.
    pub fn bound(&self) -> SocketAddr {
        self.bound
    }

    /// Whether a request naming `host` (a `Host` header value) is for this server.
    pub fn allows(&self, host: &str) -> bool {
        let Ok(given) = Authority::parse(host) else {
            return false;
        };
        let our_port = given.port.is_none_or(|p| p == self.bound.port());
        let listed = self
            .names
            .iter()
            .any(|n| n.host == given.host && n.port.is_none_or(|p| Some(p) == given.port));
        let bound_ip = self.bound.ip();
        let ours = match given.ip() {
            Some(ip) => {
                ip == bound_ip
                    || bound_ip.is_unspecified()
                    || (bound_ip.is_loopback() && ip.is_loopback())
            }
            None => {
                given.host == "localhost" && (bound_ip.is_loopback() || bound_ip.is_unspecified())
            }
        };
        listed || (ours && our_port)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy(bound: &str, names: &[&str]) -> HostPolicy {
        let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
        HostPolicy::new(bound.parse().unwrap(), &names).unwrap()
    }

    #[test]
    fn loopback_answers_to_loopback_names_on_its_port() {
        let p = policy("127.0.0.1:8080", &[]);
        for host in [
            "127.0.0.1:8080",
            "127.0.0.1",
            "localhost:8080",
            "LOCALHOST:8080",
            "[::1]:8080",
            "127.0.0.2:8080",
        ] {
            assert!(p.allows(host), "{host}");
        }
        for host in [
            "evil.example:8080",
            "evil.example",
            "localhost.evil.example:8080",
            "127.0.0.1:8081",
            "192.168.1.7:8080",
            "localhost:80",
            "",
            "127.0.0.1:8080/path",
            "[::1",
        ] {
            assert!(!p.allows(host), "{host}");
        }
    }

    #[test]
    fn a_named_or_wildcard_bind_answers_to_its_names() {
        let p = policy(
            "0.0.0.0:8080",
            &["ripley.local", "robot.example.org:443", "[fe80::1]"],
        );
        for host in [
            "192.168.1.7:8080",
            "10.0.0.2:8080",
            "localhost:8080",
            "ripley.local:8080",
            "Ripley.Local",
            "ripley.local:9000",
            "robot.example.org:443",
            "[fe80::1]:1234",
        ] {
            assert!(p.allows(host), "{host}");
        }
        for host in [
            "rebind.evil.example:8080",
            "robot.example.org:8080",
            "192.168.1.7:9999",
        ] {
            assert!(!p.allows(host), "{host}");
        }
        let lan = policy("192.168.1.7:8080", &[]);
        assert!(lan.allows("192.168.1.7:8080"));
        assert!(!lan.allows("localhost:8080"));
        assert!(!lan.allows("10.0.0.2:8080"));
    }

    #[test]
    fn bad_allowed_hosts_are_named() {
        for bad in [
            "http://ripley.local",
            "ripley.local:http",
            "[::1",
            "",
            "a b",
        ] {
            let e = HostPolicy::new("127.0.0.1:1".parse().unwrap(), &[bad.to_string()]);
            assert_eq!(e.unwrap_err().value, bad, "{bad}");
        }
    }
}
