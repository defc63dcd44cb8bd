//! The simulated Panda's benchmarks (`just bench-panda`): IK over 10,000 reachable targets, a
//! full pick-and-hand-over trial, and one collision check against a scene of 100 objects.
//! Timing uses the monotonic clock; nothing timed here reaches a recording.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use deixis_panda::collision::{arm_capsules, CollisionWorld};
use deixis_panda::ik::{solve, IkOptions, IkTarget};
use deixis_panda::kinematics::{forward, tcp, Q_MAX, Q_MIN, READY};
use deixis_panda::sim::{Panda, Safety};
use deixis_panda::world::{Object, World, DEFAULT_TOOLS};
use deixis_schemas::Primitive;
use rand::{Rng as _, SeedableRng as _};

use crate::util::percentile;

/// The flags of this benchmark.
#[derive(Args, Debug)]
pub struct PandaArgs {
    /// Where to write the JSON results.
    #[arg(long, default_value = "bench/results/panda.json")]
    out: PathBuf,
    /// IK targets.
    #[arg(long, default_value_t = 10_000)]
    targets: usize,
}

fn micros(start: Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1e6
}

/// `n` IK targets: TCP poses of seeded random joint vectors inside the limits whose TCP lies
/// above the table in front of the robot (reachable by construction).
pub fn reachable_targets(n: usize, seed: u64) -> Vec<IkTarget> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut targets = Vec::with_capacity(n);
    while targets.len() < n {
        let q: [f64; 7] = std::array::from_fn(|i| rng.gen_range(Q_MIN[i]..Q_MAX[i]));
        let pose = tcp(&q);
        let p = pose.translation.vector;
        if p.z > 0.05 && p.x > 0.2 && p.norm() < 0.85 {
            targets.push(IkTarget::from_pose(&pose));
        }
    }
    targets
}

/// Runs the simulated Panda's benchmarks and writes `args.out`.
pub fn run(args: &PandaArgs) -> anyhow::Result<()> {
    // IK: targets are TCP poses of random joint vectors inside the limits whose TCP lies above
    // the table in front of the robot (reachable by construction); every solve starts from the
    // ready pose.
    let targets = reachable_targets(args.targets, 42);
    let opts = IkOptions::default();
    let mut times = Vec::with_capacity(targets.len());
    let mut ok = 0usize;
    let mut worst_mm = 0.0_f64;
    for t in &targets {
        let start = Instant::now();
        let sol = solve(t, &READY, &opts);
        times.push(micros(start));
        if let Some(s) = sol {
            let err = (tcp(&s.q).translation.vector - t.position).norm() * 1e3;
            worst_mm = worst_mm.max(err);
            if err < 1.0 {
                ok += 1;
            }
        }
    }
    times.sort_by(f64::total_cmp);
    let ik = serde_json::json!({
        "targets": targets.len(),
        "median_us": percentile(&times, 0.5),
        "p99_us": percentile(&times, 0.99),
        "success_rate": ok as f64 / targets.len() as f64,
        "worst_error_mm_of_successes": worst_mm,
    });
    eprintln!("bench panda: ik {ik}");

    // A full trial: pick a tool, hand it over, point at the next one, 10 s of robot time or
    // more, stepped at 100 Hz.
    let mut trial_times = Vec::new();
    let mut periods = 0usize;
    for _ in 0..20 {
        let world = World::fetch_tools_task(&DEFAULT_TOOLS);
        let tool = world.object("obj-2").map(|o| o.center).unwrap_or_default();
        let next = world.object("obj-4").map(|o| o.center).unwrap_or_default();
        let start = Instant::now();
        let mut p = Panda::new(world, Safety::default());
        let mut n = 0;
        for primitive in [
            Primitive::PointAtPos { pos_m: tool },
            Primitive::PickUpObjAtPos { pos_m: tool },
            Primitive::HandOverAtPos {
                pos_m: [0.55, -0.3, 0.3],
            },
            Primitive::PointAtPos { pos_m: next },
            Primitive::MoveGripperToPos {
                pos_m: [0.3, 0.0, 0.5],
            },
        ] {
            p.start(&primitive)
                .map_err(|f| anyhow::anyhow!("trial step failed: {}", f.detail))?;
            n += p.run_to_end();
            // The state each period as the agent publishes it.
        }
        trial_times.push(micros(start) / 1e3);
        periods = n;
    }
    trial_times.sort_by(f64::total_cmp);
    let robot_s = periods as f64 * 0.01;
    let trial = serde_json::json!({
        "primitives": 5,
        "robot_time_s": robot_s,
        "median_ms": percentile(&trial_times, 0.5),
        "median_ms_per_10_s_robot_time": percentile(&trial_times, 0.5) * 10.0 / robot_s.max(1e-9),
    });
    eprintln!("bench panda: trial {trial}");

    // Collision: one arm pose against the tools world plus 100 boxes scattered on the table.
    let mut world = World::fetch_tools_task(&DEFAULT_TOOLS);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for i in 0..100 - world.objects.len() {
        let (x, y) = (rng.gen_range(0.2..0.8), rng.gen_range(-0.6..0.6));
        world.objects.push(Object::resting(
            &format!("box-{i:03}"),
            "box",
            [x, y, 0.02],
            rng.gen_range(0.0..3.0),
            [0.02, 0.02, 0.02],
        ));
    }
    let cw = CollisionWorld::new(&world);
    let caps = arm_capsules(&forward(&READY), 0.08);
    let mut ctimes = Vec::new();
    let mut hits = 0;
    for _ in 0..20_000 {
        let start = Instant::now();
        let c = cw.check(&caps, None, &|_| false);
        ctimes.push(micros(start));
        hits += usize::from(c.is_some());
    }
    ctimes.sort_by(f64::total_cmp);
    let collision = serde_json::json!({
        "bodies": cw.len(),
        "median_us": percentile(&ctimes, 0.5),
        "p99_us": percentile(&ctimes, 0.99),
        "contacts_found": hits,
    });
    eprintln!("bench panda: collision {collision}");

    let result = serde_json::json!({
        "command": "just bench-panda",
        "profile": if cfg!(debug_assertions) { "debug" } else { "release" },
        "ik": ik,
        "trial": trial,
        "collision": collision,
    });
    crate::util::write_result(&args.out, &result)
}
