//! Issue 40: one table of streams. Every component declares what the table says its kind
//! consumes; the generated access control grants each agent exactly what the table says its
//! kind produces and consumes; and no Rust source outside the table and the key module
//! spells a stream or builds a key by hand.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use deixis_runtime::Component;
use deixis_schemas::stream::{consumed_by, produced_by, SPECS};
use deixis_schemas::AgentKind;

fn set(streams: impl IntoIterator<Item = impl Into<String>>) -> BTreeSet<String> {
    streams.into_iter().map(Into::into).collect()
}

/// Each lab kind's components, built as `deixis agent <kind>` builds them.
fn components() -> Vec<(AgentKind, Vec<String>)> {
    use deixis_participant::study::DEFAULT_STUDY;
    use deixis_participant::{Person, Scene, StudyConfig};
    let config = StudyConfig::parse(DEFAULT_STUDY, "built-in study").unwrap();
    let scene = Scene::built_in("fetch_tools").unwrap();
    let person = Person::steady("P01");
    let (_, participant) = deixis_participant::session_participant(
        &config,
        "p01",
        &person,
        &scene,
        deixis_schemas::Condition::N,
    );
    let wav = deixis_grounding::speech::Wav {
        rate_hz: 16_000,
        channels: 1,
        samples: vec![0; 1600],
    };
    let recogniser = deixis_grounding::speech::RecordedRecogniser::from_exchanges(vec![
        deixis_schemas::AsrExchange {
            envelope: deixis_schemas::Envelope::default(),
            endpoint: "e".into(),
            model: "m".into(),
            audio_hash: "h".into(),
            utterance_start_ns: 0,
            words: Vec::new(),
        },
    ])
    .unwrap();
    let boxed: Vec<(AgentKind, Box<dyn Component>)> = vec![
        (AgentKind::Participant, Box::new(participant.with_pedal())),
        (
            AgentKind::FakeSensors,
            Box::new(deixis_sensors::FakeSensors::new(
                deixis_sensors::FakeSensorsConfig::default(),
            )),
        ),
        (
            AgentKind::Hand,
            Box::new(deixis_grounding::HandAgent::new()),
        ),
        (
            AgentKind::Scene,
            Box::new(deixis_grounding::SceneAgent::new(
                deixis_grounding::scene::SceneConfig::with_objects(Vec::new()),
            )),
        ),
        (
            AgentKind::Speech,
            Box::new(deixis_grounding::SpeechAgent::new(Box::new(recogniser))),
        ),
        (
            AgentKind::Mic,
            Box::new(deixis_grounding::speech::WavSource::new(wav, "mic0")),
        ),
        (
            AgentKind::Planner,
            Box::new(deixis_planner::PlannerAgent::new()),
        ),
        (
            AgentKind::Panda,
            Box::new(deixis_panda::RobotAgent::new(
                scene.world(),
                deixis_panda::Safety::default(),
            )),
        ),
        (
            AgentKind::Responder,
            Box::new(deixis_participant::responder::Responder::new(
                scene.world(),
                std::collections::BTreeMap::new(),
            )),
        ),
    ];
    let mut out: Vec<(AgentKind, Vec<String>)> = boxed
        .into_iter()
        .map(|(kind, c)| (kind, c.subscriptions()))
        .collect();
    // The landmark agent's models are not needed to know what it reads.
    out.push((
        AgentKind::Landmarks,
        deixis_grounding::mediapipe::LandmarkAgent::streams(),
    ));
    out
}

#[test]
fn every_component_subscribes_to_what_the_table_says_its_kind_consumes() {
    let built = components();
    for kind in AgentKind::ALL {
        let declared: Vec<&Vec<String>> = built
            .iter()
            .filter(|(k, _)| k == kind)
            .map(|(_, s)| s)
            .collect();
        match (kind, declared.as_slice()) {
            // Not components: the recorder takes everything, the supervisor nothing of a
            // session's; the experimenter's console (not a component) waits for trial markers.
            (AgentKind::Recorder | AgentKind::Supervisor, []) => {
                assert!(consumed_by(*kind).is_empty(), "{kind}");
            }
            (AgentKind::Experimenter, []) => {
                assert_eq!(
                    consumed_by(*kind),
                    [deixis_schemas::streams::STUDY_TRIAL.name()]
                );
            }
            (_, [subscriptions]) => assert_eq!(
                set(subscriptions.iter().cloned()),
                set(consumed_by(*kind)),
                "{kind}: its subscriptions against the table's consumers"
            ),
            _ => panic!("{kind}: no component built for it"),
        }
    }
}

#[test]
fn a_participant_without_the_pedal_subscribes_to_the_table_but_the_pedal() {
    use deixis_participant::study::DEFAULT_STUDY;
    use deixis_participant::{Person, Scene, StudyConfig};
    let config = StudyConfig::parse(DEFAULT_STUDY, "built-in study").unwrap();
    let scene = Scene::built_in("open_drawers").unwrap();
    let (_, participant) = deixis_participant::session_participant(
        &config,
        "p01",
        &Person::steady("P01"),
        &scene,
        deixis_schemas::Condition::M,
    );
    let mut want = set(consumed_by(AgentKind::Participant));
    want.remove(deixis_schemas::streams::STUDY_PEDAL.name());
    assert_eq!(set(participant.subscriptions()), want);
}

/// The key expressions of the access control's rules of `node` whose messages include
/// `message` on `flow`.
fn rule_keys(acl: &serde_json::Value, node: &str, message: &str, flow: &str) -> BTreeSet<String> {
    let policy = acl["policies"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["id"] == format!("policy-{node}"))
        .unwrap_or_else(|| panic!("no policy for {node}"));
    let ids: BTreeSet<&str> = policy["rules"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_str().unwrap())
        .collect();
    let mut out = BTreeSet::new();
    for rule in acl["rules"].as_array().unwrap() {
        let id = rule["id"].as_str().unwrap();
        let has = |field: &str, v: &str| {
            rule[field]
                .as_array()
                .unwrap()
                .iter()
                .any(|m| m.as_str() == Some(v))
        };
        if !ids.contains(id) || !has("messages", message) || !has("flows", flow) {
            continue;
        }
        for key in rule["key_exprs"].as_array().unwrap() {
            out.insert(key.as_str().unwrap().to_string());
        }
    }
    out
}

/// The same, as session-relative patterns (`deixis/<study>/*/<pattern>`).
fn granted(acl: &serde_json::Value, node: &str, message: &str, flow: &str) -> BTreeSet<String> {
    rule_keys(acl, node, message, flow)
        .iter()
        .filter_map(|key| key.strip_prefix("deixis/giraf/*/"))
        .map(str::to_string)
        .collect()
}

/// A secured lab `lab` of study `giraf`: router `hub`, host `rig` with one agent of every lab
/// kind (each named by its kind), and its generated access control.
fn secured_lab() -> (deixis_lab::Lab, serde_json::Value) {
    let mut text = String::from(
        "name = \"lab\"\nstudy = \"giraf\"\n\n[[router]]\nname = \"hub\"\nhost = \"rig\"\nlisten = [\"tcp/127.0.0.1:7447\"]\n\n[[host]]\nname = \"rig\"\nconnect = [\"tcp/127.0.0.1:7447\"]\n\n",
    );
    for kind in AgentKind::lab() {
        let _ = write!(text, "[[agent]]\nkind = \"{kind}\"\nhost = \"rig\"\n\n");
    }
    text.push_str("[security]\ncerts = \"certs\"\n");
    let lab = deixis_lab::Lab::parse(&text, Path::new("lab.toml")).unwrap();
    let acl = deixis_lab::security::access_control(&lab);
    (lab, acl)
}

#[test]
fn the_access_control_grants_each_agent_exactly_its_kinds_streams() {
    let (_, acl) = secured_lab();
    for kind in AgentKind::lab() {
        let name = kind.name();
        assert_eq!(
            granted(&acl, name, "put", "ingress"),
            set(produced_by(kind)),
            "{name}: puts"
        );
        assert_eq!(
            granted(&acl, name, "declare_subscriber", "ingress"),
            set(consumed_by(kind)),
            "{name}: subscriptions"
        );
        assert_eq!(
            granted(&acl, name, "put", "egress"),
            set(consumed_by(kind)),
            "{name}: what it receives"
        );
    }
    let experimenter = deixis_lab::security::EXPERIMENTER;
    assert_eq!(
        granted(&acl, experimenter, "put", "ingress"),
        set(produced_by(AgentKind::Experimenter))
    );
    for (message, flow) in [("declare_subscriber", "ingress"), ("put", "egress")] {
        assert_eq!(
            granted(&acl, experimenter, message, flow),
            set(consumed_by(AgentKind::Experimenter)),
            "experimenter: {message} {flow}"
        );
    }
    // What README's streams section says beyond the table: the recorder subscribes to every
    // key, and no node but a recorder may declare the recorder's liveliness token.
    assert!(
        rule_keys(&acl, "recorder", "declare_subscriber", "ingress")
            .contains(deixis_schemas::key::EVERYTHING),
        "the recorder subscribes to every key"
    );
    for name in AgentKind::lab().map(AgentKind::name) {
        let announces = rule_keys(&acl, name, "liveliness_token", "ingress")
            .iter()
            .any(|k| deixis_schemas::key::matches(k, "deixis/@recorder/zid"));
        assert_eq!(
            announces,
            name == "recorder",
            "{name} may announce a recorder"
        );
    }
    // No node but the planner commands the robot.
    for name in AgentKind::lab().map(AgentKind::name).chain([experimenter]) {
        let commands = granted(&acl, name, "put", "ingress")
            .contains(deixis_schemas::streams::ROBOT_COMMAND.name());
        assert_eq!(commands, name == "planner", "{name} may command the robot");
    }
    // Every stream a lab agent produces is granted to someone (the detector's is an outside
    // client's, and the responder's and replay's never leave a re-run).
    for spec in SPECS {
        let lab_made = spec
            .producers
            .iter()
            .any(|k| k.in_lab() || *k == AgentKind::Experimenter);
        if lab_made && spec.scope != deixis_schemas::Scope::Lab {
            let anyone = AgentKind::lab()
                .map(AgentKind::name)
                .chain([deixis_lab::security::EXPERIMENTER])
                .any(|n| granted(&acl, n, "put", "ingress").contains(spec.pattern));
            assert!(anyone, "{}: no node may put it", spec.pattern);
        }
    }
}

const MESSAGES: [&str; 9] = [
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "reply",
    "declare_queryable",
    "liveliness_token",
    "liveliness_query",
    "declare_liveliness_subscriber",
];

/// Every node of a secured lab (routers, hosts, each agent kind, the experimenter), every
/// message and both flows: the access control grants exactly these keys, nothing beside.
#[test]
fn every_node_is_granted_exactly_its_messages_on_exactly_its_keys() {
    let (lab, acl) = secured_lab();
    let everything = deixis_schemas::key::EVERYTHING.to_string();
    let lab_all = "deixis/@lab/lab/**".to_string();
    let recorders = "deixis/@recorder/**".to_string();
    let session = |streams: &[&str]| -> BTreeSet<String> {
        streams
            .iter()
            .map(|s| format!("deixis/giraf/*/{s}"))
            .collect()
    };
    let latched = |streams: Vec<&'static str>| -> Vec<&'static str> {
        streams
            .into_iter()
            .filter(|p| deixis_schemas::stream::spec_of(p).is_some_and(|s| s.latched))
            .collect()
    };
    let none = BTreeSet::new();
    // What every node of the lab may do: see declarations, watch liveliness, receive tokens.
    let shared = |message: &str, flow: &str| -> BTreeSet<String> {
        match (message, flow) {
            ("declare_subscriber" | "declare_queryable", "egress") => {
                set([everything.clone(), lab_all.clone()])
            }
            ("liveliness_query" | "declare_liveliness_subscriber", _)
            | ("liveliness_token", "egress") => set([lab_all.clone(), recorders.clone()]),
            _ => BTreeSet::new(),
        }
    };
    let check = |node: &str, own: &dyn Fn(&str, &str) -> BTreeSet<String>| {
        for message in MESSAGES {
            for flow in ["ingress", "egress"] {
                let want: BTreeSet<String> = own(message, flow)
                    .union(&shared(message, flow))
                    .cloned()
                    .collect();
                assert_eq!(
                    rule_keys(&acl, node, message, flow),
                    want,
                    "{node}: {message} {flow}"
                );
            }
        }
    };
    // A router carries everything.
    check("hub", &|_, _| {
        set(["**".to_string(), lab_all.clone(), recorders.clone()])
    });
    // A host's supervisor: its agents' lifecycle, its control, status and clock, its token.
    check("rig", &|message, flow| match (message, flow) {
        ("put", "ingress") => session(&[deixis_schemas::streams::LAB_AGENT.of("rig").name()]),
        ("declare_queryable" | "reply", "ingress") => set(["deixis/@lab/lab/*/rig".to_string()]),
        ("query", "egress") => set([lab_all.clone()]),
        ("liveliness_token", "ingress") => set(["deixis/@lab/lab/host/rig".to_string()]),
        _ => none.clone(),
    });
    for kind in AgentKind::lab() {
        let (puts, subs) = (produced_by(kind), consumed_by(kind));
        let (serves, asks) = (latched(puts.clone()), latched(subs.clone()));
        let recorder = kind == AgentKind::Recorder;
        // What only a recorder adds: every key, the hosts' clocks, the recorder's token.
        let and_recorder = |keys: BTreeSet<String>, its: &str| -> BTreeSet<String> {
            let mut keys = keys;
            if recorder {
                keys.insert(its.to_string());
            }
            keys
        };
        let token = format!("deixis/@lab/lab/alive/rig/{}", kind.name());
        check(kind.name(), &|message, flow| match (message, flow) {
            ("put", "ingress") => session(&puts),
            ("put", "egress") | ("declare_subscriber", "ingress") => {
                and_recorder(session(&subs), &everything)
            }
            ("declare_queryable" | "reply", "ingress") | ("query", "egress") => session(&serves),
            ("query", "ingress") | ("reply", "egress") => {
                and_recorder(session(&asks), "deixis/@lab/lab/clock/*")
            }
            ("liveliness_token", "ingress") => {
                and_recorder(set([token.clone()]), "deixis/@recorder/*")
            }
            _ => none.clone(),
        });
    }
    let experimenter = deixis_lab::security::EXPERIMENTER;
    check(experimenter, &|message, flow| match (message, flow) {
        ("put", "ingress") => session(&produced_by(AgentKind::Experimenter)),
        ("put", "egress") | ("declare_subscriber", "ingress") => {
            session(&consumed_by(AgentKind::Experimenter))
        }
        ("query", "ingress") | ("reply", "egress") => set([lab_all.clone()]),
        _ => none.clone(),
    });
    // And no policy names a node the lab does not have.
    let policies: BTreeSet<String> = acl["policies"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["id"].as_str().unwrap().to_string())
        .collect();
    let nodes: BTreeSet<String> = deixis_lab::security::nodes(&lab)
        .iter()
        .map(|n| format!("policy-{n}"))
        .collect();
    assert_eq!(policies, nodes);
}

/// Rust sources that are not tests: `src/` of every crate (without `#[cfg(test)]` modules).
fn sources() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        let mut entries: Vec<_> = entries.flatten().map(|e| e.path()).collect();
        entries.sort();
        for path in entries {
            let name = path.file_name().unwrap().to_string_lossy().to_string();
            if path.is_dir() {
                if !matches!(
                    name.as_str(),
                    "tests" | "target" | "vendor" | "fuzz" | ".git"
                ) {
                    walk(&path, out);
                }
            } else if path.extension().is_some_and(|e| e == "rs")
                && path.components().any(|c| c.as_os_str() == "src")
            {
                out.push(path);
            }
        }
    }
    let mut out = Vec::new();
    walk(Path::new(env!("CARGO_MANIFEST_DIR")), &mut out);
    out
}

/// A source without its test modules (`#[cfg(test)] mod name { ... }`, wherever they are in
/// the file: code after one is still scanned), blanked to spaces so line numbers hold.
fn without_tests(text: &str) -> String {
    let mut out: Vec<char> = text.chars().collect();
    let mut from = 0;
    loop {
        let rest: String = out[from..].iter().collect();
        let Some(at) = rest.find("#[cfg(test)]") else {
            break;
        };
        let at = from + rest[..at].chars().count();
        let after: String = out[at + "#[cfg(test)]".len()..].iter().collect();
        let next = after.trim_start();
        if !(next.starts_with("mod ") || next.starts_with("pub mod ")) {
            from = at + 1;
            continue;
        }
        // The module's block: from its first `{` to the brace that closes it (braces in
        // strings and char literals do not count).
        let Some(open) = out[at..].iter().position(|c| *c == '{').map(|p| at + p) else {
            break;
        };
        let end = block_end(&out, open);
        for c in &mut out[at..end] {
            if *c != '\n' {
                *c = ' ';
            }
        }
        from = end;
    }
    out.into_iter().collect()
}

/// The index just past the `}` that closes the block opened at `open`.
fn block_end(text: &[char], open: usize) -> usize {
    let mut depth = 0;
    let mut i = open;
    while i < text.len() {
        match text[i] {
            '"' => i = string_end(text, i + 1),
            '\'' => i = char_end(text, i),
            '{' => depth += 1,
            '}' => {
                depth -= 1;
                if depth == 0 {
                    return i + 1;
                }
            }
            _ => {}
        }
        i += 1;
    }
    text.len()
}

/// The index of the `"` that ends a string whose contents start at `i`.
fn string_end(text: &[char], mut i: usize) -> usize {
    while i < text.len() && text[i] != '"' {
        i += if text[i] == '\\' { 2 } else { 1 };
    }
    i
}

/// The last index of a char literal at `i` (`'a'`, `'\''`, `'"'`), or `i` for a lifetime.
fn char_end(text: &[char], i: usize) -> usize {
    match (text.get(i + 1), text.get(i + 2), text.get(i + 3)) {
        (Some('\\'), _, _) => (i + 2..text.len())
            .find(|&j| text[j] == '\'' && j > i + 2)
            .unwrap_or(i),
        (Some(_), Some('\''), _) => i + 2,
        _ => i,
    }
}

/// The string literals of a source, outside its test modules, with the line each starts on:
/// escapes read, a `\`-continued line joined, raw strings whole; comments and char literals
/// (`'"'`) skipped.
fn literals(text: &str) -> Vec<(usize, String)> {
    let text: Vec<char> = without_tests(text).chars().collect();
    let mut out = Vec::new();
    let (mut i, mut line) = (0, 1);
    let ident = |c: Option<&char>| c.is_some_and(|c| c.is_alphanumeric() || *c == '_');
    while i < text.len() {
        let c = text[i];
        match c {
            '\n' => line += 1,
            '/' if text.get(i + 1) == Some(&'/') => {
                while i + 1 < text.len() && text[i + 1] != '\n' {
                    i += 1;
                }
            }
            '/' if text.get(i + 1) == Some(&'*') => {
                i += 2;
                while i + 1 < text.len() && !(text[i] == '*' && text[i + 1] == '/') {
                    line += usize::from(text[i] == '\n');
                    i += 1;
                }
                i += 1;
            }
            '\'' => i = char_end(&text, i),
            'r' if !ident(i.checked_sub(1).and_then(|p| text.get(p)))
                && matches!(text.get(i + 1), Some('"' | '#')) =>
            {
                let hashes = text[i + 1..].iter().take_while(|c| **c == '#').count();
                if text.get(i + 1 + hashes) == Some(&'"') {
                    let start = i + 2 + hashes;
                    let close: Vec<char> = std::iter::once('"')
                        .chain(std::iter::repeat_n('#', hashes))
                        .collect();
                    let end = (start..text.len())
                        .find(|&j| text[j..].starts_with(&close))
                        .unwrap_or(text.len());
                    let literal: String = text[start..end].iter().collect();
                    out.push((line, literal.clone()));
                    line += literal.matches('\n').count();
                    i = end + close.len() - 1;
                }
            }
            '"' => {
                let start_line = line;
                let mut literal = String::new();
                i += 1;
                while i < text.len() && text[i] != '"' {
                    if text[i] == '\\' {
                        i += 1;
                        if text.get(i) == Some(&'\n') {
                            // A continued line: the newline and the next line's indent go.
                            line += 1;
                            while text.get(i + 1).is_some_and(|c| c.is_whitespace()) {
                                i += 1;
                                line += usize::from(text[i] == '\n');
                            }
                        } else if let Some(c) = text.get(i) {
                            literal.push(*c);
                        }
                    } else {
                        line += usize::from(text[i] == '\n');
                        literal.push(text[i]);
                    }
                    i += 1;
                }
                out.push((start_line, literal));
            }
            _ => {}
        }
        i += 1;
    }
    out
}

#[test]
fn the_literal_scanner_sees_what_hides_from_a_line_scanner() {
    let source = "fn a() { if c == '\"' { ctx.publish(\"robot/say\", x); } }\n\
        const B: &str = \"first \\\n    robot/state\";\n\
        #[cfg(test)]\nmod tests {\n    const T: &str = \"robot/command\";\n}\n\
        fn after() { let _ = r#\"plan/program\"#; let _ = '}'; }\n\
        // \"robot/result\" in a comment\n";
    let found: Vec<(usize, String)> = literals(source);
    let names: Vec<&str> = found.iter().map(|(_, l)| l.as_str()).collect();
    assert!(names.contains(&"robot/say"), "{found:?}");
    assert!(names.contains(&"first robot/state"), "{found:?}");
    assert!(names.contains(&"plan/program"), "{found:?}");
    assert!(!names.contains(&"robot/command"), "{found:?}");
    assert!(
        !names.iter().any(|n| n.contains("robot/result")),
        "{found:?}"
    );
    let line_of = |name: &str| found.iter().find(|(_, l)| l == name).unwrap().0;
    assert_eq!(line_of("robot/say"), 1);
    assert_eq!(line_of("plan/program"), 8);
}

/// Whether a literal names a stream of the table (`robot/state`, `camera/0/rgb`, or a whole
/// key ending in one).
fn names_a_stream(literal: &str) -> bool {
    let stream = literal
        .strip_prefix("deixis/")
        .and_then(|rest| rest.splitn(3, '/').nth(2))
        .unwrap_or(literal);
    deixis_schemas::stream::spec_of(stream).is_some() || SPECS.iter().any(|s| s.pattern == stream)
}

#[test]
fn no_stream_name_or_hand_built_key_outside_the_table_and_the_key_module() {
    let table = Path::new("schemas/src/stream.rs");
    let key_module = Path::new("schemas/src/key.rs");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut found = Vec::new();
    for path in sources() {
        let relative = path.strip_prefix(root).unwrap();
        if relative == table || relative == key_module {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        for (n, literal) in literals(&text) {
            // A format string that starts a key (on the `format!` line or the next).
            if (literal.starts_with("deixis/") || literal.starts_with("{ROOT}/"))
                && literal.contains('{')
            {
                found.push(format!(
                    "{}:{n}: a key built by hand ({literal:?})",
                    relative.display()
                ));
            }
            if names_a_stream(&literal) {
                found.push(format!(
                    "{}:{n}: the stream {literal:?} spelled out (use deixis_schemas::streams)",
                    relative.display()
                ));
            }
        }
    }
    assert!(found.is_empty(), "{}", found.join("\n"));
    // The check itself sees what it looks for.
    assert!(names_a_stream("camera/2/rgb"));
    assert!(names_a_stream("deixis/giraf/p01/robot/state"));
    assert!(names_a_stream("audio/*"));
    assert!(!names_a_stream("camera/*/rgb frames"));
    assert!(!names_a_stream("hand"));
    let sample = "let k = format!(\n    \"deixis/{study}/x\",\n);\n#[cfg(test)]\nconst A: &str = \"robot/say\";\n#[cfg(test)]\nmod tests { const B: &str = \"robot/state\"; }\n";
    let seen: Vec<String> = literals(sample).into_iter().map(|(_, l)| l).collect();
    assert_eq!(seen, ["deixis/{study}/x", "robot/say"]);
    let quoted: Vec<String> = literals(r#"f("a \"quoted\" word", "camera/0/rgb")"#)
        .into_iter()
        .map(|(_, l)| l)
        .collect();
    assert_eq!(quoted, [r#"a "quoted" word"#, "camera/0/rgb"]);
}

/// The kinds a message's source may be (`participant` is the participant live and the
/// responder in a re-run; `mic-<id>` a microphone).
fn kinds_of(source: &str) -> Vec<AgentKind> {
    match source {
        "participant" => vec![AgentKind::Participant, AgentKind::Responder],
        s if s.starts_with("mic-") => vec![AgentKind::Mic],
        s => AgentKind::ALL
            .iter()
            .copied()
            .filter(|k| k.name() == s)
            .collect(),
    }
}

fn check_producer(source: &str, stream: &str, wrong: &mut BTreeSet<String>) {
    let spec = deixis_schemas::stream::spec_of(stream)
        .unwrap_or_else(|| panic!("{source} published {stream}, which the table does not know"));
    let kinds = kinds_of(source);
    assert!(!kinds.is_empty(), "source {source:?} is no agent kind");
    if !kinds.iter().any(|k| spec.produced_by(*k)) {
        wrong.insert(format!(
            "{source} publishes {stream}, not a producer in the table"
        ));
    }
}

#[test]
fn what_the_components_publish_is_what_the_table_says_they_produce() {
    // The golden studies, recorded and replayed: participant, hand, scene, planner, Panda.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings");
    let mut wrong = BTreeSet::new();
    let mut pairs = BTreeSet::new();
    for golden in ["golden", "golden-n"] {
        for part in ["input", "expected"] {
            let Ok(entries) = std::fs::read_dir(root.join(golden).join(part)) else {
                continue;
            };
            for path in entries.flatten().map(|e| e.path()) {
                if path.extension().is_none_or(|e| e != "mcap") {
                    continue;
                }
                let bytes = std::fs::read(&path).unwrap();
                for m in mcap::MessageStream::new(&bytes).unwrap() {
                    let m = m.unwrap();
                    let stream = deixis_schemas::Key::stream_of(&m.channel.topic).unwrap();
                    let envelope = deixis_schemas::decode_envelope(&m.data).unwrap();
                    if pairs.insert((envelope.source.clone(), stream.to_string())) {
                        check_producer(&envelope.source, stream, &mut wrong);
                    }
                }
            }
        }
    }
    // The load generator and a microphone, run for a while on the virtual clock.
    let mut sim = deixis_runtime::SimDriver::new(1, 0);
    sim.add(Box::new(deixis_sensors::FakeSensors::new(
        deixis_sensors::FakeSensorsConfig::default(),
    )))
    .unwrap();
    sim.add(Box::new(deixis_grounding::speech::WavSource::new(
        deixis_grounding::speech::Wav {
            rate_hz: 16_000,
            channels: 1,
            samples: vec![0; 16_000],
        },
        "mic0",
    )))
    .unwrap();
    let mut seen = Vec::new();
    sim.run_until(5_000_000_000, &mut |o| {
        let source = deixis_schemas::decode_envelope(&o.payload).unwrap().source;
        seen.push((source, o.stream.clone()));
    });
    for (source, stream) in &seen {
        if pairs.insert((source.clone(), stream.clone())) {
            check_producer(source, stream, &mut wrong);
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
    // Every kind that ran was seen, so the check saw something of each.
    let sources: BTreeSet<&str> = pairs.iter().map(|(s, _)| s.as_str()).collect();
    for source in [
        "participant",
        "hand",
        "scene",
        "planner",
        "panda",
        "fake-sensors",
        "mic-mic0",
    ] {
        assert!(
            sources.contains(source),
            "nothing from {source}: {sources:?}"
        );
    }
}
