//! The GestureInstruct harness: every scenario has a setup; scoring follows the paper's rule.

use deixis_planner::gesture_instruct::{gesture_label, load, reference_programs, score, summary};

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
    // With no program, nothing succeeds, and no goal holds but sym-02's, where the right
    // thing is to move nothing and ask (the question is the rule's to see).
    for (s, setup) in &all {
        let o = score(s, setup, Err("none".into()));
        assert!(!o.success, "{}", s.id);
        assert_eq!(o.goal, Some(s.id == "sym-02"), "{}", s.id);
    }
}

fn panda_panic(id: &str, e: &str) -> ! {
    panic!("scenario {id}: {e}")
}

/// The reference programs express all 36 scenarios: each passes the paper's call rule and
/// the goal state on the simulated Panda, and every scenario has a goal to check.
#[test]
fn the_reference_programs_pass_all_36_by_rule_and_goal() {
    let all = load().unwrap();
    let programs = reference_programs().unwrap();
    assert_eq!(programs.len(), 36);
    let mut failed = Vec::new();
    for (s, setup) in &all {
        assert!(!setup.goals.is_empty(), "{} has no goal", s.id);
        let o = score(s, setup, Ok(programs[&s.id].clone()));
        if !(o.rule && o.goal == Some(true) && o.success && o.error.is_none()) {
            failed.push(format!("{o:?}"));
        }
    }
    assert!(failed.is_empty(), "{}", failed.join("\n"));
}

/// The new primitives' goals tell a right action from a near miss.
#[test]
fn goals_of_the_new_primitives_refuse_near_misses() {
    let all = load().unwrap();
    let run = |id: &str, program: &str| {
        let (s, setup) = all.iter().find(|(s, _)| s.id == id).unwrap();
        score(s, setup, Ok(program.to_string()))
    };
    let pass = |id: &str, program: &str| {
        let o = run(id, program);
        assert!(o.success && o.goal == Some(true), "{id} {program:?}: {o:?}");
    };
    let miss = |id: &str, program: &str| {
        let o = run(id, program);
        assert_eq!(o.goal, Some(false), "{id} {program:?}: {o:?}");
    };
    // Twisting the cap the closing way, or without holding the bottle, does not open it.
    miss("ico-05", "close_gripper()\ntwist_gripper(-1.6)\n");
    miss("ico-05", "twist_gripper(1.6)\n");
    // Pouring: the level is the gesture's, not any level; and only from the jug.
    miss(
        "ico-02",
        "pour_into_obj_at_pos(detect_obj_pos('cup'), 0.03)\n",
    );
    pass(
        "ico-02",
        "pour_into_obj_at_pos(detect_obj_pos('cup'), 0.06)\n",
    );
    // A squeeze away from the cup does not go into it.
    miss("ico-08", "move_in_direction([0, 1, 0], 0.15)\nsqueeze()\n");
    // Drawing another shape, or off the paper, is not drawing this one.
    miss(
        "dei-07",
        "draw_path([[0, 0, 0], [0.06, 0, 0], [0.06, 0.06, 0], [0, 0.06, 0], [0, 0, 0]], detect_obj_pos('paper'))\n",
    );
    miss(
        "dei-07",
        "draw_path(detect_traced_path(), [0.5, 0.3, 0.0])\n",
    );
    // ico-14: the square again, a triangle is not.
    miss(
        "ico-14",
        "p = detect_obj_pos('paper')\np[1] += 0.08\ndraw_path([[0, 0, 0], [0.06, 0, 0], [0.03, 0.05, 0], [0, 0, 0]], p)\n",
    );
    // A turn too small is not turning around; the door must be the door's handle.
    miss("sem-04", "rotate_in_place(0.5)\n");
    miss("ico-19", "open_door_at_pos([0.5, -0.1, 0.25])\n");
    // Trash put beside the bin is not in it.
    miss(
        "dei-08",
        "for pos in detect_referred_objs_pos('trash'):\n    pick_up_obj_at_pos(pos)\n    place_obj_at_pos([0.55, -0.2, 0.0])\n",
    );
    // Pushing the wrong way; asking after picking the cup up; not stopping.
    miss("ico-06", "move_in_direction([0, -1, 0], 0.1)\n");
    miss("sym-02", "close_gripper()\nask('Like this?')\n");
    miss("sym-04", "say('ok')\n");
}
