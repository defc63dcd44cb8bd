//! The program language: what runs, and every kind of bad program an LLM can write.

use deixis_planner::lang::{run, Host, Limits, Signature, Value};

/// A host with the robot API, recording calls.
#[derive(Default)]
struct Recorder {
    calls: Vec<(String, Vec<Value>)>,
}

const API: [(&str, usize, usize, &[&str]); 9] = [
    ("detect_referred_obj_pos", 1, 1, &[]),
    ("detect_hand_center_pos", 0, 0, &[]),
    ("get_obj_names", 0, 0, &[]),
    ("pick_up_obj_at_pos", 1, 1, &[]),
    ("move_gripper_to_pos", 1, 1, &[]),
    ("open_gripper", 0, 0, &[]),
    ("open_drawer_at_pos", 1, 1, &[]),
    ("say", 1, 1, &["kind"]),
    ("move_in_direction", 2, 2, &["speed"]),
];

impl Host for Recorder {
    fn signature(&self, name: &str) -> Option<Signature> {
        API.iter().find(|a| a.0 == name).map(|a| Signature {
            min_args: a.1,
            max_args: a.2,
            keywords: a.3.to_vec(),
        })
    }
    fn call(
        &mut self,
        name: &str,
        args: &[Value],
        _kwargs: &[(String, Value)],
    ) -> Result<Value, String> {
        self.calls.push((name.to_string(), args.to_vec()));
        match name {
            "detect_referred_obj_pos" => Ok(Value::Vec3([0.4, 0.1, 0.0125])),
            "detect_hand_center_pos" => Ok(Value::Vec3([0.9, -0.1, 0.35])),
            "get_obj_names" => Ok(Value::List(vec![
                Value::Str("hex_screwdriver".into()),
                Value::Str("pliers".into()),
            ])),
            "pick_up_obj_at_pos" | "move_gripper_to_pos" | "open_drawer_at_pos" => args[0]
                .as_vec3()
                .map(|_| Value::None)
                .ok_or_else(|| format!("expected a position, got a {}", args[0].type_name())),
            _ => Ok(Value::None),
        }
    }
}

fn ok(src: &str) -> Recorder {
    let mut host = Recorder::default();
    run(src, &mut host, Limits::default()).unwrap_or_else(|e| panic!("{e}\n{src}"));
    host
}

fn fails(src: &str) -> (String, Recorder) {
    let mut host = Recorder::default();
    let e = run(src, &mut host, Limits::default()).expect_err(src);
    (e.to_string(), host)
}

#[test]
fn the_papers_give_me_that_tool_program() {
    let host = ok("# Instruction: give me that tool\n# Gesture: pointing\ntool_pos = detect_referred_obj_pos('tool')\npick_up_obj_at_pos(tool_pos)\nhand_pos = detect_hand_center_pos()\nmove_gripper_to_pos(hand_pos + [0, 0, 0.05])\nopen_gripper()\n");
    let names: Vec<&str> = host.calls.iter().map(|c| c.0.as_str()).collect();
    assert_eq!(
        names,
        [
            "detect_referred_obj_pos",
            "pick_up_obj_at_pos",
            "detect_hand_center_pos",
            "move_gripper_to_pos",
            "open_gripper"
        ]
    );
    // Arithmetic on positions is element-wise.
    let moved = host.calls[3].1[0].as_vec3().unwrap();
    assert!((moved[2] - 0.40).abs() < 1e-12 && (moved[0] - 0.9).abs() < 1e-12);
}

#[test]
fn loops_conditions_lists_tuples_and_keywords() {
    let host = ok("names = get_obj_names()\nfor i, n in [(0, 'a'), (1, 'b')]:\n    if i == 0 and n in ['a']:\n        say('first ' + n)\n    elif i > 0:\n        say('then', kind='statement')\n    else:\n        pass\np = detect_hand_center_pos()\np[2] += 0.1\nx, y, z = p\nmove_in_direction([x - x, 0, 1], 0.1 * 2, speed=0.5)\nif len(names) == 2: say(names[-1])\n");
    let said: Vec<String> = host
        .calls
        .iter()
        .filter(|c| c.0 == "say")
        .map(|c| format!("{:?}", c.1[0]))
        .collect();
    assert_eq!(
        said,
        ["Str(\"first a\")", "Str(\"then\")", "Str(\"pliers\")"]
    );
    let dir = &host
        .calls
        .iter()
        .find(|c| c.0 == "move_in_direction")
        .unwrap()
        .1;
    assert_eq!(dir[1], Value::Float(0.2));
    assert_eq!(dir[0].as_vec3(), Some([0.0, 0.0, 1.0]));
}

#[test]
fn prose_and_syntax_errors_say_where() {
    let (e, host) =
        fails("Sure! Here is the code you asked for:\nmove_gripper_to_pos([0.4, 0, 0.1])");
    assert!(
        e.starts_with("line 1, column 5") && e.contains("`!`"),
        "{e}"
    );
    assert!(host.calls.is_empty());
    let (e, _) = fails("move_gripper_to_pos([0.4, 0, 0.1]\n");
    assert!(e.contains("not closed"), "{e}");
    let (e, _) = fails("if True:\nsay('x')\n");
    assert!(e.contains("line 2") && e.contains("indented block"), "{e}");
    let (e, _) = fails("say('unterminated)\n");
    assert!(e.contains("string is not closed"), "{e}");
}

#[test]
fn empty_output_is_an_error() {
    let (e, _) = fails("");
    assert!(e.contains("empty"), "{e}");
    let (e, _) = fails("# only a comment\n\n");
    assert!(e.contains("empty"), "{e}");
}

#[test]
fn unknown_functions_and_wrong_arity_stop_before_anything_runs() {
    let (e, host) = fails("open_gripper()\nlaunch_rockets()\n");
    assert!(
        e.contains("line 2, column 1") && e.contains("unknown function `launch_rockets`"),
        "{e}"
    );
    assert!(host.calls.is_empty(), "nothing ran: {:?}", host.calls);
    let (e, host) = fails("open_gripper()\nmove_gripper_to_pos()\n");
    assert!(e.contains("takes 1 arguments, 0 given"), "{e}");
    assert!(host.calls.is_empty());
    let (e, _) = fails("say('x', volume=11)\n");
    assert!(e.contains("no argument `volume`"), "{e}");
}

#[test]
fn wrong_types_are_reported_at_the_call() {
    let (e, _) = fails("pick_up_obj_at_pos('the red one')\n");
    assert!(
        e.contains("line 1, column 1") && e.contains("expected a position, got a str"),
        "{e}"
    );
    let (e, _) = fails("x = 'a' - 1\n");
    assert!(e.contains("cannot apply `-` to a str and a int"), "{e}");
    let (e, _) = fails("p = detect_hand_center_pos()\nq = p[3]\n");
    assert!(e.contains("line 2") && e.contains("out of range"), "{e}");
    let (e, _) = fails("x = 1 / 0\n");
    assert!(e.contains("division by zero"), "{e}");
}

#[test]
fn import_exec_attributes_and_dunders_are_refused() {
    for (src, needle) in [
        ("import os\n", "`import` is not allowed"),
        ("from os import system\n", "`from` is not allowed"),
        ("exec('print(1)')\n", "`exec` is not allowed"),
        ("eval('1')\n", "`eval` is not allowed"),
        ("x = __import__('os')\n", "`__import__` is not allowed"),
        ("x = np.array([1, 2, 3])\n", "attribute access"),
        ("while True:\n    pass\n", "`while` is not allowed"),
        ("def f():\n    pass\n", "`def` is not allowed"),
        ("x = (lambda: 1)\n", "`lambda` is not allowed"),
    ] {
        let (e, host) = fails(src);
        assert!(e.contains(needle), "{src}: {e}");
        assert!(host.calls.is_empty());
    }
}

#[test]
fn endless_loops_and_huge_lists_hit_the_limits() {
    let (e, _) = fails("for i in range(10000):\n    for j in range(10000):\n        x = i + j\n");
    assert!(e.contains("steps") && e.contains("line "), "{e}");
    let (e, _) = fails("x = [0] * 100000000\n");
    assert!(e.contains("more than the 10000 allowed"), "{e}");
    let (e, _) = fails("x = range(1000000000)\n");
    assert!(e.contains("allowed"), "{e}");
    let (e, _) = fails("s = 'ab' * 1000000\n");
    assert!(e.contains("string of"), "{e}");
    let (e, _) = fails("x = [0]\nfor i in range(20):\n    x = x + x\n");
    assert!(e.contains("list of"), "{e}");
    let (e, _) = fails("for i in range(500):\n    open_gripper()\n");
    assert!(e.contains("more than 200 API calls"), "{e}");
    let deep = format!("x = {}1{}\n", "(".repeat(200), ")".repeat(200));
    let (e, _) = fails(&deep);
    assert!(e.contains("nested too deeply"), "{e}");
    let (e, _) = fails("x = 9223372036854775807 + 1\n");
    assert!(e.contains("overflow"), "{e}");
}

/// Regression test for issue 20: value size is charged whole. `b = [a] * 10000` with a list
/// `a` of 10,000 built 10^8 cells (an LLM answering it grew `gesture-instruct` to 11.7 GB),
/// and `x = [x]` in a loop nested lists deeper than clone and drop can recurse.
#[test]
fn nested_lists_are_charged_whole_and_nest_at_most_32_deep() {
    let (e, host) = fails("a = [0] * 10000\nb = [a] * 10000\nc = [b] * 10\nopen_gripper()\n");
    assert!(
        e.contains("nested lists counted whole") && e.contains("line 2"),
        "{e}"
    );
    assert!(host.calls.is_empty());
    let (e, _) = fails("a = [0] * 5000\nb = [a, a]\n");
    assert!(e.contains("10002 elements") && e.contains("line 2"), "{e}");
    let (e, _) = fails("x = [0]\nfor i in range(1000):\n    x = [x]\n");
    assert!(e.contains("nested more than 32 deep"), "{e}");
    // Programs of the usual size still run.
    ok("p = [[0.1, 0.2, 0.3]] * 100\nq = [p[0], p[1]]\nfor i in range(20):\n    q = [q]\nopen_gripper()\n");
}
