//! The `language-baseline` planner: deterministic and language-only, in the spirit of the
//! paper's baseline. It parses a drawer's row and column (words or digits, surviving the
//! mishearings a recogniser makes) and writes the program with the confirmation protocol. It
//! ignores gestures.

/// Words a recogniser puts where a number was said.
const NUMBERS: [(&str, u32); 24] = [
    ("one", 1),
    ("won", 1),
    ("first", 1),
    ("two", 2),
    ("to", 2),
    ("too", 2),
    ("second", 2),
    ("three", 3),
    ("tree", 3),
    ("third", 3),
    ("four", 4),
    ("for", 4),
    ("fourth", 4),
    ("five", 5),
    ("fifth", 5),
    ("six", 6),
    ("sixth", 6),
    ("seven", 7),
    ("seventh", 7),
    ("eight", 8),
    ("ate", 8),
    ("eighth", 8),
    ("nine", 9),
    ("ninth", 9),
];
/// What "row" and "column" come back as.
const ROW: [&str; 5] = ["row", "rows", "rose", "roe", "ro"];
const COLUMN: [&str; 6] = ["column", "columns", "calm", "colum", "collar", "col"];

fn number(word: &str) -> Option<u32> {
    word.parse::<u32>()
        .ok()
        .or_else(|| NUMBERS.iter().find(|(w, _)| *w == word).map(|(_, n)| *n))
}

fn words(text: &str) -> Vec<String> {
    text.to_lowercase()
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(str::to_string)
        .collect()
}

/// Row and column (1-based, as spoken) named in an instruction.
pub fn row_and_column(text: &str) -> Option<(u32, u32)> {
    let w = words(text);
    let after = |keys: &[&str]| {
        w.iter()
            .enumerate()
            .find(|(_, x)| keys.contains(&x.as_str()))
            .and_then(|(i, _)| {
                // "row three" or "third row".
                w.get(i + 1)
                    .and_then(|n| number(n))
                    .or_else(|| i.checked_sub(1).and_then(|j| number(&w[j])))
            })
    };
    Some((after(&ROW)?, after(&COLUMN)?))
}

/// Verbs that ask for an object.
const FETCH: [&str; 7] = ["give", "hand", "pass", "fetch", "bring", "get", "take"];

/// The instruction without characters that would end a program's string literal.
pub fn quoted(instruction: &str) -> String {
    instruction.replace(['\'', '\\', '\n'], "")
}

/// Whether an instruction asks for an object ("give me ...").
pub fn asks_for_object(instruction: &str) -> bool {
    words(instruction)
        .iter()
        .any(|w| FETCH.contains(&w.as_str()))
}

/// The program for a drawer named by row and column, with the confirmation protocol.
pub fn drawer_program(heard: &str, gesture: &str, row: u32, col: u32) -> String {
    format!(
        "# Instruction: {heard}\n\
         # Gesture: {gesture}\n\
         say('You asked me to open the drawer in row {row}, column {col}.')\n\
         pos = get_drawer_pos({row}, {col})\n\
         point_at_pos(pos)\n\
         if ask('Is this the drawer you mean?'):\n\
         \x20   open_drawer_at_pos(pos)\n\
         else:\n\
         \x20   say('Sorry, I will not open it.')\n"
    )
}

/// The hand-over program for an object found by `find` (a perception call), with the
/// confirmation protocol. The object is handed over in front of the person, at the edge of
/// the robot's workspace (the person reaches for it there).
pub fn fetch_program(heard: &str, gesture: &str, find: &str) -> String {
    format!(
        "# Instruction: {heard}\n\
         # Gesture: {gesture}\n\
         pos = {find}\n\
         say('You asked: {heard}.')\n\
         point_at_pos(pos)\n\
         if ask('Is this the one you mean?'):\n\
         \x20   pick_up_obj_at_pos(pos)\n\
         \x20   hand_over_at_pos([0.7, 0.0, 0.45])\n\
         else:\n\
         \x20   say('Sorry, I will not take it.')\n"
    )
}

/// The program for an instruction, or the reason there is none. Drawers by row and column;
/// objects by what is said of them (name, colour, parts), found with `detect_obj_pos`.
pub fn program(instruction: &str) -> Result<String, String> {
    const IGNORED: &str = "(ignored by the language-only baseline)";
    let heard = quoted(instruction);
    if let Some((row, col)) = row_and_column(instruction) {
        if !(1..=8).contains(&row) || !(1..=8).contains(&col) {
            return Err(format!(
                "The cabinet has rows and columns one to eight; I heard row {row}, column {col}."
            ));
        }
        return Ok(drawer_program(&heard, IGNORED, row, col));
    }
    if asks_for_object(instruction) {
        return Ok(fetch_program(
            &heard,
            IGNORED,
            &format!("detect_obj_pos('{heard}')"),
        ));
    }
    Err(format!(
        "I heard \"{instruction}\" but no row and column, and no object asked for."
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_rows_and_columns_through_mishearings() {
        assert_eq!(
            row_and_column("open the drawer in row three column five"),
            Some((3, 5))
        );
        assert_eq!(
            row_and_column("open the door in rose tree calm five"),
            Some((3, 5))
        );
        assert_eq!(
            row_and_column("the third row, 2nd... column 2"),
            Some((3, 2))
        );
        assert_eq!(row_and_column("open that drawer"), None);
        assert!(program("open that drawer").is_err());
        assert!(program("row nine column one").is_err());
        let p = program("open the drawer in row four column six").unwrap();
        assert!(p.contains("get_drawer_pos(4, 6)") && p.contains("ask("));
        crate::lang::parse(&p).unwrap();
    }
}
