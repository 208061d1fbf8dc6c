//! The monitor–student game of HGR's pretraining (Algorithm 1), one loop for every
//! environment ([`play_game`] over a [`GameEnv`]), as bookkeeping separate from the
//! policies: a [`GamePlayers`] value chooses the actions (the networks while training, a
//! script in tests), [`play_game`] plays the rounds and records every decision with its
//! reward. [`GameRunner`] is MazeBase's runner with a plain [`Players`] interface.
//!
//! The environment decides three things: whether an action is STOP (MazeBase's `stop`;
//! the ant has none, so every monitor turn is T_M moves), the success test (exact match on
//! MazeBase; the torso within ε in x-y on the ant) and death (never on MazeBase). A monitor
//! move that kills the agent gets the environment's death reward, ends the round with no
//! student turn, drops the round's imitation samples, and the next round starts fresh; a
//! student that dies gets the death reward on that step and fails.
//!
//! One game has K rounds. In a round the monitor acts from the round's start state for up to
//! T_M moves, or until it chooses STOP (MazeBase's `stop` action); its final state is the
//! target s*. The state goes back to the round's start and the student acts for up to T_S
//! steps on g = E(s*, s); it succeeds as soon as its state matches s* exactly (ε = 0).
//! R_S = 1 on success, else 0, and R_M = 1 − R_S.
//!
//! Decisions the paper leaves open, as built here:
//! - **Auxiliary penalty** (eq. 4): the count of consecutive failures persists across rounds
//!   and games; a success resets it, and when it reaches n the monitor gets R_M − r and the
//!   count restarts. (Algorithm 1 resets the count inside its round loop, which would never
//!   let it reach n > 1; the text's "continuously proposes n tasks" is what is built.)
//! - **State relay** (eq. 5): after a success the next round starts from the student's final
//!   state; after a failure, or after K consecutive successes, from a fresh random state. A
//!   new game always starts fresh. With the relay off every round starts fresh (HSP).
//! - External reward and the episode's end are ignored: a move that completes the task, and
//!   the step limit, do not stop the game ([`State::restart`] after every move).
//! - `stop` is a decision without a move: for the monitor it is STOP; for the student it ends
//!   its turn as a failure. The student's success is checked before its first decision (a
//!   target equal to the start is reached at once, with no student sample) and after each
//!   move. So `stop` never pays in the game: in the task, and in deployment, `stop` ends the
//!   episode, and a student that had learned to "confirm" targets with it would end task
//!   episodes early.
//! - The monitor's return crosses rounds with discount 0.7 (the paper's "discount ratio of
//!   0.7 between rounds"): its last decision of round k has reward R'_M(k) and discount 0.7
//!   to its first decision of round k + 1; the last round ends its episode. Each student turn
//!   is an episode of its own.
//! - **Progress reward** (not in the paper; the ant's default c = 5, off on MazeBase): with
//!   `progress_reward` c > 0, each student move that does not kill the agent also earns
//!   c × (distance to the target before − after), the environment's
//!   [`GameEnv::target_distance`]. Over a turn these sum to c × (start distance − final
//!   distance), a shaping term that tells the student which way its target lies where R_S
//!   alone only says whether it arrived.
//! - Imitation (α1): every monitor move (not STOP) of a round is also a student sample, on
//!   the monitor's state with the round's target, trained toward the monitor's action.
use hgr_core::maze::{self, State};
use hgr_core::rng::Pcg32;

use crate::env::GameEnv;
use crate::env::maze::{MazeGame, SparseObs};

/// The game's settings (MazeBase defaults from the paper).
#[derive(
    Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(default, deny_unknown_fields)]
pub struct GameConfig {
    /// Rounds per game, K (paper: 4).
    pub rounds: usize,
    /// Most monitor moves per round, T_M (paper: 5).
    pub t_monitor: usize,
    /// Most student steps per round, T_S (paper: 7).
    pub t_student: usize,
    /// State relay on (eq. 5).
    pub relay: bool,
    /// Auxiliary penalty on (eq. 4).
    pub auxiliary_penalty: bool,
    /// Consecutive failures that trigger the penalty, n (paper: 4).
    pub penalty_after: u32,
    /// The penalty r (> 1; paper: 2).
    pub penalty: f32,
    /// Discount of the monitor's return between rounds (paper: 0.7).
    pub round_discount: f32,
    /// Reward per unit of distance the student's move brings it nearer its target, on top
    /// of R_S (not in the paper). The ant: per metre of torso x-y, default 5. MazeBase: 0,
    /// the paper's sparse R_S; its exact-match test has no distance, so it must stay 0.
    pub progress_reward: f32,
}

impl Default for GameConfig {
    fn default() -> Self {
        GameConfig {
            rounds: 4,
            t_monitor: 5,
            t_student: 7,
            relay: true,
            auxiliary_penalty: true,
            penalty_after: 4,
            penalty: 2.0,
            round_discount: 0.7,
            progress_reward: 0.0,
        }
    }
}

impl GameConfig {
    /// Checks every value, naming the first bad one (MazeBase: turns of at most 64, and no
    /// progress reward, since its success test is an exact match).
    pub fn validate(&self) -> Result<(), String> {
        self.validate_up_to(64)?;
        if self.progress_reward != 0.0 {
            return Err(format!(
                "progress_reward must be 0 on MazeBase (its success test is an exact match, \
                 with no distance to make progress on), got {}",
                self.progress_reward
            ));
        }
        Ok(())
    }

    /// [`GameConfig::validate`] with turns (T_M, T_S) of at most `max_turn` steps (the ant's
    /// are longer than MazeBase's).
    pub fn validate_up_to(&self, max_turn: usize) -> Result<(), String> {
        if self.rounds == 0 {
            return Err("rounds (K) must be at least 1".into());
        }
        if self.t_monitor == 0 || self.t_monitor > max_turn {
            return Err(format!(
                "t_monitor must be in 1..={max_turn}, got {}",
                self.t_monitor
            ));
        }
        if self.t_student == 0 || self.t_student > max_turn {
            return Err(format!(
                "t_student must be in 1..={max_turn}, got {}",
                self.t_student
            ));
        }
        if self.penalty_after == 0 {
            return Err("penalty_after (n) must be at least 1".into());
        }
        if !(self.penalty.is_finite() && self.penalty > 1.0) {
            return Err(format!(
                "penalty (r) must be greater than 1 so the penalised reward is negative, got {}",
                self.penalty
            ));
        }
        if !(0.0..=1.0).contains(&self.round_discount) {
            return Err(format!(
                "round_discount must be in [0, 1], got {}",
                self.round_discount
            ));
        }
        if !(self.progress_reward.is_finite() && self.progress_reward >= 0.0) {
            return Err(format!(
                "progress_reward must be finite and at least 0, got {}",
                self.progress_reward
            ));
        }
        Ok(())
    }
}

/// What a player's policy returned for one decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision<A = u8> {
    /// The action (MazeBase: index in MazeBase order, `stop` = 5; the ant: its bins).
    pub action: A,
    /// `log π(action)` under the behaviour policy.
    pub logp: f32,
    /// Value estimate of the state.
    pub value: f32,
}

/// The two players' policies on any environment.
pub trait GamePlayers<E: GameEnv> {
    /// The monitor's decision on `obs` after using the fraction `time` of its moves.
    fn monitor(&mut self, obs: &E::Obs, time: f32) -> Result<Decision<E::Action>, String>;
    /// The student's decision on `obs` toward the target observation `target`.
    fn student(&mut self, obs: &E::Obs, target: &E::Obs) -> Result<Decision<E::Action>, String>;
}

/// The two players' policies on MazeBase, on the observations' active indices.
pub trait Players {
    /// The monitor's decision on `obs` after using the fraction `time` of its moves.
    fn monitor(&mut self, obs: &[u16], time: f32) -> Result<Decision, String>;
    /// The student's decision on `obs` toward the target observation `target`.
    fn student(&mut self, obs: &[u16], target: &[u16]) -> Result<Decision, String>;
}

/// One monitor decision with its reward and the discount to the next one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonitorStep<O = SparseObs, A = u8> {
    /// State.
    pub obs: O,
    /// Fraction of T_M used before deciding.
    pub time: f32,
    /// The decision.
    pub decision: Decision<A>,
    /// Reward after the decision (R'_M on the round's last decision, else 0).
    pub reward: f32,
    /// Discount to the next monitor decision: γ within a round (`None`), the round discount
    /// across rounds (`Some(0.7)`), `Some(0)` at the end of the game.
    pub discount: Option<f32>,
}

/// One student decision with its reward.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StudentStep<O = SparseObs, A = u8> {
    /// State.
    pub obs: O,
    /// The round's target.
    pub target: O,
    /// The decision.
    pub decision: Decision<A>,
    /// R_S on the deciding step (1 on success, else 0), plus the death reward on a step
    /// that killed the agent.
    pub reward: f32,
    /// The student's turn ended with this decision.
    pub done: bool,
}

/// An imitation sample: a monitor move on the student's inputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImitationStep<O = SparseObs, A = u8> {
    /// The monitor's state.
    pub obs: O,
    /// The round's target.
    pub target: O,
    /// The monitor's move.
    pub action: A,
}

/// What happened in one round (for tests and statistics).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoundSummary {
    /// The round started from the previous student's final state (relay).
    pub relayed: bool,
    /// Monitor moves made.
    pub monitor_moves: usize,
    /// The student reached the target.
    pub success: bool,
    /// Student decisions taken.
    pub student_steps: usize,
    /// The monitor's reward R'_M.
    pub monitor_reward: f32,
    /// The auxiliary penalty fired this round.
    pub penalised: bool,
    /// The agent died in this round (the monitor's move or the student's).
    pub died: bool,
}

/// Everything one or more games recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct GameRecord<O = SparseObs, A = u8> {
    /// Monitor decisions, in order.
    pub monitor: Vec<MonitorStep<O, A>>,
    /// Student decisions, in order.
    pub student: Vec<StudentStep<O, A>>,
    /// Imitation samples.
    pub imitation: Vec<ImitationStep<O, A>>,
    /// Rounds, in order.
    pub rounds: Vec<RoundSummary>,
}

impl<O, A> Default for GameRecord<O, A> {
    fn default() -> Self {
        GameRecord {
            monitor: Vec::new(),
            student: Vec::new(),
            imitation: Vec::new(),
            rounds: Vec::new(),
        }
    }
}

impl<O, A> GameRecord<O, A> {
    /// Empties the record, keeping its allocations.
    pub fn clear(&mut self) {
        self.monitor.clear();
        self.student.clear();
        self.imitation.clear();
        self.rounds.clear();
    }

    /// Environment steps: monitor and student decisions.
    pub fn decisions(&self) -> usize {
        self.monitor.len() + self.student.len()
    }
}

/// Plays games on one maze, carrying the failure count and the relay across them.
#[derive(Debug, Clone)]
pub struct GameRunner {
    cfg: GameConfig,
    env: MazeGame,
    /// The penalty's failure count and the relay's success run ([`RoundBook`]).
    book: RoundBook,
}

impl GameRunner {
    /// A runner for `maze`, drawing fresh states from `rng`.
    pub fn new(cfg: GameConfig, maze: maze::Config, rng: Pcg32) -> Self {
        GameRunner {
            cfg,
            env: MazeGame::new(maze, rng),
            book: RoundBook::default(),
        }
    }

    /// Makes every fresh state a copy of `state` instead of a random layout, so that a
    /// scripted game is the same whatever the relay does.
    pub fn with_fixed_start(mut self, state: State) -> Self {
        self.env.set_fixed_start(state);
        self
    }

    /// The current count of consecutive student failures.
    pub fn failures(&self) -> u32 {
        self.book.failures
    }

    /// What the runner carries from one game to the next: its layout stream and the failure
    /// count (for checkpoints; between games nothing else is live).
    pub fn state(&self) -> (Pcg32, u32) {
        (self.env.rng(), self.book.failures)
    }

    /// Restores what [`GameRunner::state`] returned.
    pub fn set_state(&mut self, rng: Pcg32, failures: u32) {
        self.env.set_rng(rng);
        self.book = RoundBook::new(failures);
    }

    /// A fresh random start state.
    pub fn fresh_state(&mut self) -> State {
        self.env.fresh_state()
    }

    /// Plays one game from a fresh state, appending to `out`.
    #[inline(always)]
    pub fn play(&mut self, players: &mut impl Players, out: &mut GameRecord) -> Result<(), String> {
        let start = self.fresh_state();
        self.play_from(start, players, out)
    }

    /// Plays one game whose first round starts at `start`.
    #[inline(always)]
    pub fn play_from(
        &mut self,
        start: State,
        players: &mut impl Players,
        out: &mut GameRecord,
    ) -> Result<(), String> {
        play_game(
            &self.cfg,
            &mut self.book,
            &mut self.env,
            start,
            &mut SliceObs(players),
            out,
        )
    }
}

/// A MazeBase [`Players`] as [`GamePlayers`] of [`MazeGame`].
struct SliceObs<'a, P>(&'a mut P);

impl<P: Players> GamePlayers<MazeGame> for SliceObs<'_, P> {
    #[inline(always)]
    fn monitor(&mut self, obs: &SparseObs, time: f32) -> Result<Decision, String> {
        self.0.monitor(obs.as_slice(), time)
    }

    #[inline(always)]
    fn student(&mut self, obs: &SparseObs, target: &SparseObs) -> Result<Decision, String> {
        self.0.student(obs.as_slice(), target.as_slice())
    }
}

/// Plays one game of `cfg.rounds` rounds on `env`, whose first round starts at `start`,
/// appending every decision to `out`; `book` carries the failure count across games.
#[inline(always)]
pub fn play_game<E: GameEnv, P: GamePlayers<E>>(
    cfg: &GameConfig,
    book: &mut RoundBook,
    env: &mut E,
    start: E::Snapshot,
    players: &mut P,
    out: &mut GameRecord<E::Obs, E::Action>,
) -> Result<(), String> {
    let mut game = GameProgress::begin(book, start);
    while !game.play_round(cfg, book, env, players, out)? {}
    Ok(())
}

/// A game between its rounds: [`play_game`] one round at a time, so a caller can interleave
/// the rounds of several environments' games (the same decisions and records as
/// [`play_game`]).
#[derive(Debug, Clone)]
pub struct GameProgress<S> {
    round: usize,
    relayed: bool,
    start: S,
}

impl<S: Clone> GameProgress<S> {
    /// A game whose first round starts at `start`.
    pub fn begin(book: &mut RoundBook, start: S) -> Self {
        book.start_game();
        GameProgress {
            round: 0,
            relayed: false,
            start,
        }
    }

    /// Plays the game's next round (monitor's and student's turns) and returns whether
    /// that was its last. `env` must be the environment the game began on.
    #[inline(always)]
    pub fn play_round<E: GameEnv<Snapshot = S>, P: GamePlayers<E>>(
        &mut self,
        cfg: &GameConfig,
        book: &mut RoundBook,
        env: &mut E,
        players: &mut P,
        out: &mut GameRecord<E::Obs, E::Action>,
    ) -> Result<bool, String> {
        self.round += 1;
        // The game's last round: nothing is discounted past it.
        let over = self.round >= cfg.rounds;
        let relayed = self.relayed;
        let start = &self.start;
        let round_discount = if over { 0.0 } else { cfg.round_discount };
        // Monitor's turn from the round's start.
        env.restore(start);
        let first_monitor = out.monitor.len();
        let first_imitation = out.imitation.len();
        let mut moves = 0;
        let mut monitor_died = false;
        for t in 0..cfg.t_monitor {
            let obs = env.observe()?;
            let time = t as f32 / cfg.t_monitor as f32;
            let d = players.monitor(&obs, time)?;
            out.monitor.push(MonitorStep {
                obs,
                time,
                decision: d,
                reward: 0.0,
                discount: None,
            });
            if E::is_stop(&d.action) {
                break;
            }
            out.imitation.push(ImitationStep {
                obs,
                target: obs,
                action: d.action,
            });
            moves += 1;
            if env.step(&d.action)? {
                monitor_died = true;
                break;
            }
        }
        if monitor_died {
            // The round ends at the death: the death reward to the monitor, no student
            // turn, no imitation toward a dead state, a fresh start next.
            out.imitation.truncate(first_imitation);
            if let Some(last) = out.monitor[first_monitor..].last_mut() {
                last.reward = E::DEATH_REWARD;
                last.discount = Some(round_discount);
            }
            out.rounds.push(RoundSummary {
                relayed,
                monitor_moves: moves,
                success: false,
                student_steps: 0,
                monitor_reward: E::DEATH_REWARD,
                penalised: false,
                died: true,
            });
            book.start_game();
            self.start = env.fresh()?;
            self.relayed = false;
            return Ok(over);
        }
        let target = env.snapshot();
        let target_obs = env.observe()?;
        // The imitation samples of this round learn toward the round's target.
        for im in &mut out.imitation[first_imitation..] {
            im.target = target_obs;
        }

        // Student's turn from the round's start.
        env.restore(start);
        // A target equal to the start is reached before the student acts.
        let mut success = env.reached(&target, &target_obs);
        let mut died = false;
        let mut steps = 0;
        // The progress reward's distance before each move (none when it is off).
        let mut dist = if cfg.progress_reward != 0.0 {
            env.target_distance(&target, &target_obs)
        } else {
            None
        };
        while !success && steps < cfg.t_student {
            let obs = env.observe()?;
            let d = players.student(&obs, &target_obs)?;
            let stop = E::is_stop(&d.action);
            if !stop {
                died = env.step(&d.action)?;
            }
            steps += 1;
            success = !died && env.reached(&target, &target_obs);
            let done = success || died || stop || steps == cfg.t_student;
            let mut reward = if success { 1.0 } else { 0.0 };
            if died {
                reward += E::DEATH_REWARD;
            } else if let Some(before) = dist {
                let after = env.target_distance(&target, &target_obs).unwrap_or(before);
                reward += cfg.progress_reward * (before - after);
                dist = Some(after);
            }
            out.student.push(StudentStep {
                obs,
                target: target_obs,
                decision: d,
                reward,
                done,
            });
            if done {
                break;
            }
        }

        // Rewards (eq. 4) and the next round's start (eq. 5).
        let (monitor_reward, penalised, relay) = book.close_round(cfg, success);
        if let Some(last) = out.monitor[first_monitor..].last_mut() {
            last.reward = monitor_reward;
            last.discount = Some(round_discount);
        }
        out.rounds.push(RoundSummary {
            relayed,
            monitor_moves: moves,
            success,
            student_steps: steps,
            monitor_reward,
            penalised,
            died,
        });
        self.start = if relay { env.snapshot() } else { env.fresh()? };
        self.relayed = relay;
        Ok(over)
    }
}

/// The game's bookkeeping between rounds, for MazeBase ([`GameRunner::play_from`]) and the
/// ant (`crate::algo::hgr::ant`): the auxiliary penalty's count of consecutive failures (eq. 4,
/// kept across games) and the relay's count of successes in a row (eq. 5, per game).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RoundBook {
    /// Consecutive student failures (the penalty's n counts these).
    pub failures: u32,
    successes_in_a_row: usize,
}

impl RoundBook {
    /// A book carrying `failures` from earlier games (a checkpoint's count).
    pub fn new(failures: u32) -> Self {
        RoundBook {
            failures,
            successes_in_a_row: 0,
        }
    }

    /// A new game starts from a fresh state.
    pub fn start_game(&mut self) {
        self.successes_in_a_row = 0;
    }

    /// Closes a round: the monitor's reward R'_M (eq. 4), whether the penalty fired, and
    /// whether the next round starts from the student's final state (eq. 5).
    pub fn close_round(&mut self, cfg: &GameConfig, success: bool) -> (f32, bool, bool) {
        let mut monitor_reward = if success { 0.0 } else { 1.0 };
        let mut penalised = false;
        if success {
            self.failures = 0;
            self.successes_in_a_row += 1;
        } else {
            self.failures += 1;
            self.successes_in_a_row = 0;
            if cfg.auxiliary_penalty && self.failures >= cfg.penalty_after {
                monitor_reward -= cfg.penalty;
                penalised = true;
                self.failures = 0;
            }
        }
        let relay = cfg.relay && success && self.successes_in_a_row < cfg.rounds;
        if self.successes_in_a_row >= cfg.rounds {
            self.successes_in_a_row = 0;
        }
        (monitor_reward, penalised, relay)
    }
}
