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

/// The program for an instruction, or the reason there is none.
pub fn program(instruction: &str) -> Result<String, String> {
    let Some((row, col)) = row_and_column(instruction) else {
        return Err(format!(
            "I heard \"{instruction}\" but no row and column in it."
        ));
    };
    if !(1..=8).contains(&row) || !(1..=8).contains(&col) {
        return Err(format!(
            "The cabinet has rows and columns one to eight; I heard row {row}, column {col}."
        ));
    }
    let heard = instruction.replace(['\'', '\\'], "");
    Ok(format!(
        "# Instruction: {heard}\n\
         # Gesture: (ignored by the language-only baseline)\n\
         say('You asked me to open the drawer in row {row}, column {col}.')\n\
         pos = get_drawer_pos({row}, {col})\n\
         point_at_pos(pos)\n\
         if ask('Is this the drawer you mean?'):\n\
         \x20   open_drawer_at_pos(pos)\n\
         else:\n\
         \x20   say('Sorry, I will not open it.')\n"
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
