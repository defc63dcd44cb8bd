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
