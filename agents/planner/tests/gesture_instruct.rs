//! The GestureInstruct harness: every scenario has a setup; scoring follows the paper's rule.

use deixis_planner::gesture_instruct::{gesture_label, load, score, summary};

#[test]
fn harness_scores_by_the_papers_rule() {
    let all = load().unwrap();
    assert_eq!(all.len(), 36);
    let get = |id: &str| all.iter().find(|(s, _)| s.id == id).unwrap();
    // ico-12: hand over the wire cutters. The right object passes; the wrong one fails.
    let (s, setup) = get("ico-12");
    let right = score(
        s,
        setup,
        Ok("pos = detect_obj_pos('wire cutters')\npick_up_obj_at_pos(pos)\n".into()),
    );
    assert!(right.success, "{right:?}");
    let wrong = score(
        s,
        setup,
        Ok("pick_up_obj_at_pos(detect_obj_pos('hammer'))\n".into()),
    );
    assert!(!wrong.success);
    // A program that does not parse, or has no plan, fails with its reason.
    let broken = score(s, setup, Ok("pick_up_obj_at_pos(\n".into()));
    assert!(!broken.success && broken.error.is_some());
    let none = score(s, setup, Err("no idea".into()));
    assert!(!none.success && none.error.as_deref() == Some("no idea"));
    // dei-03: the direction must be the pointed one.
    let (s, setup) = get("dei-03");
    assert!(
        score(
            s,
            setup,
            Ok("move_in_direction(detect_referred_direction(), 0.05)\n".into())
        )
        .success
    );
    assert!(!score(s, setup, Ok("move_in_direction([0, 1, 0], 0.05)\n".into())).success);
    // The rules planner on its library: stop works, twisting cannot.
    let rules = |id: &str| {
        let (s, setup) = get(id);
        let p = deixis_planner::rules::program(
            s.instruction.as_deref().unwrap_or(""),
            Some(&gesture_label(&s.label)),
        );
        score(s, setup, p)
    };
    assert!(rules("sym-04").success);
    assert!(rules("dei-02").success);
    assert!(!rules("ico-05").success);
    let outcomes: Vec<_> = all
        .iter()
        .map(|(s, setup)| score(s, setup, Err(String::new())))
        .collect();
    let (by, overall) = summary(&outcomes);
    assert_eq!(by.values().map(|(_, n)| n).sum::<usize>(), 36);
    assert!(overall.abs() < 1e-12);
    assert_eq!(gesture_label("pointing (object)"), "pointing");
    assert_eq!(gesture_label("thumbs up"), "thumbs_up");
}

#[test]
fn goal_state_is_checked_on_the_simulated_panda() {
    let all = load().unwrap();
    let get = |id: &str| all.iter().find(|(s, _)| s.id == id).unwrap();
    // Every scenario's start builds: the context's grasp or straddle is reachable.
    for (s, setup) in &all {
        let panda = setup.robot().unwrap_or_else(|e| panda_panic(&s.id, &e));
        if let Some(held) = &setup.robot.holding {
            assert_eq!(panda.state.held_id(), Some(held.as_str()), "{}", s.id);
        }
    }
    // sym-01: the open gripper is around the cup; closing it picks the cup up.
    let (s, setup) = get("sym-01");
    let o = score(s, setup, Ok("close_gripper()\n".into()));
    assert!(o.rule && o.goal == Some(true) && o.success, "{o:?}");
    // ... and opening it does not.
    let o = score(s, setup, Ok("open_gripper()\n".into()));
    assert!(!o.rule && o.goal == Some(false) && !o.success, "{o:?}");
    // ico-07: lifting the held bottle. Moving up passes the call rule even when the program
    // first lets go of the bottle; the goal state (the bottle held, and higher) does not.
    let (s, setup) = get("ico-07");
    let o = score(s, setup, Ok("move_in_direction([0, 0, 1], 0.1)\n".into()));
    assert!(o.rule && o.goal == Some(true) && o.success, "{o:?}");
    let dropped = score(
        s,
        setup,
        Ok("open_gripper()\nmove_in_direction([0, 0, 1], 0.1)\n".into()),
    );
    assert!(
        dropped.rule && dropped.goal == Some(false) && !dropped.success,
        "{dropped:?}"
    );
    // A motion the arm refuses stops the run there, and says why.
    let (s, setup) = get("dei-01");
    let o = score(
        s,
        setup,
        Ok("place_obj_at_pos(detect_referred_obj_pos('jug'))\n".into()),
    );
    assert_eq!(o.goal, Some(false));
    assert!(
        o.robot
            .as_deref()
            .is_some_and(|r| r.starts_with("place_obj_at_pos: GripperEmpty")),
        "{o:?}"
    );
    // dei-05: the held tool goes to the person's hand, not somewhere else.
    let (s, setup) = get("dei-05");
    let o = score(
        s,
        setup,
        Ok("hand_over_at_pos(detect_hand_center_pos())\n".into()),
    );
    assert!(o.success && o.goal == Some(true), "{o:?}");
    let o = score(s, setup, Ok("hand_over_at_pos([0.5, -0.3, 0.3])\n".into()));
    assert!(!o.rule && o.goal == Some(false), "{o:?}");
    // dei-03: moving the held jug the pointed way, and not the other way.
    let (s, setup) = get("dei-03");
    let o = score(
        s,
        setup,
        Ok("move_in_direction(detect_referred_direction(), 0.05)\n".into()),
    );
    assert!(o.success && o.goal == Some(true), "{o:?}");
    let o = score(s, setup, Ok("move_in_direction([0, 1, 0], 0.05)\n".into()));
    assert_eq!(o.goal, Some(false));
    // ico-05 (twisting) has no goal the simulation can show: the rule alone scores it.
    let (s, setup) = get("ico-05");
    assert_eq!(score(s, setup, Err("none".into())).goal, None);
}

fn panda_panic(id: &str, e: &str) -> ! {
    panic!("scenario {id}: {e}")
}

/// Every goal the data sets can be reached: the program that makes one of the expected calls
/// with the expected arguments reaches the goal state on the simulated Panda.
#[test]
fn every_goal_is_reachable_by_an_expected_call() {
    let all = load().unwrap();
    let mut checked = 0;
    for (s, setup) in all.iter().filter(|(_, setup)| !setup.goals.is_empty()) {
        let fmt = |p: &[f64; 3]| format!("[{}, {}, {}]", p[0], p[1], p[2]);
        let programs: Vec<String> = setup
            .expected
            .iter()
            .map(|e| {
                if let Some(label) = &e.pos_of {
                    let pos = setup
                        .objects
                        .iter()
                        .find(|o| &o.label == label)
                        .unwrap()
                        .pos;
                    format!("{}({})\n", e.call, fmt(&pos))
                } else if let Some(at) = &e.at {
                    format!("{}({})\n", e.call, fmt(at))
                } else if let Some(d) = &e.direction {
                    format!("{}({}, 0.05)\n", e.call, fmt(d))
                } else {
                    format!("{}()\n", e.call)
                }
            })
            .collect();
        let outcomes: Vec<_> = programs
            .iter()
            .map(|p| score(s, setup, Ok(p.clone())))
            .collect();
        assert!(
            outcomes.iter().any(|o| o.rule && o.goal == Some(true)),
            "{}: {outcomes:?}",
            s.id
        );
        checked += 1;
    }
    assert!(checked >= 20, "{checked}");
}
