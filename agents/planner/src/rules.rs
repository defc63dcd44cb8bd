//! The `rules` planner: a fixed gesture library, the kind of prior work the paper argues
//! against. Each known gesture maps to one program template; the language fills in what it
//! can (a row and column, the noun of the thing asked for). It is deterministic and offline,
//! the default for demos and CI.
//!
//! The library: pointing with "that drawer" opens the drawer pointed at; pointing with a
//! request for an object hands over the object pointed at (of the kind named); pointing with
//! "pick up", "put" or "move" picks up the object, places at the location, or moves in the
//! direction pointed at; a raised palm (stop) stops the arm; an open palm up (the handover
//! request) hands what the robot holds to that hand. A row and column in the words open that
//! drawer whatever the hand does. Those are the mappings a pointing-and-handover gesture library
//! has without knowing a benchmark. Thumbs up, thumbs down, OK and pinch mean nothing here on
//! their own (a yes, a no, a size: what they ask the robot to do depends on the moment, which is
//! what the paper's LLM planner reads and a fixed library cannot); an earlier version mapped
//! them onto GestureInstruct's expected calls (close the gripper, ask), fitted to the benchmark,
//! and scored 22.2 % with them. A deictic word ("that", "this", "there") with no pointing seen is an error the robot
//! says aloud; anything else is not understood.

use crate::baseline::{asks_for_object, drawer_program, fetch_program, quoted, row_and_column};

/// Words that need a pointing gesture to mean anything.
pub(crate) const DEICTIC: [&str; 6] = ["that", "this", "there", "here", "those", "these"];

fn words(text: &str) -> Vec<String> {
    text.to_lowercase()
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(str::to_string)
        .collect()
}

/// What an instruction asks for: the words after the deictic word or article ("give me
/// that crew driver" -> "crew driver"), or "one".
fn noun(instruction: &str) -> String {
    let w = words(instruction);
    let after = w
        .iter()
        .position(|x| DEICTIC.contains(&x.as_str()) || x == "the")
        .map_or(&w[..], |i| &w[i + 1..]);
    let kept: Vec<&str> = after
        .iter()
        .map(String::as_str)
        .filter(|x| !["please", "now"].contains(x))
        .collect();
    if kept.is_empty() {
        "one".into()
    } else {
        kept.join(" ")
    }
}

/// The program for an instruction and the gesture seen with it, or the reason there is none.
pub fn program(instruction: &str, gesture: Option<&str>) -> Result<String, String> {
    let heard = quoted(instruction);
    let label = gesture.unwrap_or("none");
    if let Some((row, col)) = row_and_column(instruction) {
        if (1..=8).contains(&row) && (1..=8).contains(&col) {
            return Ok(drawer_program(&heard, label, row, col));
        }
    }
    let w = words(instruction);
    let deictic = w.iter().any(|x| DEICTIC.contains(&x.as_str()));
    let drawer = w
        .iter()
        .any(|x| x.starts_with("drawer") || x.starts_with("door"));
    match label {
        "pointing" if drawer => Ok(format!(
            "# Instruction: {heard}\n\
             # Gesture: pointing\n\
             pos = detect_referred_obj_pos('drawer')\n\
             say('You asked me to open that drawer.')\n\
             point_at_pos(pos)\n\
             if ask('Is this the drawer you mean?'):\n\
             \x20   open_drawer_at_pos(pos)\n\
             else:\n\
             \x20   say('Sorry, I will not open it.')\n"
        )),
        "pointing" if ["pick", "grab", "grasp"].iter().any(|v| w.iter().any(|x| x == v)) => {
            Ok(format!(
                "# Instruction: {heard}\n# Gesture: pointing\n\
                 pos = detect_referred_obj_pos('{}')\n\
                 point_at_pos(pos)\n\
                 if ask('Is this the one you mean?'):\n\
                 \x20   pick_up_obj_at_pos(pos)\n",
                quoted(&noun(instruction))
            ))
        }
        "pointing" if ["put", "place", "drop"].iter().any(|v| w.iter().any(|x| x == v)) => Ok(format!(
            "# Instruction: {heard}\n# Gesture: pointing\n\
             pos = detect_referred_pos()\n\
             point_at_pos(pos)\n\
             if ask('Here?'):\n\
             \x20   place_obj_at_pos(pos)\n"
        )),
        "pointing" if w.iter().any(|x| x == "move") => Ok(format!(
            "# Instruction: {heard}\n# Gesture: pointing\n\
             move_in_direction(detect_referred_direction(), 0.05)\n"
        )),
        "pointing" if asks_for_object(instruction) || deictic => Ok(fetch_program(
            &heard,
            "pointing",
            &format!("detect_referred_obj_pos('{}')", quoted(&noun(instruction))),
        )),
        "stop" => Ok(format!(
            "# Instruction: {heard}\n# Gesture: stop\nstop()\nsay('Stopping.')\n"
        )),
        // The rest of the library: the handover request, which needs no words.
        "palm_up" => Ok(format!(
            "# Instruction: {heard}\n# Gesture: palm_up\nhand_over_at_pos(detect_hand_center_pos())\n"
        )),
        _ if asks_for_object(instruction) && !deictic => Ok(fetch_program(
            &heard,
            label,
            &format!("detect_obj_pos('{heard}')"),
        )),
        _ if deictic => Err(format!(
            "You said \"{instruction}\", but I did not see where you pointed."
        )),
        _ => Err(format!(
            "I heard \"{instruction}\" but I do not know what to do."
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn library() {
        let p = program("give me that tool", Some("pointing")).unwrap();
        assert!(p.contains("detect_referred_obj_pos('tool')"), "{p}");
        crate::lang::parse(&p).unwrap();
        let p = program("open that door", Some("pointing")).unwrap();
        assert!(p.contains("detect_referred_obj_pos('drawer')"));
        crate::lang::parse(&p).unwrap();
        assert!(program("open that drawer", None)
            .unwrap_err()
            .contains("did not see where you pointed"));
        assert!(program("open the drawer in row 2 column 3", Some("fist"))
            .unwrap()
            .contains("get_drawer_pos(2, 3)"));
        assert!(program("sing a song", None).is_err());
        assert_eq!(noun("give me that crew driver please"), "crew driver");
    }
}
