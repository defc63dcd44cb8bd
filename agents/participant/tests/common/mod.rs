//! What the participant's tests with a scripted robot share: the fetch-tools scene, the arm
//! pointing at an object, the person and a one-target protocol.

use deixis_panda::{Panda, Safety};
use deixis_participant::camera::Camera;
use deixis_participant::hand::DetectorModel;
use deixis_participant::participant::target_position;
use deixis_participant::{Participant, Person, Protocol, Scene};
use deixis_schemas::{Condition, Envelope, Primitive, RobotState, Target};

/// The participant of the fetch-tools scene asked for obj-2 (up to `max_trials` trials), and
/// the joints of the simulated arm pointing at `pointed`.
pub fn participant_and_pointing_arm(pointed: &str, max_trials: u32) -> (Participant, [f64; 7]) {
    let scene = Scene::built_in("fetch_tools").unwrap();
    let world = scene.world();
    let obj = world.object("obj-2").unwrap();
    let target = Target::Object {
        id: obj.id.clone(),
        label: obj.label.clone(),
    };
    // Where the robot points: the simulated arm's own point_at_pos.
    let mut panda = Panda::new(world.clone(), Safety::default());
    let at = target_position(
        &world,
        &Target::Object {
            id: pointed.into(),
            label: String::new(),
        },
    )
    .unwrap();
    panda
        .start(&Primitive::PointAtPos { pos_m: at.into() })
        .unwrap();
    panda.run_to_end();
    let person = Person {
        pseudonym: "P01".into(),
        native: true,
        pointing_std_rad: 0.03,
        vague: false,
        lacks_tool_names: false,
    };
    let protocol = Protocol {
        condition: Condition::N,
        targets: vec![target],
        max_trials,
        asr_error_native: 0.0,
        asr_error_non_native: 0.0,
        rate_hz: 2.0,
        response_timeout_s: 2.0,
        detector: DetectorModel::default(),
        language: deixis_participant::LanguageModel::default(),
    };
    let participant = Participant::new(scene, person, protocol, Camera::study_rig(16, 12));
    (participant, panda.state.q)
}

/// The arm's state at joints `q`.
pub fn robot_state(q: [f64; 7]) -> RobotState {
    RobotState {
        envelope: Envelope::default(),
        joint_pos_rad: q,
        tcp_pos_base_m: [0.0; 3],
        tcp_rot_base_xyzw: [0.0, 0.0, 0.0, 1.0],
        gripper_width_m: 0.0,
        held_object: None,
        active_command: None,
    }
}
