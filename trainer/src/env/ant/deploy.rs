//! An exported AntGather agent played as it is deployed: the weight blob loaded into
//! `hgr-runtime`'s [`AntGatherAgent`], greedy actions from its [`Controller`] (the teacher
//! every T_Tea steps), MuJoCo stepping the arena. What `trainer eval --env ant` and `trainer
//! replay --env ant` run; the trainer's `eval/episode_reward` is the mean of [`Outcome::reward`].
use std::fmt::Write as _;
use std::sync::Arc;

use hgr_core::policy::Obs;
use hgr_runtime::{AntGatherAgent, Controller};
use rayon::prelude::*;

use super::gather::{AntGather, Kind, OBS_GATHER, Object};
use super::{AntModel, N_HEADS, action_of};

/// The inner faces of the arena's walls are at x, y = ±this (`assets/ant_gather.xml`).
pub const WALL: f64 = 7.0;

/// What one episode did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Outcome {
    /// The episode's reward: apples − bombs, −10 if the ant died.
    pub reward: f64,
    /// Apples caught.
    pub apples: u32,
    /// Bombs caught.
    pub bombs: u32,
    /// The ant died (flipped or fell).
    pub died: bool,
    /// Steps played (1000 unless it died).
    pub steps: u32,
}

/// An episode drawn from above: what [`play`] records when asked.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// The torso's x-y position before the first step and after each.
    pub path: Vec<[f64; 2]>,
    /// The objects at the start, and the step each was caught at (`None`: never).
    pub objects: Vec<(Object, Option<u32>)>,
    /// Each teacher decision: its step, and the position of the segment's T_Tea steps that
    /// came nearest the teacher's subgoal (smallest student goal `‖z − φ(s)‖`).
    pub subgoals: Vec<(u32, [f64; 2])>,
}

/// Means over episodes (`trainer eval --env ant`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Summary {
    /// Episodes played.
    pub episodes: u64,
    /// Mean episode reward (the trainer's `eval/episode_reward`).
    pub reward: f64,
    /// Mean apples caught an episode.
    pub apples: f64,
    /// Mean bombs caught an episode.
    pub bombs: f64,
    /// Share of episodes in which the ant died.
    pub death_rate: f64,
}

/// Plays one greedy episode of `agent` on AntGather episode `seed`, recording a [`Trace`] if
/// one is given.
pub fn play(
    agent: &AntGatherAgent,
    model: &AntModel,
    seed: u64,
    mut trace: Option<&mut Trace>,
) -> Result<Outcome, String> {
    let mut env = AntGather::new(Arc::clone(model), seed).map_err(|e| format!("{e:#}"))?;
    let mut controller = Controller::new(agent).map_err(|e| e.to_string())?;
    let mut obs = [0.0f32; OBS_GATHER];
    let mut bins = [0u8; N_HEADS];
    let mut out = Outcome::default();
    let torso = |env: &AntGather| {
        let [x, y, _] = env.ant().torso_pos();
        [x, y]
    };
    if let Some(t) = trace.as_deref_mut() {
        *t = Trace::default();
        t.path.push(torso(&env));
        t.objects = env.objects().iter().map(|&o| (o, None)).collect();
    }
    // The current segment's nearest approach to the subgoal: (‖g‖², position).
    let mut nearest: Option<(f32, [f64; 2])> = None;
    while !env.done() {
        env.observe(&mut obs);
        let decision = controller
            .act(Obs::Dense(&obs), &mut bins)
            .map_err(|e| e.to_string())?;
        let before = env.objects().len();
        let at = torso(&env);
        let step = env.step(&action_of(&bins)).map_err(|e| e.to_string())?;
        out.reward += f64::from(step.reward);
        out.steps += 1;
        out.died |= step.died;
        if env.objects().len() != before {
            count_caught(&env, &mut out, trace.as_deref_mut());
        }
        if let Some(t) = trace.as_deref_mut() {
            t.path.push(torso(&env));
            if decision.teacher_acted {
                if let (Some((_, near)), Some(last)) = (nearest.take(), t.subgoals.last_mut()) {
                    last.1 = near;
                }
                t.subgoals.push((decision.step, at));
            }
            // The goal the student acted on, from the state before the step.
            let g2: f32 = controller.goal().iter().map(|g| g * g).sum();
            if nearest.is_none_or(|(best, _)| g2 < best) {
                nearest = Some((g2, at));
            }
        }
    }
    if let (Some(t), Some((_, at))) = (trace, nearest)
        && let Some(last) = t.subgoals.last_mut()
    {
        last.1 = at;
    }
    Ok(out)
}

/// Counts the objects the last step caught (the ones no longer on the floor) into `out`, and
/// marks them in the trace.
pub(crate) fn count_caught(env: &AntGather, out: &mut Outcome, trace: Option<&mut Trace>) {
    let floor = env.objects();
    let (apples, bombs) = floor.iter().fold((0u32, 0u32), |(a, b), o| match o.kind {
        Kind::Apple => (a + 1, b),
        Kind::Bomb => (a, b + 1),
    });
    let placed = super::gather::N_APPLES as u32;
    out.apples = placed - apples;
    out.bombs = super::gather::N_BOMBS as u32 - bombs;
    if let Some(t) = trace {
        for (o, caught) in &mut t.objects {
            if caught.is_none() && !floor.contains(o) {
                *caught = Some(env.steps());
            }
        }
    }
}

/// Plays `episodes` greedy episodes of the blob, seeds `seed_offset..`, in parallel (the
/// result does not depend on the thread count), and averages them.
pub fn evaluate(
    agent: &AntGatherAgent,
    model: &AntModel,
    episodes: u64,
    seed_offset: u64,
) -> Result<Summary, String> {
    let outcomes: Vec<Result<Outcome, String>> = (0..episodes)
        .into_par_iter()
        .map(|i| {
            let seed = seed_offset.wrapping_add(i) & !hgr_core::maze::TRAINING_SEED_BIT;
            play(agent, model, seed, None)
        })
        .collect();
    Summary::of(outcomes)
}

impl Summary {
    /// The means of `outcomes`, summed in their order; the first error is returned.
    pub fn of(outcomes: Vec<Result<Outcome, String>>) -> Result<Summary, String> {
        let mut s = Summary {
            episodes: outcomes.len() as u64,
            ..Summary::default()
        };
        for o in outcomes {
            let o = o?;
            s.reward += o.reward;
            s.apples += f64::from(o.apples);
            s.bombs += f64::from(o.bombs);
            s.death_rate += f64::from(u8::from(o.died));
        }
        let n = s.episodes.max(1) as f64;
        s.reward /= n;
        s.apples /= n;
        s.bombs /= n;
        s.death_rate /= n;
        Ok(s)
    }
}

/// The episode from above as a self-contained SVG: the walls, the torso's path (start
/// marked), apples (green) and bombs (red), a caught one crossed out, and the teacher's
/// subgoals (numbered in decision order).
pub fn svg(trace: &Trace, title: &str) -> String {
    const PX: f64 = 40.0;
    const PAD: f64 = 30.0;
    let size = 2.0 * WALL * PX + 2.0 * PAD;
    // World x right, y up.
    let sx = |x: f64| PAD + (x + WALL) * PX;
    let sy = |y: f64| PAD + (WALL - y) * PX;
    let mut s = String::new();
    let _ = write!(
        s,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{size:.0}" height="{h:.0}" viewBox="0 0 {size:.0} {h:.0}" font-family="sans-serif" font-size="12">
<rect width="100%" height="100%" fill="white"/>
<text x="{PAD}" y="18">{title}</text>
<rect x="{PAD}" y="{PAD}" width="{w:.0}" height="{w:.0}" fill="#f4f4f4" stroke="#555" stroke-width="6"/>
"##,
        h = size + 40.0,
        w = 2.0 * WALL * PX,
    );
    for (o, caught) in &trace.objects {
        let colour = match o.kind {
            Kind::Apple => "#2a9d3a",
            Kind::Bomb => "#d33",
        };
        let (x, y) = (sx(o.x), sy(o.y));
        let _ = writeln!(
            s,
            r#"<circle cx="{x:.1}" cy="{y:.1}" r="9" fill="{colour}" fill-opacity="{}"/>"#,
            if caught.is_some() { 0.35 } else { 1.0 }
        );
        if let Some(step) = caught {
            let _ = writeln!(
                s,
                r#"<path d="M{:.1},{:.1}L{:.1},{:.1}M{:.1},{:.1}L{:.1},{:.1}" stroke="black" stroke-width="2"/><text x="{:.1}" y="{:.1}" font-size="10">{step}</text>"#,
                x - 7.0,
                y - 7.0,
                x + 7.0,
                y + 7.0,
                x - 7.0,
                y + 7.0,
                x + 7.0,
                y - 7.0,
                x + 11.0,
                y - 8.0
            );
        }
    }
    if let Some(&[x0, y0]) = trace.path.first() {
        let points: Vec<String> = trace
            .path
            .iter()
            .map(|&[x, y]| format!("{:.1},{:.1}", sx(x), sy(y)))
            .collect();
        let _ = writeln!(
            s,
            r##"<polyline points="{}" fill="none" stroke="#1f5fbf" stroke-width="1.5"/>
<circle cx="{:.1}" cy="{:.1}" r="5" fill="#1f5fbf"/>"##,
            points.join(" "),
            sx(x0),
            sy(y0)
        );
    }
    for (i, (_, [x, y])) in trace.subgoals.iter().enumerate() {
        let (x, y) = (sx(*x), sy(*y));
        let _ = writeln!(
            s,
            r##"<rect x="{:.1}" y="{:.1}" width="8" height="8" fill="none" stroke="#f08c00" stroke-width="2"/><text x="{:.1}" y="{:.1}" font-size="10" fill="#b06000">{}</text>"##,
            x - 4.0,
            y - 4.0,
            x + 6.0,
            y + 12.0,
            i + 1
        );
    }
    let _ = writeln!(
        s,
        r##"<text x="{PAD}" y="{:.0}">path: torso (dot: start) · green apple, red bomb, crossed: caught (at step)</text>
<text x="{PAD}" y="{:.0}">orange squares: the torso's nearest approach to each teacher subgoal (numbered)</text>
</svg>"##,
        size + 12.0,
        size + 28.0
    );
    s
}
