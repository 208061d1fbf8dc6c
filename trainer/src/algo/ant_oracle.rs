//! Diagnostics on AntGather: is the student or the teacher the weak part?
//!
//! The ant's counterpart of [`crate::algo::oracle`]. Every figure runs the student greedily
//! (the deployment rule: `g = z − φ(s)`, each head's most likely bin) on evaluation seeds,
//! which training never uses; nothing here trains or touches a training stream.
//!
//! - **Reach rate**: from a fresh ant, the monitor samples T_M moves (as in the game); the
//!   torso's end position is the target. The ant goes back to the start and the greedy
//!   student, on `g = φ(s*) − φ(s)`, has T_S steps to bring its torso within ε of the
//!   target's in x-y (checked before its first step and after each; death fails). Targets
//!   the monitor died on are dropped. This is the game's skill, greedy.
//! - **Random-code reward**: task episodes in which the student gets a uniformly random code
//!   in [−5, 5]^K every T_Tea steps (the floor a teacher must beat).
//! - **Oracle reward**: task episodes in which, every T_Tea steps, a scripted subgoal
//!   replaces the teacher: the nearest apple on the floor whose straight path from the torso
//!   keeps a catch range from every bomb (the nearest apple if none does), at most
//!   [`AntDiagnostics::target_distance`] away (the monitor's mean reach, so the subgoal is
//!   the kind the student trained on). Its code is φ of the current observation with the
//!   torso's x-y (in `qpos` and in the torso position) moved there. This is what a subgoal
//!   teacher could get out of this student.
//! - **Code scale**: the mean Euclidean norm of the student's goal `g = φ(s*) − φ(s)` over
//!   the reach targets (the goals the game trained it on), and of `z − φ(s)` at the scripted
//!   subgoals' decisions (goals that gather). A teacher's exploration noise far above these
//!   asks the student for goals it never trained on.
//! - **Sensed-oracle reward** (`trainer diagnose` only): the same rule on what the teacher's
//!   sensors see (objects less than 6 m away in the half-plane ahead, `gather::sighting`),
//!   and straight ahead when no apple is in sight. This is what a subgoal teacher with the
//!   teacher's own observation could get out of this student by that rule.
//!
//! With the deployed agent's own reward between the two task rewards, a low oracle reward
//! says the student cannot be steered (pretraining is the weak part); an oracle reward well
//! above the teacher's says the teacher is.
use hgr_core::policy::{MonitorActs, Obs, StudentActs};
use hgr_core::rng::Pcg32;
use rayon::prelude::*;

use crate::env::ant::deploy::{Outcome, Summary, count_caught};
use crate::env::ant::gather::{AntGather, CATCH_RANGE, Kind, OBS_GATHER, Object, sighting};
use crate::env::ant::{Ant, AntModel, EPSILON, OBS_QPOS, OBS_TORSO_POS, action_of, distance};
use crate::nets::ant::{self as nets, AntGoal, AntMonitor, AntObs, AntStudentModel, CODE};

/// The PRNG stream of a seed's monitor moves (reach targets).
const MONITOR_STREAM: u64 = 0xd1a6_0001;
/// The PRNG stream of a seed's random codes.
const CODE_STREAM: u64 = 0xd1a6_0002;

/// What [`diagnose`] measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AntDiagnostics {
    /// `diag/reach_rate`: fraction of the monitor's targets the greedy student reached.
    pub reach_rate: f64,
    /// `diag/target_distance`: mean x-y distance of those targets from their start (m).
    pub target_distance: f64,
    /// Share of the targets that lie farther than ε from their start (the others a student
    /// that stands still reaches).
    pub far_share: f64,
    /// Fraction of those farther targets the greedy student reached (0 when there are none).
    pub far_reach_rate: f64,
    /// How much nearer the farther targets the student's turn left the torso, on average
    /// (m: the target's distance from the start minus its distance at the turn's end; about
    /// 0 for a student that ignores its goal).
    pub far_progress: f64,
    /// `far_reach_rate` when the student is given another target's goal (the next live
    /// seed's) instead of this one's: a student that ignores its goal scores the same.
    pub decoy_far_reach_rate: f64,
    /// `far_progress` under that other target's goal (m).
    pub decoy_far_progress: f64,
    /// Mean Euclidean norm of the reach targets' goals `g = φ(s*) − φ(s)` from the fresh
    /// ant (code units; 0 when there are no live targets).
    pub target_goal_norm: f64,
    /// Mean Euclidean norm of `z − φ(s)` at the scripted subgoals' decisions (code units).
    pub oracle_goal_norm: f64,
    /// Task episodes with uniformly random codes (`diag/random_code_reward` is the mean
    /// reward).
    pub random: Summary,
    /// Task episodes with the scripted subgoals (`diag/oracle_reward`).
    pub oracle: Summary,
}

/// The settings of [`diagnose`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AntDiagSettings {
    /// The monitor's moves per target (T_M).
    pub t_monitor: usize,
    /// The student's steps per target (T_S).
    pub t_student: usize,
    /// Steps per code in task episodes (T_Tea).
    pub t_teacher: usize,
    /// Reach targets, one per seed.
    pub targets: u64,
    /// Task episodes of each kind (random codes, oracle), one per seed.
    pub episodes: u64,
    /// The first seed (the top bit is cleared, as for every evaluation seed).
    pub seed_offset: u64,
}

/// Runs the three diagnostics. Seeds run in parallel and are summed in seed order, so the
/// figures do not depend on the thread count. An error names what failed (a non-finite
/// weight, MuJoCo).
pub fn diagnose(
    student: &AntStudentModel,
    monitor: &AntMonitor,
    model: &AntModel,
    s: AntDiagSettings,
) -> Result<AntDiagnostics, String> {
    let seed = |i: u64| eval_seed(s, i);
    // The monitor's targets first, then the student's turns toward each: with the target's
    // own goal, and with the next live target's goal (a decoy: what the student reaches of
    // a target it was not told about).
    let targets_of: Vec<Result<Option<AntObs>, String>> = (0..s.targets)
        .into_par_iter()
        .map(|i| monitor_target(monitor, model, s, seed(i)))
        .collect();
    let mut live: Vec<(u64, AntObs)> = Vec::new();
    for (i, t) in targets_of.into_iter().enumerate() {
        if let Some(t) = t? {
            live.push((i as u64, t));
        }
    }
    let turns: Vec<Result<(Reach, Reach), String>> = (0..live.len())
        .into_par_iter()
        .map(|k| {
            let (i, target) = &live[k];
            let decoy = &live[(k + 1) % live.len()].1;
            let own = student_turn(student, model, s, seed(*i), target, target)?;
            let other = student_turn(student, model, s, seed(*i), target, decoy)?;
            Ok((own, other))
        })
        .collect();
    let (mut targets, mut reached, mut dist) = (0u64, 0u64, 0.0f64);
    let (mut far, mut far_reached, mut progress) = (0u64, 0u64, 0.0f64);
    let (mut decoy_reached, mut decoy_progress) = (0u64, 0.0f64);
    let mut goal_norm = 0.0f64;
    for t in turns {
        let (
            Reach {
                ok,
                far: d,
                left,
                goal_norm: g,
            },
            decoy,
        ) = t?;
        targets += 1;
        goal_norm += f64::from(g);
        reached += u64::from(ok);
        dist += f64::from(d);
        if d > EPSILON {
            far += 1;
            far_reached += u64::from(ok);
            progress += f64::from(d - left);
            decoy_reached += u64::from(decoy.ok);
            decoy_progress += f64::from(d - decoy.left);
        }
    }
    let frac = |n: u64, of: u64| if of == 0 { 0.0 } else { n as f64 / of as f64 };
    let target_distance = if targets == 0 {
        f64::from(EPSILON)
    } else {
        dist / targets as f64
    };
    let step_limit = target_distance.max(f64::from(EPSILON));
    let summary = |goals: Goals| task_episodes(student, model, s, goals);
    let (oracle, oracle_goal_norm) = summary(Goals::Oracle { step_limit })?;
    Ok(AntDiagnostics {
        reach_rate: frac(reached, targets),
        target_distance,
        far_share: frac(far, targets),
        far_reach_rate: frac(far_reached, far),
        far_progress: if far == 0 { 0.0 } else { progress / far as f64 },
        decoy_far_reach_rate: frac(decoy_reached, far),
        decoy_far_progress: if far == 0 {
            0.0
        } else {
            decoy_progress / far as f64
        },
        target_goal_norm: if targets == 0 {
            0.0
        } else {
            goal_norm / targets as f64
        },
        oracle_goal_norm,
        random: summary(Goals::Random)?.0,
        oracle,
    })
}

/// Task episodes with [`sensed_oracle_subgoal`]'s codes at most `step_limit` away (use
/// [`AntDiagnostics::target_distance`], as the oracle does), on the seeds of
/// [`diagnose`]'s task episodes: the sensed-oracle reward of the module doc.
pub fn sensed_oracle(
    student: &AntStudentModel,
    model: &AntModel,
    s: AntDiagSettings,
    step_limit: f64,
) -> Result<Summary, String> {
    let goals = Goals::SensedOracle {
        step_limit: step_limit.max(f64::from(EPSILON)),
    };
    Ok(task_episodes(student, model, s, goals)?.0)
}

/// Seed `i` of the diagnostics' episodes (the top bit cleared, as for every evaluation
/// seed).
fn eval_seed(s: AntDiagSettings, i: u64) -> u64 {
    s.seed_offset.wrapping_add(i) & !hgr_core::maze::TRAINING_SEED_BIT
}

/// `s.episodes` greedy task episodes with codes from `goals`, in parallel, summed in seed
/// order: their summary and the mean norm of the student's goal `z − φ(s)` at a decision.
fn task_episodes(
    student: &AntStudentModel,
    model: &AntModel,
    s: AntDiagSettings,
    goals: Goals,
) -> Result<(Summary, f64), String> {
    let played: Vec<Result<(Outcome, GoalNorms), String>> = (0..s.episodes)
        .into_par_iter()
        .map(|i| episode(student, model, s.t_teacher, goals, eval_seed(s, i)))
        .collect();
    let mut norms = GoalNorms::default();
    let mut outcomes = Vec::with_capacity(played.len());
    for p in played {
        outcomes.push(p.map(|(o, n)| {
            norms.sum += n.sum;
            norms.decisions += n.decisions;
            o
        }));
    }
    let mean = if norms.decisions == 0 {
        0.0
    } else {
        norms.sum / norms.decisions as f64
    };
    Ok((Summary::of(outcomes)?, mean))
}

/// The student's goal norms `‖z − φ(s)‖` over an episode's decisions.
#[derive(Debug, Clone, Copy, Default)]
struct GoalNorms {
    /// Their sum.
    sum: f64,
    /// How many decisions.
    decisions: u64,
}

/// The Euclidean norm of `a − b`.
fn norm_of_difference(a: &[f32; CODE], b: &[f32; CODE]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f32>()
        .sqrt()
}

/// One reach target's outcome.
struct Reach {
    /// The student reached it.
    ok: bool,
    /// Its x-y distance from the start (m).
    far: f32,
    /// Its x-y distance from the torso when the student's turn ended (m).
    left: f32,
    /// The norm of the student's goal `φ(goal) − φ(s)` at the start.
    goal_norm: f32,
}

/// The monitor's target on seed `seed` (its observation after T_M sampled moves from the
/// seed's fresh ant): `None` if the moves killed the ant.
fn monitor_target(
    monitor: &AntMonitor,
    model: &AntModel,
    s: AntDiagSettings,
    seed: u64,
) -> Result<Option<AntObs>, String> {
    let mut ant = Ant::new(std::sync::Arc::clone(model), seed).map_err(|e| format!("{e:#}"))?;
    let mut obs = [0.0f32; crate::env::ant::OBS_ANT];
    ant.observe(&mut obs);
    let mut rng = Pcg32::for_stream(seed, MONITOR_STREAM);
    let mut m_acts = MonitorActs::ZERO;
    for t in 0..s.t_monitor {
        let time = t as f32 / s.t_monitor as f32;
        monitor
            .forward(Obs::Dense(&obs), time, &mut m_acts)
            .map_err(|e| e.to_string())?;
        let mut bins = [0u8; crate::env::ant::N_HEADS];
        nets::action_layout()
            .sample(&m_acts.logits, &mut rng, &mut bins)
            .map_err(|e| e.to_string())?;
        if ant.step(&action_of(&bins)).map_err(|e| e.to_string())?.died {
            return Ok(None);
        }
        ant.observe(&mut obs);
    }
    Ok(Some(obs))
}

/// The greedy student's turn from seed `seed`'s fresh ant toward `target`, steered by
/// `g = φ(goal) − φ(s)` (`goal` is `target` but for the decoy): reached within ε in T_S
/// steps (checked before its first step and after each; death fails).
fn student_turn(
    student: &AntStudentModel,
    model: &AntModel,
    s: AntDiagSettings,
    seed: u64,
    target: &AntObs,
    goal: &AntObs,
) -> Result<Reach, String> {
    let mut ant = Ant::new(std::sync::Arc::clone(model), seed).map_err(|e| format!("{e:#}"))?;
    let mut obs = [0.0f32; crate::env::ant::OBS_ANT];
    ant.observe(&mut obs);
    let far = distance(&obs, target);
    let goal_norm = norm_of_difference(
        &student
            .phi
            .embed(Obs::Dense(goal))
            .map_err(|e| e.to_string())?,
        &student
            .phi
            .embed(Obs::Dense(&obs))
            .map_err(|e| e.to_string())?,
    );
    let goal = AntGoal::Target(*goal);
    let mut acts = StudentActs::ZERO;
    let end = |ok: bool, obs: &AntObs| Reach {
        ok,
        far,
        left: distance(obs, target),
        goal_norm,
    };
    if distance(&obs, target) <= EPSILON {
        return Ok(end(true, &obs));
    }
    for _ in 0..s.t_student {
        let bins = student
            .greedy_bins(&obs, &goal, &mut acts)
            .map_err(|e| e.to_string())?;
        let died = ant.step(&action_of(&bins)).map_err(|e| e.to_string())?.died;
        ant.observe(&mut obs);
        if died {
            return Ok(end(false, &obs));
        }
        if distance(&obs, target) <= EPSILON {
            return Ok(end(true, &obs));
        }
    }
    Ok(end(false, &obs))
}

/// Who gives the student its codes in a task episode.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Goals {
    /// Uniform in [−5, 5]^K.
    Random,
    /// The scripted subgoal at most `step_limit` away.
    Oracle { step_limit: f64 },
    /// The scripted subgoal among the objects the teacher's sensors see.
    SensedOracle { step_limit: f64 },
}

/// The scripted subgoal's position from torso `(x, y)`: toward the nearest apple whose path
/// stays clear of the bombs (else the nearest apple), at most `step_limit` away; the torso's
/// own position when no apple is left.
#[must_use]
pub fn oracle_subgoal(x: f64, y: f64, objects: &[Object], step_limit: f64) -> [f64; 2] {
    toward_apple(x, y, objects, step_limit, |_| true).unwrap_or([x, y])
}

/// [`oracle_subgoal`] among the objects the teacher's sensors see from torso `(x, y)` with
/// heading `heading` ([`sighting`], as [`crate::env::ant::gather::sensors`] reads them);
/// `step_limit` straight ahead when no apple is in sight.
#[must_use]
pub fn sensed_oracle_subgoal(
    x: f64,
    y: f64,
    heading: f64,
    objects: &[Object],
    step_limit: f64,
) -> [f64; 2] {
    let seen = |o: &Object| sighting(x, y, heading, o).is_some();
    toward_apple(x, y, objects, step_limit, seen).unwrap_or([
        x + step_limit * heading.cos(),
        y + step_limit * heading.sin(),
    ])
}

/// The point at most `step_limit` from `(x, y)` toward the nearest of the `seen` apples
/// whose path keeps a catch range from every `seen` bomb (else the nearest `seen` apple);
/// none when no apple is seen.
fn toward_apple(
    x: f64,
    y: f64,
    objects: &[Object],
    step_limit: f64,
    seen: impl Fn(&Object) -> bool,
) -> Option<[f64; 2]> {
    let clear = |a: &Object| {
        objects
            .iter()
            .filter(|o| o.kind == Kind::Bomb && seen(o))
            .all(|b| segment_distance([x, y], [a.x, a.y], [b.x, b.y]) >= CATCH_RANGE)
    };
    let dist = |o: &Object| (o.x - x).hypot(o.y - y);
    let nearest = |only_clear: bool| {
        objects
            .iter()
            .filter(|o| o.kind == Kind::Apple && seen(o) && (!only_clear || clear(o)))
            .min_by(|a, b| dist(a).total_cmp(&dist(b)))
    };
    let apple = nearest(true).or_else(|| nearest(false))?;
    let d = dist(apple);
    let k = if d > step_limit { step_limit / d } else { 1.0 };
    Some([x + k * (apple.x - x), y + k * (apple.y - y)])
}

/// The scripted subgoal's code in `env` with the ant observing `obs`: φ of `obs` with the
/// torso's x-y (in `qpos` and in the torso position) moved to [`oracle_subgoal`]'s point at
/// most `step_limit` away (an absolute code, as the paper's teacher gives).
pub fn oracle_code(
    student: &AntStudentModel,
    env: &AntGather,
    obs: &AntObs,
    step_limit: f64,
) -> Result<[f32; CODE], hgr_core::Error> {
    let [x, y, _] = env.ant().torso_pos();
    code_at(
        student,
        obs,
        oracle_subgoal(x, y, env.objects(), step_limit),
    )
}

/// φ of `obs` with the torso's x-y moved to `[gx, gy]`.
fn code_at(
    student: &AntStudentModel,
    obs: &AntObs,
    [gx, gy]: [f64; 2],
) -> Result<[f32; CODE], hgr_core::Error> {
    let mut target = *obs;
    for at in [OBS_QPOS, OBS_TORSO_POS] {
        target[at] = gx as f32;
        target[at + 1] = gy as f32;
    }
    student.phi.embed(Obs::Dense(&target))
}

/// The distance from `p` to the segment `a`–`b`.
fn segment_distance(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 == 0.0 {
        0.0
    } else {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    };
    (a[0] + t * dx - p[0]).hypot(a[1] + t * dy - p[1])
}

/// One greedy task episode on seed `seed` with codes from `goals`, and the norms of the
/// student's goals `z − φ(s)` at its decisions.
fn episode(
    student: &AntStudentModel,
    model: &AntModel,
    t_teacher: usize,
    goals: Goals,
    seed: u64,
) -> Result<(Outcome, GoalNorms), String> {
    let mut env =
        AntGather::new(std::sync::Arc::clone(model), seed).map_err(|e| format!("{e:#}"))?;
    let mut rng = Pcg32::for_stream(seed, CODE_STREAM);
    let mut full = [0.0f32; OBS_GATHER];
    let mut obs = [0.0f32; crate::env::ant::OBS_ANT];
    let mut acts = StudentActs::ZERO;
    let mut z = [0.0f32; CODE];
    let mut out = Outcome::default();
    let mut norms = GoalNorms::default();
    let mut step = 0usize;
    while !env.done() {
        env.observe(&mut full);
        obs.copy_from_slice(&full[..crate::env::ant::OBS_ANT]);
        if step.is_multiple_of(t_teacher.max(1)) {
            z = match goals {
                Goals::Random => core::array::from_fn(|_| rng.next_f32() * 10.0 - 5.0),
                Goals::Oracle { step_limit } => {
                    oracle_code(student, &env, &obs, step_limit).map_err(|e| e.to_string())?
                }
                Goals::SensedOracle { step_limit } => {
                    let [x, y, _] = env.ant().torso_pos();
                    let goal =
                        sensed_oracle_subgoal(x, y, env.ant().heading(), env.objects(), step_limit);
                    code_at(student, &obs, goal).map_err(|e| e.to_string())?
                }
            };
            let here = student
                .phi
                .embed(Obs::Dense(&obs))
                .map_err(|e| e.to_string())?;
            norms.sum += f64::from(norm_of_difference(&z, &here));
            norms.decisions += 1;
        }
        let bins = student
            .greedy_bins(&obs, &AntGoal::Code(z), &mut acts)
            .map_err(|e| e.to_string())?;
        let tr = env.step(&action_of(&bins)).map_err(|e| e.to_string())?;
        out.reward += f64::from(tr.reward);
        out.died |= tr.died;
        out.steps += 1;
        step += 1;
    }
    count_caught(&env, &mut out, None);
    Ok((out, norms))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64, y: f64, kind: Kind) -> Object {
        Object { x, y, kind }
    }

    #[test]
    fn the_oracle_heads_for_the_nearest_clear_apple_within_its_step() {
        // The nearest apple (2, 0) has a bomb on its path; the next (0, 4) is clear.
        let objects = [
            at(2.0, 0.0, Kind::Apple),
            at(1.0, 0.0, Kind::Bomb),
            at(0.0, 4.0, Kind::Apple),
        ];
        assert_eq!(oracle_subgoal(0.0, 0.0, &objects, 10.0), [0.0, 4.0]);
        assert_eq!(oracle_subgoal(0.0, 0.0, &objects, 1.0), [0.0, 1.0]);
        // Every path blocked: the nearest apple anyway.
        let blocked = [at(2.0, 0.0, Kind::Apple), at(1.0, 0.0, Kind::Bomb)];
        assert_eq!(oracle_subgoal(0.0, 0.0, &blocked, 10.0), [2.0, 0.0]);
        // No apple left: stay.
        assert_eq!(oracle_subgoal(3.0, -1.0, &blocked[1..], 1.0), [3.0, -1.0]);
    }

    #[test]
    fn the_sensed_oracle_heads_only_for_apples_in_sight() {
        use crate::env::ant::gather::sensors;
        // Heading +x: the apple behind (−2, 0) and the far one (7, 0) are out of sight.
        let objects = [
            at(-2.0, 0.0, Kind::Apple),
            at(7.0, 0.0, Kind::Apple),
            at(3.0, 3.0, Kind::Apple),
        ];
        assert_eq!(oracle_subgoal(0.0, 0.0, &objects, 10.0), [-2.0, 0.0]);
        assert_eq!(
            sensed_oracle_subgoal(0.0, 0.0, 0.0, &objects, 10.0),
            [3.0, 3.0]
        );
        // What it heads for is what the teacher's sensors read.
        let (apples, _) = sensors(0.0, 0.0, 0.0, &objects[2..]);
        assert!(apples.iter().any(|&a| a > 0.0));
        let (behind, _) = sensors(0.0, 0.0, 0.0, &objects[..2]);
        assert!(behind.iter().all(|&a| a == 0.0));
        // No apple in sight: straight ahead along the heading, `step_limit` far.
        let [x, y] =
            sensed_oracle_subgoal(1.0, 1.0, std::f64::consts::FRAC_PI_2, &objects[..1], 0.5);
        assert!(
            (x - 1.0).abs() < 1e-12 && (y - 1.5).abs() < 1e-12,
            "{x} {y}"
        );
        // A bomb out of sight does not block a path; one in sight does.
        let behind_bomb = [
            at(2.0, 0.0, Kind::Apple),
            at(1.0, 0.0, Kind::Bomb),
            at(0.0, 4.0, Kind::Apple),
        ];
        // Heading +y: the bomb on the path to (2, 0) is at −90°, in sight; (0, 4) is clear.
        assert_eq!(
            sensed_oracle_subgoal(0.0, 0.0, std::f64::consts::FRAC_PI_2, &behind_bomb, 10.0),
            [0.0, 4.0]
        );
        // Heading −x, turned 180°: only (2, 0) and its bomb are behind; nothing in sight.
        let [x, y] = sensed_oracle_subgoal(0.0, 0.0, std::f64::consts::PI, &behind_bomb[..2], 1.0);
        assert!((x + 1.0).abs() < 1e-12 && y.abs() < 1e-12, "{x} {y}");
    }

    #[test]
    fn segment_distance_measures_to_the_nearest_point() {
        assert_eq!(segment_distance([0.0, 0.0], [4.0, 0.0], [2.0, 3.0]), 3.0);
        assert_eq!(segment_distance([0.0, 0.0], [4.0, 0.0], [7.0, 4.0]), 5.0);
        assert_eq!(segment_distance([1.0, 1.0], [1.0, 1.0], [4.0, 5.0]), 5.0);
    }
}
