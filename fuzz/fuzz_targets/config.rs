//! Any text as a study config, a scene, a bus section and a lab file (and, for a lab that
//! parses, the access control and the certificate names generated from it). A study's
//! effective text (what a session records so it stands on its own) must parse back to the
//! same study.
#![no_main]

use std::path::Path;

use deixis_participant::{Scene, StudyConfig};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok((study, effective)) = StudyConfig::resolve(text, "fuzz.toml") {
        match StudyConfig::parse(&effective, "effective.toml") {
            Ok(again) => assert_eq!(again, study, "the effective text is another study"),
            Err(e) => panic!("a study's effective text does not parse: {e}"),
        }
    }
    let _ = Scene::parse(text, "fuzz.toml");
    let _ = deixis_runtime::BusConfig::from_toml(text, Path::new("fuzz.toml"));
    if let Ok(lab) = deixis_lab::Lab::parse(text, Path::new("lab.toml")) {
        let _ = deixis_lab::security::access_control(&lab);
        let _ = deixis_lab::security::nodes(&lab);
        let _ = deixis_lab::security::router_sans(&lab);
    }
});
