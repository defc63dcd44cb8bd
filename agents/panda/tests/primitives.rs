//! Every primitive's success and failure paths on the simulated arm, the safety limits, stop,
//! and determinism of the robot agent under the virtual-clock driver.

use deixis_panda::kinematics::{forward, A_MAX, DOF, V_MAX};
use deixis_panda::sim::{Panda, Safety};
use deixis_panda::trajectory::DT_S;
use deixis_panda::world::{Door, Drawer, Object, World, DEFAULT_TOOLS};
use deixis_panda::{Goal, RobotAgent};
use deixis_runtime::SimDriver;
use deixis_schemas::{
    decode, CommandFailure, Envelope, Primitive, RobotCommand, RobotResult, RobotState,
};

fn tools() -> Panda {
    Panda::new(World::fetch_tools_task(&DEFAULT_TOOLS), Safety::default())
}

fn object_pos(p: &Panda, id: &str) -> [f64; 3] {
    p.state.world.object(id).unwrap().center
}

fn run(p: &mut Panda, primitive: &Primitive) -> Result<usize, CommandFailure> {
    p.start(primitive).map_err(|f| {
        eprintln!("{primitive:?}: {}", f.detail);
        f.reason
    })?;
    Ok(p.run_to_end())
}

/// Steps a primitive, checking joint and TCP speeds on every period.
fn run_checked(p: &mut Panda, primitive: &Primitive) -> Result<usize, CommandFailure> {
    p.start(primitive).map_err(|f| {
        eprintln!("{primitive:?}: {}", f.detail);
        f.reason
    })?;
    let scale = p.safety.speed.joint_scale;
    let mut n = 0;
    while p.busy() {
        let q0 = p.state.q;
        let t0 = forward(&q0).tcp.translation.vector;
        p.step();
        n += 1;
        for i in 0..DOF {
            let v = (p.state.q[i] - q0[i]).abs() / DT_S;
            assert!(v <= V_MAX[i] * scale * 1.001, "joint {i} at {v} rad/s");
        }
        let t1 = forward(&p.state.q).tcp.translation.vector;
        assert!(
            (t1 - t0).norm() / DT_S <= p.safety.speed.tcp_speed_m_s * 1.01,
            "TCP too fast"
        );
        assert!(p.safety.contains(&t1), "left the workspace");
    }
    Ok(n)
}

#[test]
fn pick_up_and_hand_over() {
    let mut p = tools();
    let pos = object_pos(&p, "obj-2");
    run_checked(&mut p, &Primitive::PickUpObjAtPos { pos_m: pos }).unwrap();
    assert!(Goal::ObjectHeld {
        object: "obj-2".into()
    }
    .holds(&p.state));
    // The object moved up with the hand.
    assert!(object_pos(&p, "obj-2")[2] > pos[2] + 0.05);
    let hand = [0.55, -0.3, 0.3];
    run_checked(&mut p, &Primitive::HandOverAtPos { pos_m: hand }).unwrap();
    assert!(Goal::HandedOver {
        object: "obj-2".into(),
        hand_m: hand,
        radius_m: 0.02
    }
    .holds(&p.state));
    assert!(!Goal::ObjectHeld {
        object: "obj-2".into()
    }
    .holds(&p.state));
    assert!(!Goal::HandedOver {
        object: "obj-1".into(),
        hand_m: hand,
        radius_m: 0.02
    }
    .holds(&p.state));
}

#[test]
fn place_settles_on_the_table() {
    let mut p = tools();
    let pos = object_pos(&p, "obj-1");
    run(&mut p, &Primitive::PickUpObjAtPos { pos_m: pos }).unwrap();
    let target = [0.35, -0.40, 0.0];
    run_checked(&mut p, &Primitive::PlaceObjAtPos { pos_m: target }).unwrap();
    let o = p.state.world.object("obj-1").unwrap();
    assert!(
        (o.center[2] - o.half_extents[2]).abs() < 1e-9,
        "rests on the table: z {}",
        o.center[2]
    );
    assert!(Goal::ObjectNear {
        object: "obj-1".into(),
        point_m: [0.35, -0.40, 0.0125],
        radius_m: 0.01
    }
    .holds(&p.state));
    assert_eq!(p.state.held_id(), None);
}

#[test]
fn grasp_failures() {
    let mut p = tools();
    assert_eq!(
        run(
            &mut p,
            &Primitive::PickUpObjAtPos {
                pos_m: [0.3, -0.5, 0.01]
            }
        ),
        Err(CommandFailure::NothingToGrasp)
    );
    assert_eq!(
        run(
            &mut p,
            &Primitive::PlaceObjAtPos {
                pos_m: [0.3, -0.5, 0.0]
            }
        ),
        Err(CommandFailure::GripperEmpty)
    );
    assert_eq!(
        run(
            &mut p,
            &Primitive::HandOverAtPos {
                pos_m: [0.5, 0.0, 0.3]
            }
        ),
        Err(CommandFailure::GripperEmpty)
    );
    let pos = object_pos(&p, "obj-3");
    run(&mut p, &Primitive::PickUpObjAtPos { pos_m: pos }).unwrap();
    let other = object_pos(&p, "obj-1");
    assert_eq!(
        run(&mut p, &Primitive::PickUpObjAtPos { pos_m: other }),
        Err(CommandFailure::GripperNotEmpty)
    );
}

#[test]
fn failures_leave_the_arm_where_it_was() {
    let mut p = tools();
    let before = p.state.clone();
    assert_eq!(
        run(
            &mut p,
            &Primitive::MoveGripperToPos {
                pos_m: [2.0, 0.0, 0.3]
            }
        ),
        Err(CommandFailure::OutOfWorkspace)
    );
    assert_eq!(
        run(
            &mut p,
            &Primitive::MoveGripperToPos {
                pos_m: [0.85, 0.7, 0.95]
            }
        ),
        Err(CommandFailure::Unreachable)
    );
    // Fingertips into the table top.
    assert_eq!(
        run(
            &mut p,
            &Primitive::MoveGripperToPos {
                pos_m: [0.3, -0.4, 0.0]
            }
        ),
        Err(CommandFailure::Collision)
    );
    assert_eq!(
        run(
            &mut p,
            &Primitive::MoveGripperToPos {
                pos_m: [f64::NAN, 0.0, 0.3]
            }
        ),
        Err(CommandFailure::InvalidArgument)
    );
    assert_eq!(
        run(
            &mut p,
            &Primitive::MoveInDirection {
                direction: [0.0, 0.0, 0.0],
                distance_m: 0.1
            }
        ),
        Err(CommandFailure::InvalidArgument)
    );
    assert_eq!(p.state, before);
}

#[test]
fn moves_and_gripper() {
    let mut p = tools();
    run_checked(
        &mut p,
        &Primitive::MoveGripperToPos {
            pos_m: [0.45, 0.2, 0.3],
        },
    )
    .unwrap();
    let t = p.state.tcp().translation.vector;
    assert!((t - nalgebra::Vector3::new(0.45, 0.2, 0.3)).norm() < 1e-3);
    // Pointing down.
    assert!((p.state.tcp().rotation * nalgebra::Vector3::z()).z < -0.999);
    run_checked(
        &mut p,
        &Primitive::MoveInDirection {
            direction: [0.0, 0.0, 2.0],
            distance_m: 0.1,
        },
    )
    .unwrap();
    assert!((p.state.tcp().translation.vector.z - 0.4).abs() < 1e-3);
    run(&mut p, &Primitive::CloseGripper).unwrap();
    assert!(p.state.gripper < 1e-9);
    run(&mut p, &Primitive::OpenGripper).unwrap();
    assert!((p.state.gripper - 0.08).abs() < 1e-9);
}

#[test]
fn close_gripper_over_an_object_grasps_it() {
    let mut p = tools();
    let pos = object_pos(&p, "obj-2");
    run(
        &mut p,
        &Primitive::MoveGripperToPos {
            pos_m: [pos[0], pos[1], 0.15],
        },
    )
    .unwrap();
    // Turn so the fingers close across the screwdriver, then go down (a planner would do this
    // with pick_up_obj_at_pos; here the primitives one by one).
    p.start(&Primitive::PickUpObjAtPos { pos_m: pos }).unwrap();
    p.run_to_end();
    run(&mut p, &Primitive::PlaceObjAtPos { pos_m: pos }).unwrap();
    assert_eq!(p.state.held_id(), None);
    run(
        &mut p,
        &Primitive::MoveInDirection {
            direction: [0.0, 0.0, -1.0],
            distance_m: 0.1 - 0.0,
        },
    )
    .unwrap();
    run(&mut p, &Primitive::CloseGripper).unwrap();
    assert_eq!(p.state.held_id(), Some("obj-2"));
    assert!(
        (p.state.gripper - 0.025).abs() < 1e-4,
        "closed on the handle: {}",
        p.state.gripper
    );
}

#[test]
fn open_drawer_opens_only_that_drawer() {
    let mut p = Panda::new(World::open_drawers_task(), Safety::default());
    for (row, col) in [(2, 3), (6, 0), (0, 7)] {
        let handle = p.state.world.drawer(row, col).unwrap().handle();
        run_checked(
            &mut p,
            &Primitive::OpenDrawerAtPos {
                pos_m: handle.into(),
            },
        )
        .unwrap_or_else(|e| panic!("drawer ({row}, {col}): {e:?}"));
        assert!(
            Goal::DrawerOpen { row, col }.holds(&p.state),
            "({row}, {col})"
        );
    }
    let open: Vec<(usize, usize)> = p
        .state
        .world
        .drawers
        .iter()
        .filter(|d| d.is_open())
        .map(|d| (d.row, d.col))
        .collect();
    assert_eq!(open, vec![(0, 7), (2, 3), (6, 0)]);
    assert_eq!(
        run(
            &mut p,
            &Primitive::OpenDrawerAtPos {
                pos_m: [0.3, 0.0, 0.3]
            }
        ),
        Err(CommandFailure::NothingToGrasp)
    );
    let (y, z) = Drawer::face_yz(4, 4);
    assert!(
        !Goal::DrawerOpen { row: 4, col: 4 }.holds(&p.state),
        "{y} {z}"
    );
}

/// Opens the drawer at (`nr`, `nc`), then tries the one at (`row`, `col`): whether it opened,
/// or why not (and that nothing moved then).
fn open_after(nr: usize, nc: usize, row: usize, col: usize) -> Result<(), CommandFailure> {
    let mut p = Panda::new(World::open_drawers_task(), Safety::default());
    let first = p.state.world.drawer(nr, nc).unwrap().handle();
    run_checked(
        &mut p,
        &Primitive::OpenDrawerAtPos {
            pos_m: first.into(),
        },
    )
    .unwrap();
    let handle = p.state.world.drawer(row, col).unwrap().handle();
    let q = p.state.q;
    let result = run(
        &mut p,
        &Primitive::OpenDrawerAtPos {
            pos_m: handle.into(),
        },
    );
    match result {
        Ok(_) => assert!(Goal::DrawerOpen { row, col }.holds(&p.state)),
        Err(_) => assert!(p
            .state
            .q
            .iter()
            .zip(&q)
            .all(|(a, b)| a.to_bits() == b.to_bits())),
    }
    result.map(|_| ())
}

/// A drawer opens with the one above it (or above and beside it) pulled open: the arm comes
/// from below, pitched up, when its usual approach from above would hit the open drawer (it
/// failed every time before). With the drawer beside it open, the handle sits 12 cm deep
/// between the two drawers' sides, no room for the wrist: refused as a collision, nothing
/// moved.
#[test]
fn drawers_open_below_an_open_drawer_not_beside_one() {
    assert_eq!(open_after(2, 3, 3, 3), Ok(()));
    assert_eq!(open_after(3, 5, 4, 4), Ok(()));
    assert_eq!(open_after(4, 2, 4, 3), Err(CommandFailure::Collision));
}

/// The same over the whole highlighted area (rows and columns 2 to 5), each drawer with each
/// neighbour above or beside it open: 47 of 48 open below an open drawer, none beside one.
/// Slow unoptimised: `cargo test --release -p deixis-panda --test primitives -- --ignored`.
#[test]
#[ignore = "a sweep: run it in release"]
fn drawers_open_below_an_open_drawer_sweep() {
    let (mut below, mut beside) = (0, 0);
    for row in 2..=5_usize {
        for col in 2..=5_usize {
            for (dr, dc) in [(-1_i32, -1_i32), (-1, 0), (-1, 1), (0, -1), (0, 1)] {
                let (nr, nc) = ((row as i32 + dr) as usize, (col as i32 + dc) as usize);
                let opened = open_after(nr, nc, row, col).is_ok();
                if dr == 0 {
                    beside += usize::from(opened);
                } else {
                    below += usize::from(opened);
                }
            }
        }
    }
    eprintln!("{below} of 48 opened below an open drawer, {beside} of 32 beside one");
    assert!(below >= 46, "{below} of 48");
    assert_eq!(beside, 0);
}

#[test]
fn point_at_closes_the_gripper_above_the_target() {
    let mut p = tools();
    let pos = object_pos(&p, "obj-4");
    run_checked(&mut p, &Primitive::PointAtPos { pos_m: pos }).unwrap();
    assert!(p.state.gripper < 1e-9);
    let t = p.state.tcp().translation.vector;
    assert!((t.x - pos[0]).abs() < 1e-3 && (t.y - pos[1]).abs() < 1e-3 && t.z > pos[2] + 0.1);
    // Drawers are pointed at from the front.
    let mut d = Panda::new(World::open_drawers_task(), Safety::default());
    let handle = d.state.world.drawer(3, 3).unwrap().handle();
    run_checked(
        &mut d,
        &Primitive::PointAtPos {
            pos_m: handle.into(),
        },
    )
    .unwrap();
    assert!(d.state.tcp().translation.vector.x < handle.x);
}

#[test]
fn stop_brakes_within_the_acceleration_limits() {
    let mut p = tools();
    p.start(&Primitive::MoveGripperToPos {
        pos_m: [0.4, -0.4, 0.2],
    })
    .unwrap();
    for _ in 0..25 {
        p.step();
    }
    p.stop();
    let scale = p.safety.speed.joint_scale;
    let mut prev = p.state.q;
    let mut prev_v: Vec<f64> = vec![f64::INFINITY; DOF];
    let mut steps = 0;
    while p.busy() {
        p.step();
        steps += 1;
        for i in 0..DOF {
            let v = (p.state.q[i] - prev[i]) / DT_S;
            assert!(v.abs() <= prev_v[i].abs() + 1e-12, "speeds only fall");
            if prev_v[i].is_finite() {
                assert!((v - prev_v[i]).abs() / DT_S <= A_MAX[i] * scale * 1.01);
            }
            prev_v[i] = v;
        }
        prev = p.state.q;
    }
    assert!(steps > 0 && steps < 100, "braked in {steps} periods");
}

/// A world with a water jug (full) and an empty cup, the jug in the gripper.
fn pouring() -> Panda {
    let mut world = World::empty();
    let mut cup = Object::resting("cup", "cup", [0.5, 0.0, 0.05], 0.0, [0.035, 0.035, 0.05]);
    cup.container = true;
    let mut jug = Object::resting("jug", "jug", [0.45, 0.2, 0.1], 0.0, [0.0325, 0.0325, 0.1]);
    jug.container = true;
    jug.fill_m = 0.15;
    world.objects = vec![cup, jug];
    let mut p = Panda::new(world, Safety::default());
    run(
        &mut p,
        &Primitive::PickUpObjAtPos {
            pos_m: [0.45, 0.2, 0.1],
        },
    )
    .unwrap();
    p
}

fn volume(p: &Panda, id: &str) -> f64 {
    let o = p.state.world.object(id).unwrap();
    let wall = deixis_panda::world::CONTAINER_WALL;
    4.0 * (o.half_extents[0] - wall) * (o.half_extents[1] - wall) * o.fill_m
}

#[test]
fn pouring_fills_to_the_height_and_keeps_the_volume() {
    let mut p = pouring();
    let before = volume(&p, "jug") + volume(&p, "cup");
    run_checked(
        &mut p,
        &Primitive::PourIntoObjAtPos {
            pos_m: [0.5, 0.0, 0.05],
            height_m: 0.06,
        },
    )
    .unwrap();
    assert!((p.state.world.object("cup").unwrap().fill_m - 0.06).abs() < 1e-9);
    assert!((volume(&p, "jug") + volume(&p, "cup") - before).abs() < 1e-12);
    assert_eq!(
        p.state.held_id(),
        Some("jug"),
        "the jug stays in the gripper"
    );
    // More than the jug holds, deeper than the cup, or into something that is no container:
    // refused before anything moves.
    for (pos_m, height_m) in [([0.5, 0.0, 0.05], 0.09), ([0.5, 0.0, 0.05], 0.2)] {
        let mut jugless = p.clone();
        jugless.state.world.objects[1].fill_m = 0.01;
        let before = jugless.state.clone();
        let e = jugless.start(&Primitive::PourIntoObjAtPos { pos_m, height_m });
        assert_eq!(
            e.map_err(|f| f.reason),
            Err(CommandFailure::InvalidArgument)
        );
        assert!(!jugless.busy());
        assert_eq!(jugless.state, before);
    }
    let mut empty = tools();
    let e = empty.start(&Primitive::PourIntoObjAtPos {
        pos_m: [0.5, 0.0, 0.05],
        height_m: 0.05,
    });
    assert_eq!(e.map_err(|f| f.reason), Err(CommandFailure::GripperEmpty));
}

#[test]
fn twisting_turns_what_the_gripper_holds_and_stops_at_the_wrist_limit() {
    let mut p = tools();
    let pos = object_pos(&p, "obj-6");
    run(&mut p, &Primitive::PickUpObjAtPos { pos_m: pos }).unwrap();
    let yaw = p.state.world.object("obj-6").unwrap().yaw;
    let centre = object_pos(&p, "obj-6");
    run_checked(&mut p, &Primitive::TwistGripper { angle_rad: 1.0 }).unwrap();
    let o = p.state.world.object("obj-6").unwrap();
    let mut turned = o.yaw - yaw;
    if turned < -std::f64::consts::PI {
        turned += 2.0 * std::f64::consts::PI;
    }
    assert!(
        (turned - 1.0).abs() < 0.02,
        "turned {turned} rad counter-clockwise"
    );
    let moved = (0..3)
        .map(|i| (o.center[i] - centre[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(moved < 0.005, "it turns in place: moved {moved} m");
    let before = p.state.clone();
    let e = p.start(&Primitive::TwistGripper { angle_rad: 5.0 });
    assert_eq!(e.map_err(|f| f.reason), Err(CommandFailure::Unreachable));
    assert!(!p.busy());
    assert_eq!(p.state, before);
    // Turning the arm about its base: joint 1, and only it.
    let mut r = tools();
    run_checked(&mut r, &Primitive::RotateInPlace { angle_rad: 1.5 }).unwrap();
    assert!((r.state.q[0] - 1.5).abs() < 1e-9);
    let e = r.start(&Primitive::RotateInPlace { angle_rad: 2.0 });
    assert_eq!(e.map_err(|f| f.reason), Err(CommandFailure::Unreachable));
}

#[test]
fn a_door_swings_open_about_its_hinge_and_blocks_the_arm_when_closed() {
    let mut world = World::empty();
    world.doors.push(Door {
        name: "door".into(),
        hinge: [0.6, -0.2],
        width: 0.3,
        z: [0.05, 0.45],
        angle: 0.0,
    });
    let mut p = Panda::new(world, Safety::default());
    // Through the closed door is a collision.
    let e = p.start(&Primitive::MoveGripperToPos {
        pos_m: [0.66, -0.05, 0.25],
    });
    assert_eq!(e.map_err(|f| f.reason), Err(CommandFailure::Collision));
    let handle: [f64; 3] = p.state.world.doors[0].handle().into();
    run_checked(&mut p, &Primitive::OpenDoorAtPos { pos_m: handle }).unwrap();
    let angle = p.state.world.doors[0].angle;
    assert!(angle > 1.0, "open {angle} rad");
    assert!(Goal::DoorOpen {
        door: "door".into(),
        min_rad: 1.0
    }
    .holds(&p.state));
    assert_eq!(p.state.door, None, "the gripper let go");
    let e = p.start(&Primitive::OpenDoorAtPos {
        pos_m: [0.3, 0.3, 0.25],
    });
    assert_eq!(e.map_err(|f| f.reason), Err(CommandFailure::NothingToGrasp));
}

#[test]
fn released_over_a_bin_an_object_falls_in() {
    let mut p = tools();
    let mut bin = Object::resting("bin", "bin", [0.3, 0.4, 0.15], 0.0, [0.15, 0.15, 0.15]);
    bin.container = true;
    p.state.world.objects.push(bin);
    let pos = object_pos(&p, "obj-6");
    run(&mut p, &Primitive::PickUpObjAtPos { pos_m: pos }).unwrap();
    run_checked(
        &mut p,
        &Primitive::PlaceObjAtPos {
            pos_m: [0.3, 0.4, 0.3],
        },
    )
    .unwrap();
    let o = p.state.world.object("obj-6").unwrap();
    let floor = deixis_panda::world::CONTAINER_WALL;
    assert!(
        (o.center[2] - o.half_extents[2] - floor).abs() < 1e-9,
        "{:?}",
        o.center
    );
    assert!(Goal::ObjectInside {
        object: "obj-6".into(),
        container: "bin".into()
    }
    .holds(&p.state));
}

fn command(seq: u64, id: u64, primitive: Primitive) -> Vec<u8> {
    let envelope = Envelope {
        source: "planner".into(),
        build: "test".into(),
        stream: "robot/command".into(),
        seq,
        stamp_ns: 0,
        causes: vec![],
    };
    deixis_schemas::encode(&RobotCommand {
        envelope,
        command_id: id,
        primitive,
    })
}

fn agent_run() -> Vec<(String, Vec<u8>)> {
    let world = World::fetch_tools_task(&DEFAULT_TOOLS);
    let pick = world.object("obj-5").unwrap().center;
    let mut sim = SimDriver::new(7, 0);
    sim.add(Box::new(RobotAgent::new(world, Safety::default())))
        .unwrap();
    let s = 1_000_000_000;
    sim.inject(
        "robot/command",
        command(
            0,
            1,
            Primitive::Say {
                text: "Do you mean the wrench?".into(),
            },
        ),
        s,
    )
    .unwrap();
    sim.inject(
        "robot/command",
        command(1, 2, Primitive::PickUpObjAtPos { pos_m: pick }),
        s + 1,
    )
    .unwrap();
    sim.inject(
        "robot/command",
        command(2, 3, Primitive::OpenGripper),
        s + 2,
    )
    .unwrap();
    sim.inject(
        "robot/command",
        command(
            3,
            4,
            Primitive::HandOverAtPos {
                pos_m: [0.5, -0.3, 0.3],
            },
        ),
        8 * s,
    )
    .unwrap();
    sim.inject(
        "robot/command",
        command(
            4,
            5,
            Primitive::MoveGripperToPos {
                pos_m: [9.0, 0.0, 0.0],
            },
        ),
        14 * s,
    )
    .unwrap();
    let mut out = Vec::new();
    sim.run_until(15 * s, &mut |m| {
        out.push((m.stream.clone(), m.payload.clone()));
    });
    assert!(sim.errors().is_empty(), "{:?}", sim.errors());
    out
}

#[test]
fn robot_agent_runs_commands_and_is_deterministic() {
    let a = agent_run();
    assert_eq!(a, agent_run(), "same commands, same bytes");
    let results: Vec<RobotResult> = a
        .iter()
        .filter(|(s, _)| s == "robot/result")
        .map(|(_, p)| decode(p).unwrap())
        .collect();
    let summary: Vec<(u64, Option<CommandFailure>)> =
        results.iter().map(|r| (r.command_id, r.failure)).collect();
    assert_eq!(
        summary,
        vec![
            (1, None),
            (3, Some(CommandFailure::Busy)),
            (2, None),
            (4, None),
            (5, Some(CommandFailure::OutOfWorkspace))
        ]
    );
    let states: Vec<RobotState> = a
        .iter()
        .filter(|(s, _)| s == "robot/state")
        .map(|(_, p)| decode(p).unwrap())
        .collect();
    // 100 Hz over 15 s of virtual time, plus the first state at start.
    assert_eq!(states.len(), 1501);
    assert!(states
        .iter()
        .any(|s| s.held_object.as_deref() == Some("obj-5")));
    assert_eq!(states.last().unwrap().held_object, None);
    assert!(states
        .windows(2)
        .all(|w| w[1].envelope.stamp_ns - w[0].envelope.stamp_ns == 10_000_000));
    assert!(a.iter().any(|(s, _)| s == "robot/say"));
}

#[test]
fn malformed_command_is_an_error_not_a_panic() {
    let mut sim = SimDriver::new(1, 0);
    sim.add(Box::new(RobotAgent::new(World::empty(), Safety::default())))
        .unwrap();
    let envelope = Envelope {
        source: "planner".into(),
        build: "t".into(),
        stream: "robot/command".into(),
        seq: 0,
        stamp_ns: 0,
        causes: vec![],
    };
    let bad = serde_json::json!({"envelope": envelope, "command_id": 1, "primitive": {"primitive": "fly"}});
    sim.inject("robot/command", serde_json::to_vec(&bad).unwrap(), 5)
        .unwrap();
    sim.run_until(100_000_000, &mut |_| {});
    assert_eq!(sim.errors().len(), 1);
    assert!(
        sim.errors()[0].reason.contains("robot/command"),
        "{}",
        sim.errors()[0]
    );
}
