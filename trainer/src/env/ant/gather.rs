//! AntGather (rllab's, rebuilt): the ant collects apples (+1) and avoids bombs (−1) in the
//! walled arena for 1000 steps, dying (−10, episode over) when it flips or falls.
//!
//! Objects are points on the even grid x, y ∈ {−6, …, 4} at least 2 from the origin, drawn
//! from the episode's seed; one is caught when the torso comes within 1 of it (strictly, as
//! rllab's `<` test) and is then removed. The observation is the ant's 125 values plus 10
//! apple and 10 bomb sensor bins over the front half-circle (see [`AntGather::sensors`]).
use std::f64::consts::PI;
use std::sync::Arc;

use anyhow::Result;
use hgr_core::rng::Pcg32;
use mujoco_rs::prelude::MjModel;

use super::{Action, Ant, BadBin, DEATH_REWARD, OBS_ANT};

/// Apples per episode.
pub const N_APPLES: usize = 8;
/// Bombs per episode.
pub const N_BOMBS: usize = 8;
/// Sensor bins per object kind.
pub const N_SENSOR_BINS: usize = 10;
/// The sensors see objects nearer than this.
pub const SENSOR_RANGE: f64 = 6.0;
/// An object nearer to the torso (in x-y) than this is caught.
pub const CATCH_RANGE: f64 = 1.0;
/// Steps per episode (20 teacher actions × 50).
pub const EPISODE_STEPS: u32 = 1000;
/// Length of the full observation (the teacher's): the ant's 125 values, then the apple
/// bins, then the bomb bins.
pub const OBS_GATHER: usize = OBS_ANT + 2 * N_SENSOR_BINS;
/// Start of the apple bins in the observation.
pub const OBS_APPLES: usize = OBS_ANT;
/// Start of the bomb bins in the observation.
pub const OBS_BOMBS: usize = OBS_ANT + N_SENSOR_BINS;

/// The PRNG stream for object placement (the ant's reset noise uses stream 0).
const OBJECT_STREAM: u64 = 1;

/// What an object is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// +1 when caught.
    Apple,
    /// −1 when caught.
    Bomb,
}

/// An object on the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Object {
    /// Position on the floor.
    pub x: f64,
    /// Position on the floor.
    pub y: f64,
    /// Apple or bomb.
    pub kind: Kind,
}

/// The result of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GatherStep {
    /// +1 per apple and −1 per bomb caught on this step, plus −10 if the ant died.
    pub reward: f32,
    /// The episode is over (death or the step limit).
    pub done: bool,
    /// The ant died on this step.
    pub died: bool,
}

/// Why [`AntGather::step`] did not step; nothing has changed then.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepError {
    /// An action bin out of range.
    BadBin(BadBin),
    /// The episode is over (death or the step limit): [`AntGather::reset`] first.
    EpisodeOver {
        /// Steps the episode lasted.
        steps: u32,
    },
}

impl From<BadBin> for StepError {
    fn from(e: BadBin) -> Self {
        StepError::BadBin(e)
    }
}

impl std::fmt::Display for StepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StepError::BadBin(e) => write!(f, "{e}"),
            StepError::EpisodeOver { steps } => write!(
                f,
                "the episode ended after {steps} steps: reset the environment before stepping"
            ),
        }
    }
}

impl std::error::Error for StepError {}

/// The AntGather environment.
#[derive(Debug)]
pub struct AntGather {
    ant: Ant,
    objects: Vec<Object>,
    steps: u32,
    done: bool,
}

/// Places [`N_APPLES`] apples, then [`N_BOMBS`] bombs, on distinct even grid points of
/// {−6, …, 4}² with x² + y² ≥ 4, drawn from `seed`.
#[must_use]
pub fn place_objects(seed: u64) -> Vec<Object> {
    let mut rng = Pcg32::for_stream(seed, OBJECT_STREAM);
    let mut objects: Vec<Object> = Vec::with_capacity(N_APPLES + N_BOMBS);
    while objects.len() < N_APPLES + N_BOMBS {
        let x = 2.0 * (f64::from(rng.below(6)) - 3.0);
        let y = 2.0 * (f64::from(rng.below(6)) - 3.0);
        if x * x + y * y < 4.0 || objects.iter().any(|o| o.x == x && o.y == y) {
            continue;
        }
        let kind = if objects.len() < N_APPLES {
            Kind::Apple
        } else {
            Kind::Bomb
        };
        objects.push(Object { x, y, kind });
    }
    objects
}

/// The 10 + 10 sensor readings of `objects` seen from `(x, y)` with heading `heading`: an
/// object at angle θ ∈ [−π/2, π/2) from the heading and distance d < 6 falls into bin
/// ⌊(θ + π/2)/(π/10)⌋ with intensity 1 − d/6; the nearest object of a kind decides its bin.
#[must_use]
pub fn sensors(
    x: f64,
    y: f64,
    heading: f64,
    objects: &[Object],
) -> ([f32; N_SENSOR_BINS], [f32; N_SENSOR_BINS]) {
    let mut apples = [0.0f32; N_SENSOR_BINS];
    let mut bombs = [0.0f32; N_SENSOR_BINS];
    let mut nearest = [[f64::INFINITY; N_SENSOR_BINS]; 2];
    let bin_width = PI / N_SENSOR_BINS as f64;
    for o in objects {
        let Some((d, theta)) = sighting(x, y, heading, o) else {
            continue;
        };
        let bin = (((theta + PI / 2.0) / bin_width).floor() as usize).min(N_SENSOR_BINS - 1);
        let (k, readings) = match o.kind {
            Kind::Apple => (0, &mut apples),
            Kind::Bomb => (1, &mut bombs),
        };
        if d < nearest[k][bin] {
            nearest[k][bin] = d;
            readings[bin] = (1.0 - d / SENSOR_RANGE) as f32;
        }
    }
    (apples, bombs)
}

/// Where the sensors see `o` from `(x, y)` with heading `heading`: its distance and its
/// angle from the heading in [−π/2, π/2), when it is less than [`SENSOR_RANGE`] away in the
/// half-plane ahead; none otherwise.
#[must_use]
pub fn sighting(x: f64, y: f64, heading: f64, o: &Object) -> Option<(f64, f64)> {
    let (dx, dy) = (o.x - x, o.y - y);
    let d = (dx * dx + dy * dy).sqrt();
    if d >= SENSOR_RANGE {
        return None;
    }
    // The angle from the heading, wrapped into [−π, π).
    let theta = (dy.atan2(dx) - heading + PI).rem_euclid(2.0 * PI) - PI;
    (-PI / 2.0..PI / 2.0).contains(&theta).then_some((d, theta))
}

impl AntGather {
    /// A new environment on `model`, reset for `seed`.
    pub fn new(model: Arc<MjModel>, seed: u64) -> Result<Self> {
        let ant = Ant::new(model, seed)?;
        Ok(Self {
            ant,
            objects: place_objects(seed),
            steps: 0,
            done: false,
        })
    }

    /// Starts episode `seed`: the ant's reset noise and the objects both come from it.
    pub fn reset(&mut self, seed: u64) {
        self.ant.reset(seed);
        self.objects = place_objects(seed);
        self.steps = 0;
        self.done = false;
    }

    /// Applies `action` for one step, catches objects and checks for death. A bin out of
    /// range, or a step after the episode ended, is an error, and then nothing has changed
    /// (`done` stays set until [`AntGather::reset`]).
    pub fn step(&mut self, action: &Action) -> Result<GatherStep, StepError> {
        if self.done {
            return Err(StepError::EpisodeOver { steps: self.steps });
        }
        let ant_step = self.ant.step(action)?;
        self.steps += 1;
        let [x, y, _] = self.ant.torso_pos();
        let mut reward = 0.0;
        self.objects.retain(|o| {
            let (dx, dy) = (o.x - x, o.y - y);
            let caught = dx * dx + dy * dy < CATCH_RANGE * CATCH_RANGE;
            if caught {
                reward += match o.kind {
                    Kind::Apple => 1.0,
                    Kind::Bomb => -1.0,
                };
            }
            !caught
        });
        if ant_step.died {
            reward += DEATH_REWARD;
        }
        self.done = ant_step.died || self.steps >= EPISODE_STEPS;
        Ok(GatherStep {
            reward,
            done: self.done,
            died: ant_step.died,
        })
    }

    /// Writes the 145-value observation into `out[..OBS_GATHER]`.
    pub fn observe(&self, out: &mut [f32]) {
        self.ant.observe(out);
        let [x, y, _] = self.ant.torso_pos();
        let (apples, bombs) = sensors(x, y, self.ant.heading(), &self.objects);
        out[OBS_APPLES..OBS_BOMBS].copy_from_slice(&apples);
        out[OBS_BOMBS..OBS_GATHER].copy_from_slice(&bombs);
    }

    /// The objects still on the floor.
    #[must_use]
    pub fn objects(&self) -> &[Object] {
        &self.objects
    }

    /// Replaces the objects (for hand-made scenes in tests and demos).
    pub fn set_objects(&mut self, objects: Vec<Object>) {
        self.objects = objects;
    }

    /// Steps taken in this episode.
    #[must_use]
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// The episode is over.
    #[must_use]
    pub fn done(&self) -> bool {
        self.done
    }

    /// The ant inside.
    #[must_use]
    pub fn ant(&self) -> &Ant {
        &self.ant
    }

    /// The ant inside, mutably (to place it by hand with [`Ant::restore`]).
    pub fn ant_mut(&mut self) -> &mut Ant {
        &mut self.ant
    }
}
