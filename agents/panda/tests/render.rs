//! The visual check: render a known pose and check where the arm and the world land.

use deixis_panda::kinematics::{forward, READY};
use deixis_panda::render::{project, render, View, ARM, BACKGROUND, TABLE, VIEW_H, VIEW_W};
use deixis_panda::world::{World, DEFAULT_TOOLS};
use deixis_panda::ArmState;
use nalgebra::Vector3;

#[test]
fn ready_pose_renders_where_forward_kinematics_puts_it() {
    let state = ArmState::new(World::fetch_tools_task(&DEFAULT_TOOLS));
    let img = render(&state);
    assert_eq!((img.width, img.height), (2 * VIEW_W, VIEW_H));
    let frames = forward(&READY);
    for view in [View::Side, View::Top] {
        let (c, r) = project(view, &frames.flange.translation.vector);
        assert_eq!(img.at(c as usize, r as usize), ARM, "flange in {view:?}");
        let (c, r) = project(view, &frames.links[3].translation.vector);
        assert_eq!(img.at(c as usize, r as usize), ARM, "elbow in {view:?}");
    }
    // The table below the arm, empty space above and behind it.
    let (c, r) = project(View::Side, &Vector3::new(0.8, 0.0, -0.02));
    assert_eq!(img.at(c as usize, r as usize), TABLE);
    let (c, r) = project(View::Side, &Vector3::new(-0.2, 0.0, 0.9));
    assert_eq!(img.at(c as usize, r as usize), BACKGROUND);
    // A raised joint moves the arm in the picture.
    let mut up = state.clone();
    up.q[1] = -1.2;
    assert_ne!(render(&up), img);
    // It encodes as a PNG and decodes back to the same pixels.
    let png = img.to_png().unwrap();
    let decoder = png::Decoder::new(std::io::Cursor::new(png));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(&buf[..info.buffer_size()], &img.rgb[..]);
    if let Ok(dir) = std::env::var("DEIXIS_RENDER_DIR") {
        std::fs::write(
            std::path::Path::new(&dir).join("panda_ready.png"),
            img.to_png().unwrap(),
        )
        .unwrap();
    }
}
