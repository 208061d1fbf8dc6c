//! Oracle diagnostics on MazeBase: how good is the pretrained student, apart from the
//! teacher?
//!
//! An HGR run can fail in fine-tuning for two different reasons: the student cannot reach
//! the subgoals it is given, or the teacher does not learn to give good ones. These figures
//! separate the two by replacing the teacher with a planner that knows the map:
//!
//! - [`solve`] is a breadth-first search over (agent cell, key held, door closed): the
//!   shortest action sequence that completes the task.
//! - **Reach rate**: from every state along that shortest solution, the state `horizon`
//!   optimal steps further on is the target; the student, greedy, conditioned on φ(target),
//!   gets `t_student` steps to match it exactly (the pretraining game's success test). This
//!   is the game's skill measured on targets that matter for the task, instead of the
//!   monitor's.
//! - **Oracle success rate**: task episodes in which, every `t_teacher` steps, the planner
//!   replans from the current state and hands the student φ of the state `t_teacher` optimal
//!   steps ahead. The student's task success with these codes is what a perfect teacher of
//!   "subgoal states" could get out of this student.
//!
//! Both run the trainer's own student (the same core inference the blob runs) on the given
//! seeds; nothing here trains.
use std::collections::VecDeque;

use hgr_core::heads;
use hgr_core::maze::{self, Action, ActiveIndices, State};
use hgr_core::policy::{EncoderForm, Obs, StudentActs};
use rayon::prelude::*;

use crate::nets::maze::{Goal, StudentModel};

/// The moves a plan may use (`stop` never helps).
const MOVES: [Action; 5] = [
    Action::Up,
    Action::Down,
    Action::Left,
    Action::Right,
    Action::Pick,
];

/// The search node of a state: agent cell, key held, door closed. Everything else about a
/// state is fixed by its layout (the key is on the map exactly when it is not held).
fn node(s: &State) -> usize {
    let (x, y) = s.agent();
    ((x * s.height() + y) * 2 + usize::from(s.holding_key())) * 2
        + usize::from(s.closed_door().is_some())
}

/// One move for planning: the step limit and completion do not stop the search.
fn advance(s: &State, a: Action) -> (State, bool) {
    let mut n = *s;
    n.restart();
    // A restarted state is never done, so `step` cannot fail.
    let completed = n.step(a).map(|t| t.completed).unwrap_or(false);
    n.restart();
    (n, completed)
}

/// The shortest action sequence that completes the task from `state`, ignoring its step
/// limit; `None` when no sequence does. Ties go to the first action in `up, down, left,
/// right, pick` order, so the plan is deterministic.
pub fn solve(state: &State) -> Option<Vec<Action>> {
    let nodes = maze::MAX_CELLS * 4;
    // For every visited node: the node it was reached from and the action.
    let mut parent: Vec<Option<(usize, Action)>> = vec![None; nodes];
    let mut seen = vec![false; nodes];
    let mut queue = VecDeque::new();
    let start = node(state);
    seen[start] = true;
    queue.push_back(*state);
    while let Some(cur) = queue.pop_front() {
        let here = node(&cur);
        for a in MOVES {
            let (next, completed) = advance(&cur, a);
            if completed {
                let mut plan = vec![a];
                let mut at = here;
                while let Some((from, a)) = parent[at] {
                    plan.push(a);
                    at = from;
                }
                plan.reverse();
                return Some(plan);
            }
            let id = node(&next);
            if !seen[id] {
                seen[id] = true;
                parent[id] = Some((here, a));
                queue.push_back(next);
            }
        }
    }
    None
}

/// What [`diagnose`] measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OracleReport {
    /// Fraction of planner targets `horizon` steps ahead the student matched.
    pub reach_rate: f64,
    /// Fraction of task episodes completed with the planner's codes.
    pub oracle_success_rate: f64,
}

impl OracleReport {
    /// No measurement yet (NaN, as in the metrics before the first evaluation).
    pub const NONE: OracleReport = OracleReport {
        reach_rate: f64::NAN,
        oracle_success_rate: f64::NAN,
    };
}

/// The settings of [`diagnose`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OracleSettings {
    /// The student's target encoder: the planner's code is φ(target), and in the
    /// difference form the student gets φ(target) − φ(s) every step, as it is deployed.
    pub form: EncoderForm,
    /// How far ahead (optimal steps) the reach targets are (T_M).
    pub horizon: usize,
    /// The student's steps per reach target (T_S).
    pub t_student: usize,
    /// Steps per planner code in task episodes (T_Tea).
    pub t_teacher: usize,
}

/// Runs both diagnostics for the layouts of `seeds` (the task and the step limit are
/// `maze`'s). Errors only if the student's inference does (a non-finite weight).
pub fn diagnose(
    student: &StudentModel,
    maze: maze::Config,
    settings: OracleSettings,
    seeds: impl IntoIterator<Item = u64>,
) -> Result<OracleReport, hgr_core::Error> {
    // Blocks of seeds in parallel; the counts are integers, so their sum does not depend on
    // the split, and the first error in seed order is the one returned.
    let seeds: Vec<u64> = seeds.into_iter().collect();
    let parts: Vec<Result<[u64; 4], hgr_core::Error>> = seeds
        .par_chunks(EVAL_BLOCK)
        .map(|block| {
            crate::engine::simd::widest(
                #[inline(always)]
                || diagnose_block(student, maze, settings, block),
            )
        })
        .collect();
    let (mut targets, mut reached, mut episodes, mut completed) = (0u64, 0u64, 0u64, 0u64);
    for part in parts {
        let [t, r, e, c] = part?;
        targets += t;
        reached += r;
        episodes += e;
        completed += c;
    }
    let frac = |k: u64, n: u64| if n == 0 { 0.0 } else { k as f64 / n as f64 };
    Ok(OracleReport {
        reach_rate: frac(reached, targets),
        oracle_success_rate: frac(completed, episodes),
    })
}

/// Seeds per parallel block of [`diagnose`] (and of the trainer's evaluation).
pub(crate) const EVAL_BLOCK: usize = 8;

/// [`diagnose`]'s counts over one block of seeds: targets, targets reached, episodes,
/// episodes completed.
#[inline(always)]
fn diagnose_block(
    student: &StudentModel,
    maze: maze::Config,
    settings: OracleSettings,
    seeds: &[u64],
) -> Result<[u64; 4], hgr_core::Error> {
    let mut d = Driver {
        student,
        form: settings.form,
        obs: ActiveIndices::new(),
        target: ActiveIndices::new(),
        acts: StudentActs::ZERO,
    };
    let (mut targets, mut reached, mut episodes, mut completed) = (0u64, 0u64, 0u64, 0u64);
    for &seed in seeds {
        let start = State::generate(maze, seed);
        let Some(plan) = solve(&start) else { continue };
        // The states along the solution, then one target per state.
        let mut path = vec![start];
        for &a in &plan {
            let (next, _) = advance(path.last().unwrap_or(&start), a);
            path.push(next);
        }
        let h = settings.horizon.max(1);
        for i in 0..path.len().saturating_sub(h) {
            targets += 1;
            reached += u64::from(d.reach(&path[i], &path[i + h], settings.t_student)?);
        }
        episodes += 1;
        completed += u64::from(d.episode(start, settings.t_teacher.max(1))?);
    }
    Ok([targets, reached, episodes, completed])
}

/// The deployed student's action from its `logits` in `s`: the most likely among the
/// actions that can change the state (`hgr_runtime::maze::Decoding::Effective`, which the
/// runtime's evaluation runs; every greedy MazeBase evaluation of the trainer uses it).
#[inline(always)]
pub fn deployed_action(logits: &[f32], s: &State) -> Result<Action, hgr_core::Error> {
    let a = heads::greedy_among(logits, &s.effective_actions())?;
    Ok(Action::ALL[a.min(maze::N_ACTIONS - 1)])
}

/// The student with its scratch buffers.
struct Driver<'a> {
    student: &'a StudentModel,
    form: EncoderForm,
    obs: ActiveIndices,
    target: ActiveIndices,
    acts: StudentActs<{ crate::nets::maze::HIDDEN }, { maze::N_ACTIONS }>,
}

impl Driver<'_> {
    #[inline(always)]
    fn code(&mut self, target: &State) -> Result<[f32; crate::nets::maze::CODE], hgr_core::Error> {
        target.observe_active(&mut self.target);
        self.student.phi.embed(Obs::Sparse(self.target.as_slice()))
    }

    /// φ of the state `steps` optimal steps ahead of `s` on the task's shortest solution
    /// (the planner's subgoal); `None` when the task cannot be completed from `s`.
    #[inline(always)]
    fn planner_code(
        &mut self,
        s: &State,
        steps: usize,
    ) -> Result<Option<[f32; crate::nets::maze::CODE]>, hgr_core::Error> {
        let Some(plan) = solve(s) else {
            return Ok(None);
        };
        let mut target = *s;
        for &a in plan.iter().take(steps) {
            target = advance(&target, a).0;
        }
        self.code(&target).map(Some)
    }

    #[inline(always)]
    fn act(
        &mut self,
        s: &State,
        code: &[f32; crate::nets::maze::CODE],
    ) -> Result<Action, hgr_core::Error> {
        let allowed = s.effective_actions();
        self.act_by(s, code, |logits| heads::greedy_among(logits, &allowed))
    }

    /// The student's most likely action of all, even one that changes nothing.
    #[inline(always)]
    fn act_unmasked(
        &mut self,
        s: &State,
        code: &[f32; crate::nets::maze::CODE],
    ) -> Result<Action, hgr_core::Error> {
        self.act_by(s, code, heads::greedy)
    }

    /// The student's action drawn with `rng` from its policy at softmax temperature
    /// `1 / inv_temp`.
    #[inline(always)]
    fn act_sampled(
        &mut self,
        s: &State,
        code: &[f32; crate::nets::maze::CODE],
        inv_temp: f32,
        rng: &mut hgr_core::rng::Pcg32,
    ) -> Result<Action, hgr_core::Error> {
        self.act_by(s, code, |logits| {
            let mut scaled = [0.0f32; maze::N_ACTIONS];
            for (o, &l) in scaled.iter_mut().zip(logits) {
                *o = l * inv_temp;
            }
            heads::sample(&scaled[..logits.len().min(maze::N_ACTIONS)], rng)
        })
    }

    /// The student's action in `s` on `code`, chosen from its logits by `choose`.
    #[inline(always)]
    fn act_by(
        &mut self,
        s: &State,
        code: &[f32; crate::nets::maze::CODE],
        choose: impl FnOnce(&[f32]) -> Result<usize, hgr_core::Error>,
    ) -> Result<Action, hgr_core::Error> {
        s.observe_active(&mut self.obs);
        let g = self
            .student
            .code(&Goal::teacher_code(self.form, *code), self.obs.as_slice())?;
        self.student
            .student
            .forward(Obs::Sparse(self.obs.as_slice()), &g, &mut self.acts)?;
        let a = choose(&self.acts.logits)?;
        Ok(Action::ALL[a.min(maze::N_ACTIONS - 1)])
    }

    /// Whether the greedy student matches `target` from `from` within `steps` steps
    /// (`stop` is a failure, as in the game).
    #[inline(always)]
    fn reach(
        &mut self,
        from: &State,
        target: &State,
        steps: usize,
    ) -> Result<bool, hgr_core::Error> {
        if from.matches(target) {
            return Ok(true);
        }
        let code = self.code(target)?;
        let mut s = *from;
        for _ in 0..steps {
            let a = self.act(&s, &code)?;
            if a == Action::Stop {
                return Ok(false);
            }
            s = advance(&s, a).0;
            if s.matches(target) {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// One task episode with the planner's codes; whether it completed the task.
    #[inline(always)]
    fn episode(&mut self, mut s: State, t_teacher: usize) -> Result<bool, hgr_core::Error> {
        while !s.is_done() {
            let Some(code) = self.planner_code(&s, t_teacher)? else {
                return Ok(false);
            };
            for _ in 0..t_teacher {
                if s.is_done() {
                    break;
                }
                let a = self.act(&s, &code)?;
                if s.step(a)?.completed {
                    return Ok(true);
                }
            }
        }
        Ok(false)
    }
}

/// Who proposes the student's codes in [`phases`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Proposer {
    /// The trained teacher's Gaussian mean through the code mapping, every `t_teacher`
    /// steps — the deployed agent when the student is greedy.
    Teacher,
    /// A draw from the trained teacher's Gaussian through the code mapping (the codes the
    /// student is trained on in fine-tuning), every `t_teacher` steps.
    TeacherSampled,
    /// The planner's φ of the state `t_teacher` optimal steps ahead (the oracle).
    Planner,
    /// A code drawn uniformly from the code box `[−5, 5]^K` (what the "without
    /// fine-tuning" ablation deploys).
    Uniform,
}

impl Proposer {
    /// Every proposer, in report order.
    pub const ALL: [Proposer; 4] = [
        Proposer::Teacher,
        Proposer::TeacherSampled,
        Proposer::Planner,
        Proposer::Uniform,
    ];

    /// A name for tables.
    pub fn name(self) -> &'static str {
        match self {
            Proposer::Teacher => "trained teacher (mean)",
            Proposer::TeacherSampled => "trained teacher (sampled)",
            Proposer::Planner => "planner subgoals",
            Proposer::Uniform => "uniform random codes",
        }
    }
}

/// How far task episodes got, in [`phases`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseRates {
    /// Episodes played.
    pub episodes: u64,
    /// Share of episodes that completed the task.
    pub success: f64,
    /// Share of the episodes that start with a key on the map (Tasks 2 and 3) in which the
    /// key was picked up; `None` when no episode had a key.
    pub key_picked: Option<f64>,
    /// Share of the episodes that start with a closed door in which it was opened.
    pub door_opened: Option<f64>,
    /// Share of the episodes the student ended with `stop`.
    pub stopped: f64,
    /// Share of the episodes that failed and, at some teacher decision, were in a state
    /// they had been in at an earlier decision. For the deployed agent (teacher mean,
    /// greedy student) everything is a function of the state, so such an episode runs in
    /// a circle until the step limit.
    pub looped: f64,
}

/// How the student picks its actions in [`phases`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StudentPolicy {
    /// The most likely action among those that can change the state (as deployed:
    /// [`deployed_action`]).
    Greedy,
    /// The most likely action of all, even one that changes nothing (the paper's greedy
    /// student; `hgr-run eval --decoding greedy`).
    Unmasked,
    /// A draw from `softmax(logits / temperature)` (as in training; fine-tuning ends at
    /// `hgr.student_finetune.temperature_end`).
    Sampled {
        /// The softmax temperature τ.
        temperature: f32,
    },
}

/// Plays one task episode per seed with `proposer`'s codes every `t_teacher` steps and the
/// student acting by `policy` (sampling with a stream of `sample_seed`),
/// and reports how far the episodes got (key picked, door opened, task completed) and how
/// the others ended (the student's `stop`, a loop). It tells at which stage of Task 3 the
/// hierarchy fails. The teacher's mean with the student greedy is the
/// deployed agent (the same success as `eval/success_rate` on the same seeds); the planner,
/// greedy, is `eval/oracle_success_rate`.
#[allow(clippy::too_many_arguments)]
pub fn phases(
    student: &StudentModel,
    teacher: &crate::nets::maze::MazeTeacher,
    form: EncoderForm,
    maze: maze::Config,
    t_teacher: usize,
    proposer: Proposer,
    policy: StudentPolicy,
    seeds: impl IntoIterator<Item = u64>,
    sample_seed: u64,
) -> Result<PhaseRates, hgr_core::Error> {
    use hgr_core::policy::{TeacherActs, code_from_action};
    use hgr_core::rng::Pcg32;
    let mut rng = Pcg32::for_stream(sample_seed, 0);
    let mut d = Driver {
        student,
        form,
        obs: ActiveIndices::new(),
        target: ActiveIndices::new(),
        acts: StudentActs::ZERO,
    };
    let mut t_acts = TeacherActs::ZERO;
    let t_teacher = t_teacher.max(1);
    let (mut episodes, mut completed) = (0u64, 0u64);
    let (mut keys, mut picked, mut doors, mut opened) = (0u64, 0u64, 0u64, 0u64);
    let (mut stopped, mut looped) = (0u64, 0u64);
    // The states at the teacher's decisions of one episode.
    let mut decisions: Vec<State> = Vec::new();
    for seed in seeds {
        let start = State::generate(maze, seed);
        let mut s = start;
        let mut done = false;
        let (mut stop, mut repeat) = (false, false);
        decisions.clear();
        while !s.is_done() && !done {
            repeat |= decisions.iter().any(|d| d.matches(&s));
            decisions.push(s);
            let code = match proposer {
                Proposer::Teacher | Proposer::TeacherSampled => {
                    s.observe_active(&mut d.obs);
                    teacher.forward(Obs::Sparse(d.obs.as_slice()), &mut t_acts)?;
                    if proposer == Proposer::Teacher {
                        code_from_action(&t_acts.mean)
                    } else {
                        code_from_action(&teacher.sample_action(&t_acts, &mut rng))
                    }
                }
                Proposer::Planner => {
                    let Some(code) = d.planner_code(&s, t_teacher)? else {
                        break;
                    };
                    code
                }
                Proposer::Uniform => core::array::from_fn(|_| rng.next_f32() * 10.0 - 5.0),
            };
            for _ in 0..t_teacher {
                if s.is_done() {
                    break;
                }
                let a = match policy {
                    StudentPolicy::Greedy => d.act(&s, &code)?,
                    StudentPolicy::Unmasked => d.act_unmasked(&s, &code)?,
                    StudentPolicy::Sampled { temperature } => {
                        d.act_sampled(&s, &code, 1.0 / temperature, &mut rng)?
                    }
                };
                stop |= a == Action::Stop;
                if s.step(a)?.completed {
                    done = true;
                    break;
                }
            }
        }
        episodes += 1;
        completed += u64::from(done);
        stopped += u64::from(stop);
        looped += u64::from(repeat && !done);
        if start.key().is_some() {
            keys += 1;
            picked += u64::from(s.key().is_none());
        }
        if start.closed_door().is_some() {
            doors += 1;
            opened += u64::from(s.closed_door().is_none());
        }
    }
    let frac = |k: u64, n: u64| if n == 0 { 0.0 } else { k as f64 / n as f64 };
    let part = |k: u64, n: u64| (n > 0).then(|| frac(k, n));
    Ok(PhaseRates {
        episodes,
        success: frac(completed, episodes),
        key_picked: part(picked, keys),
        door_opened: part(opened, doors),
        stopped: frac(stopped, episodes),
        looped: frac(looped, episodes),
    })
}
