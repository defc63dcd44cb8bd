//! schemas/json/ holds exactly what the Rust types generate (JSON Schemas, and the camera
//! frames' protobuf descriptor sets): regenerate with `just schemas`.

mod common;

#[test]
fn shipped_json_schemas_are_fresh() {
    let dir = common::scratch();
    let out = common::run(&["schemas", "--out", dir.path().to_str().unwrap()]);
    assert!(out.status.success());
    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("schemas/json");
    let mut generated: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    generated.sort();
    let mut present: Vec<_> = std::fs::read_dir(&shipped)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    present.sort();
    assert_eq!(
        generated, present,
        "schema files differ in name: run `just schemas`"
    );
    for name in generated {
        let want = std::fs::read(dir.path().join(&name)).unwrap();
        let have = std::fs::read(shipped.join(&name)).unwrap();
        assert!(
            want == have,
            "{} is stale: run `just schemas`",
            name.to_string_lossy()
        );
    }
}

#[test]
fn readmes_table_of_streams_is_made_from_the_table() {
    let readme =
        std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md"))
            .unwrap();
    let (_, rest) = readme
        .split_once("<!-- streams: begin -->\n")
        .expect("README has a streams section");
    let (shipped, _) = rest.split_once("<!-- streams: end -->").unwrap();
    let out = common::run(&["schemas", "--streams"]);
    assert!(out.status.success());
    let made = String::from_utf8(out.stdout).unwrap();
    assert_eq!(made, deixis_schemas::stream::markdown_table());
    assert!(
        shipped == made,
        "README's table of streams is stale: replace it with `deixis schemas --streams`:\n{made}"
    );
}
