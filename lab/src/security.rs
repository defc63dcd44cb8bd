//! Security for a lab: its certificate authority and certificates, user/password files, and
//! the Zenoh access control generated from who produces and consumes what.
//!
//! A lab file's `[security]` section turns it on. Every agent, host supervisor, router and the
//! experimenter's console then joins with its own certificate (common name = its name in the
//! lab file; `experimenter` for the console), with mutual TLS so the routers know who each
//! client is, and optionally a user/password of the same name. The routers enforce the access
//! control: an agent may put only the streams it produces and subscribe only to the streams it
//! consumes; only the recorder subscribes to everything; the default is deny. See SECURITY.md.
//!
//! Files in the certificates folder (`deixis certs`): `ca.pem` and `ca.key` (the lab CA; the
//! key stays on the machine that signs), `<name>.pem` and `<name>.key` per node, and with
//! passwords `<name>.pwd` (`name:password`) per node and `routers.pwd`, the routers'
//! dictionary. Keys and passwords are written with mode 0600.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use deixis_runtime::{BusConfig, Mode, TlsConfig};
use deixis_schemas::{key, streams, AgentKind, Key};
use serde_json::{json, Value};

use crate::{Lab, LabError};

/// The experimenter's console (`deixis session`, `deixis status`): its certificate's name.
pub const EXPERIMENTER: &str = "experimenter";

/// `[security]` of a lab file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Security {
    /// The certificates folder (relative paths are from the lab file's folder).
    pub certs: PathBuf,
    /// Mutual TLS: routers ask every client for a certificate of the lab CA.
    pub mtls: bool,
    /// User/password authentication on top (zenoh `usrpwd`).
    pub passwords: bool,
    /// Access control on the routers.
    pub acl: bool,
}

/// What one agent kind puts and subscribes to (session-relative patterns), read from the
/// table of streams, and which latched streams it serves and asks for.
struct Role {
    puts: Vec<&'static str>,
    subs: Vec<&'static str>,
    serves: Vec<&'static str>,
    asks: Vec<&'static str>,
}

/// The streams a kind produces and consumes: the table of streams' producers and consumers
/// (`deixis_schemas::stream`), nothing kept beside it.
fn role(kind: AgentKind) -> Role {
    let latched = |patterns: &[&'static str]| -> Vec<&'static str> {
        patterns
            .iter()
            .copied()
            .filter(|p| deixis_schemas::stream::spec_of(p).is_some_and(|s| s.latched))
            .collect()
    };
    let puts = deixis_schemas::stream::produced_by(kind);
    let subs = deixis_schemas::stream::consumed_by(kind);
    Role {
        serves: latched(&puts),
        asks: latched(&subs),
        puts,
        subs,
    }
}

/// Every node that holds a certificate: routers, hosts (their supervisors), agents and the
/// experimenter, in that order.
pub fn nodes(lab: &Lab) -> Vec<String> {
    let mut names: Vec<String> = lab.routers.iter().map(|r| r.name.clone()).collect();
    names.extend(lab.hosts.keys().cloned());
    names.extend(lab.agents.iter().map(|a| a.name.clone()));
    names.push(EXPERIMENTER.into());
    names
}

impl Security {
    /// `ca.pem`.
    pub fn ca(&self) -> PathBuf {
        self.certs.join("ca.pem")
    }

    /// A node's certificate, key and password file.
    pub fn files(&self, name: &str) -> (PathBuf, PathBuf, PathBuf) {
        (
            self.certs.join(format!("{name}.pem")),
            self.certs.join(format!("{name}.key")),
            self.certs.join(format!("{name}.pwd")),
        )
    }

    /// Gives a bus configuration node `name`'s certificate, key and (with passwords) password.
    fn identify(&self, bus: &mut BusConfig, name: &str) {
        let (cert, key, pwd) = self.files(name);
        bus.tls = Some(TlsConfig {
            root_ca: self.ca(),
            certificate: Some(cert),
            private_key: Some(key),
            mtls: self.mtls,
        });
        if self.passwords {
            bus.auth_file = Some(pwd);
        }
    }

    /// `mtls+usrpwd+acl`-style name of what is on, for a recording's metadata.
    pub fn mode(&self) -> String {
        let mut parts = vec![if self.mtls { "mtls" } else { "tls" }];
        if self.passwords {
            parts.push("usrpwd");
        }
        if self.acl {
            parts.push("acl");
        }
        parts.join("+")
    }
}

impl Lab {
    /// The bus configuration of a node of this lab: a client (`name` a host, an agent or the
    /// experimenter) connecting to `connect`, with its certificate and password when the lab
    /// is secured.
    pub fn client_bus(&self, name: &str, connect: &[String]) -> BusConfig {
        let mut bus = BusConfig {
            mode: Mode::Client,
            connect: connect.to_vec(),
            ..BusConfig::default()
        };
        if let Some(security) = &self.security {
            security.identify(&mut bus, name);
        }
        bus
    }

    /// The bus configuration of router `name` (its endpoints; with security, its certificate,
    /// the password dictionary and the access control).
    pub fn router_bus(&self, name: &str) -> Result<BusConfig, LabError> {
        let router = self.router(name)?;
        let mut bus = BusConfig {
            mode: Mode::Router,
            listen: router.listen.clone(),
            connect: router.connect.clone(),
            ..BusConfig::default()
        };
        if let Some(security) = &self.security {
            security.identify(&mut bus, name);
            if security.passwords {
                bus.password_dictionary = Some(security.certs.join("routers.pwd"));
            }
            if security.acl {
                bus.access_control = Some(access_control(self).to_string());
            }
        }
        Ok(bus)
    }
}

/// The Zenoh `access_control` section for a lab: default deny; per node, rules for exactly
/// what it produces and consumes.
pub fn access_control(lab: &Lab) -> Value {
    let lab_keys = Key::lab_all(&lab.name);
    let keys = |streams: &[&str]| -> Vec<String> {
        streams
            .iter()
            .map(|s| Key::every_session(&lab.study, s))
            .collect()
    };
    let recorder_role = Key::role(AgentKind::Recorder.name(), "**");
    let mut rules: Vec<Value> = Vec::new();
    let mut subjects: Vec<Value> = Vec::new();
    let mut policies: Vec<Value> = Vec::new();
    let passwords = lab.security.as_ref().is_some_and(|s| s.passwords);
    let mut rule = |id: String, messages: &[&str], flows: &[&str], keys: Vec<String>| {
        if keys.is_empty() {
            return None;
        }
        rules.push(json!({
            "id": id, "messages": messages, "flows": flows, "permission": "allow", "key_exprs": keys,
        }));
        Some(id)
    };
    // Shared by every node of the lab: declarations (who subscribes, who serves; no data)
    // and watching liveliness (agents alive, the recorder's role). Declaring a token is each
    // node's own rule: a supervisor its host's, an agent its own, a recorder the recorder's
    // role; so no certificate can claim another node is alive or that someone records.
    let everyone: Vec<String> = [
        rule(
            "declarations".into(),
            &["declare_subscriber", "declare_queryable"],
            &["egress"],
            vec![key::EVERYTHING.into(), lab_keys.clone()],
        ),
        rule(
            "liveliness".into(),
            &["liveliness_query", "declare_liveliness_subscriber"],
            &["ingress", "egress"],
            vec![lab_keys.clone(), recorder_role.clone()],
        ),
        // Tokens reach every node of the lab (a liveliness query's answers are tokens).
        rule(
            "liveliness-seen".into(),
            &["liveliness_token"],
            &["egress"],
            vec![lab_keys.clone(), recorder_role.clone()],
        ),
    ]
    .into_iter()
    .flatten()
    .collect();
    let mut node = |name: &str, own: Vec<Option<String>>| {
        let subject = format!("subject-{name}");
        let mut s = json!({"id": subject, "cert_common_names": [name]});
        if passwords {
            s["usernames"] = json!([name]);
        }
        subjects.push(s);
        let mut ids: Vec<String> = own.into_iter().flatten().collect();
        ids.extend(everyone.iter().cloned());
        policies.push(json!({"id": format!("policy-{name}"), "rules": ids, "subjects": [subject]}));
    };
    let mut plan: Vec<(String, Vec<Option<String>>)> = Vec::new();
    for router in &lab.routers {
        // Routers carry everything between them.
        let all = rule(
            format!("{}-all", router.name),
            &[
                "put",
                "delete",
                "declare_subscriber",
                "query",
                "reply",
                "declare_queryable",
                "liveliness_token",
                "liveliness_query",
                "declare_liveliness_subscriber",
            ],
            &["ingress", "egress"],
            vec!["**".into(), lab_keys.clone(), recorder_role.clone()],
        );
        plan.push((router.name.clone(), vec![all]));
    }
    for host in lab.hosts.keys() {
        // A supervisor: its agents' lifecycle events, and the control, status and clock
        // queries addressed to it.
        let served = vec![Key::lab(&lab.name, "*", host)];
        plan.push((
            host.clone(),
            vec![
                rule(
                    format!("{host}-put"),
                    &["put"],
                    &["ingress"],
                    keys(&[streams::LAB_AGENT.of(host).name()]),
                ),
                rule(
                    format!("{host}-alive"),
                    &["liveliness_token"],
                    &["ingress"],
                    vec![crate::host_token(&lab.name, host)],
                ),
                rule(
                    format!("{host}-serve"),
                    &["declare_queryable", "reply"],
                    &["ingress"],
                    served,
                ),
                // Asked by queries on wildcards too (`status/*` asks every host): a query
                // passes a rule only if the rule's key includes the query's.
                rule(
                    format!("{host}-asked"),
                    &["query"],
                    &["egress"],
                    vec![lab_keys.clone()],
                ),
            ],
        ));
    }
    for agent in &lab.agents {
        let name = &agent.name;
        let r = role(agent.kind);
        let mut own = vec![
            rule(format!("{name}-put"), &["put"], &["ingress"], keys(&r.puts)),
            rule(
                format!("{name}-alive"),
                &["liveliness_token"],
                &["ingress"],
                vec![crate::agent_token(&lab.name, &agent.host, name)],
            ),
            rule(
                format!("{name}-subscribe"),
                &["declare_subscriber"],
                &["ingress"],
                keys(&r.subs),
            ),
            rule(
                format!("{name}-receive"),
                &["put"],
                &["egress"],
                keys(&r.subs),
            ),
        ];
        if !r.serves.is_empty() {
            own.push(rule(
                format!("{name}-serve"),
                &["declare_queryable", "reply"],
                &["ingress"],
                keys(&r.serves),
            ));
            own.push(rule(
                format!("{name}-asked"),
                &["query"],
                &["egress"],
                keys(&r.serves),
            ));
        }
        if !r.asks.is_empty() {
            own.push(rule(
                format!("{name}-ask"),
                &["query"],
                &["ingress"],
                keys(&r.asks),
            ));
            own.push(rule(
                format!("{name}-answered"),
                &["reply"],
                &["egress"],
                keys(&r.asks),
            ));
        }
        if agent.kind == AgentKind::Recorder {
            // Only the recorder reads everything: a subscription on `deixis/**` is matched
            // only by a rule on `deixis/**` (zenoh 1.10).
            own.push(rule(
                format!("{name}-record"),
                &["declare_subscriber"],
                &["ingress"],
                vec![key::EVERYTHING.into()],
            ));
            own.push(rule(
                format!("{name}-announce"),
                &["liveliness_token"],
                &["ingress"],
                vec![Key::role(AgentKind::Recorder.name(), "*")],
            ));
            own.push(rule(
                format!("{name}-recorded"),
                &["put"],
                &["egress"],
                vec![key::EVERYTHING.into()],
            ));
            let clocks = vec![Key::lab(&lab.name, "clock", "*")];
            own.push(rule(
                format!("{name}-clocks"),
                &["query"],
                &["ingress"],
                clocks.clone(),
            ));
            own.push(rule(
                format!("{name}-clocks-answered"),
                &["reply"],
                &["egress"],
                clocks,
            ));
        }
        plan.push((name.clone(), own));
    }
    // The experimenter: session control and status, the foot pedal and the trial markers it
    // waits for (`deixis session trial --wait`).
    let watched = keys(&deixis_schemas::stream::consumed_by(
        AgentKind::Experimenter,
    ));
    plan.push((
        EXPERIMENTER.into(),
        vec![
            rule(
                "experimenter-ask".into(),
                &["query"],
                &["ingress"],
                vec![lab_keys.clone()],
            ),
            rule(
                "experimenter-answered".into(),
                &["reply"],
                &["egress"],
                vec![lab_keys.clone()],
            ),
            rule(
                "experimenter-put".into(),
                &["put"],
                &["ingress"],
                keys(&deixis_schemas::stream::produced_by(
                    AgentKind::Experimenter,
                )),
            ),
            rule(
                "experimenter-watch".into(),
                &["declare_subscriber"],
                &["ingress"],
                watched.clone(),
            ),
            rule(
                "experimenter-watched".into(),
                &["put"],
                &["egress"],
                watched,
            ),
        ],
    ));
    for (name, own) in plan {
        node(&name, own);
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// Writes a file readable by its owner only.
fn write_secret(path: &Path, text: &str) -> Result<(), String> {
    use std::io::Write as _;
    use std::os::unix::fs::OpenOptionsExt as _;
    let _ = std::fs::remove_file(path);
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    file.write_all(text.as_bytes())
        .map_err(|e| format!("{}: {e}", path.display()))
}

fn write_public(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))
}

/// The SHA-256 of a PEM certificate's DER bytes, hex (what a recording names).
pub fn fingerprint(pem_path: &Path) -> Result<String, String> {
    use base64::Engine as _;
    use sha2::Digest as _;
    let text =
        std::fs::read_to_string(pem_path).map_err(|e| format!("{}: {e}", pem_path.display()))?;
    let body: String = text
        .lines()
        .skip_while(|l| !l.starts_with("-----BEGIN CERTIFICATE"))
        .skip(1)
        .take_while(|l| !l.starts_with("-----END"))
        .collect();
    let der = base64::engine::general_purpose::STANDARD
        .decode(body.trim())
        .map_err(|e| format!("{}: not a PEM certificate: {e}", pem_path.display()))?;
    Ok(sha2::Sha256::digest(der)
        .iter()
        .fold(String::new(), |mut hex, b| {
            use std::fmt::Write as _;
            let _ = write!(hex, "{b:02x}");
            hex
        }))
}

/// A random password: 24 characters from an alphabet of 62.
fn password() -> Result<String, String> {
    use ring::rand::SecureRandom as _;
    const ALPHABET: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789";
    let mut bytes = [0_u8; 24];
    ring::rand::SystemRandom::new()
        .fill(&mut bytes)
        .map_err(|_| "no system randomness for a password".to_string())?;
    // 256 is 4 * 62 + 8: the bias is under 4 % per character, over 142 bits in all.
    Ok(bytes
        .iter()
        .map(|b| char::from(ALPHABET[usize::from(*b) % ALPHABET.len()]))
        .collect())
}

/// What `deixis certs` wrote.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Written {
    /// Whether a new CA was made (false: the folder's CA was kept).
    pub new_ca: bool,
    /// Every file written.
    pub files: Vec<PathBuf>,
}

/// Makes (or keeps) the lab CA in `out` and signs a certificate for each of `names`
/// (`sans`: extra subject alternative names per name, for routers' addresses); with
/// `passwords`, writes each name's password file and the routers' dictionary.
pub fn make_certs(
    out: &Path,
    names: &[String],
    sans: &BTreeMap<String, Vec<String>>,
    passwords: bool,
    new_ca: bool,
) -> Result<Written, String> {
    use rcgen::{
        BasicConstraints, CertificateParams, DnType, IsCa, Issuer, KeyPair, KeyUsagePurpose,
    };
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let (ca_pem, ca_key) = (out.join("ca.pem"), out.join("ca.key"));
    let mut written = Written::default();
    let keep = !new_ca && ca_pem.is_file() && ca_key.is_file();
    let ca_key_pair;
    let issuer = if keep {
        let key_text =
            std::fs::read_to_string(&ca_key).map_err(|e| format!("{}: {e}", ca_key.display()))?;
        ca_key_pair = KeyPair::from_pem(&key_text)
            .map_err(|e| format!("{}: not a private key: {e}", ca_key.display()))?;
        let cert_text =
            std::fs::read_to_string(&ca_pem).map_err(|e| format!("{}: {e}", ca_pem.display()))?;
        Issuer::from_ca_cert_pem(&cert_text, &ca_key_pair)
            .map_err(|e| format!("{}: not a CA certificate: {e}", ca_pem.display()))?
    } else {
        ca_key_pair = KeyPair::generate().map_err(|e| format!("CA key: {e}"))?;
        let mut params = CertificateParams::new(Vec::<String>::new())
            .map_err(|e| format!("CA certificate: {e}"))?;
        params
            .distinguished_name
            .push(DnType::CommonName, "deixis lab CA");
        params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
        let cert = params
            .self_signed(&ca_key_pair)
            .map_err(|e| format!("CA certificate: {e}"))?;
        write_public(&ca_pem, &cert.pem())?;
        write_secret(&ca_key, &ca_key_pair.serialize_pem())?;
        written.files.extend([ca_pem.clone(), ca_key.clone()]);
        written.new_ca = true;
        Issuer::new(params, &ca_key_pair)
    };
    let mut dictionary = String::new();
    for name in names {
        let mut alt: Vec<String> = vec![name.clone()];
        alt.extend(sans.get(name).into_iter().flatten().cloned());
        alt.dedup();
        let mut params =
            CertificateParams::new(alt).map_err(|e| format!("certificate of {name}: {e}"))?;
        params.distinguished_name.push(DnType::CommonName, name);
        let key = KeyPair::generate().map_err(|e| format!("key of {name}: {e}"))?;
        let cert = params
            .signed_by(&key, &issuer)
            .map_err(|e| format!("certificate of {name}: {e}"))?;
        let (cert_path, key_path) = (
            out.join(format!("{name}.pem")),
            out.join(format!("{name}.key")),
        );
        write_public(&cert_path, &cert.pem())?;
        write_secret(&key_path, &key.serialize_pem())?;
        written.files.extend([cert_path, key_path]);
        if passwords {
            let line = format!("{name}:{}\n", password()?);
            let path = out.join(format!("{name}.pwd"));
            write_secret(&path, &line)?;
            written.files.push(path);
            dictionary.push_str(&line);
        }
    }
    if passwords {
        let path = out.join("routers.pwd");
        write_secret(&path, &dictionary)?;
        written.files.push(path);
    }
    Ok(written)
}

/// The addresses a router's certificate must name, so clients can check it: loopback, the
/// hosts of its listen endpoints, and every address hosts and routers connect to (a router
/// listening on `0.0.0.0` is reached at those).
pub fn router_sans(lab: &Lab) -> BTreeMap<String, Vec<String>> {
    let address = |endpoint: &str| -> Option<String> {
        let address = endpoint.split_once('/')?.1.split('#').next()?;
        let (host, _port) = address.rsplit_once(':')?;
        let host = host.trim_start_matches('[').trim_end_matches(']');
        (!host.is_empty() && host != "0.0.0.0" && host != "::").then(|| host.to_string())
    };
    let mut reached: Vec<String> = vec!["localhost".into(), "127.0.0.1".into()];
    for endpoint in lab
        .hosts
        .values()
        .flat_map(|h| &h.connect)
        .chain(lab.routers.iter().flat_map(|r| &r.connect))
    {
        reached.extend(address(endpoint));
    }
    let mut out = BTreeMap::new();
    for router in &lab.routers {
        let mut names = reached.clone();
        names.extend(router.listen.iter().filter_map(|e| address(e)));
        names.sort();
        names.dedup();
        out.insert(router.name.clone(), names);
    }
    out
}
