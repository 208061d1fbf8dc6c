//! The teacher's x-y subgoals on AntGather (`hgr.teacher_goals = "xy"` in the trainer; not
//! the paper's eq. 11, which has the teacher give the code itself).
//!
//! The teacher's first two code values are read as a move of the torso in its own frame,
//! forward and left, at most [`XY_REACH`] m on each axis. The subgoal is the ant's
//! observation with the torso's x-y (in `qpos` and in the torso position) moved there;
//! φ encodes it as it encodes any target. The trainer and the runtime both call
//! [`xy_subgoal`], so the deployed agent computes the same bits as training.
use crate::Error;

/// Most move of an x-y subgoal along each axis of the torso's frame (m): about the
/// monitor's reach after T_M = 50 moves.
pub const XY_REACH: f32 = 0.5;
/// Values of the teacher's code an x-y subgoal reads (forward, left): the rest do nothing.
pub const XY_CODES: usize = 2;
/// Values of the ant's observation (qpos, qvel, clipped contact forces, torso rotation
/// matrix, torso position): what [`xy_subgoal`] reads and writes.
pub const ANT_OBS: usize = 125;
/// Index of the free joint's x in the ant's observation (`qpos[0]`; y follows).
pub const ANT_QPOS_X: usize = 0;
/// Index of the torso's rotation matrix (row-major, 9 values) in the ant's observation.
pub const ANT_TORSO_ROT: usize = 113;
/// Index of the torso's x in the ant's observation (y and z follow).
pub const ANT_TORSO_POS: usize = 122;

/// Writes into `target` the ant observation `obs` with the torso's x-y moved by the
/// teacher's `code` (values in [−5, 5], as [`crate::policy::code_from_action`] gives):
/// `code[0] / 5 · XY_REACH` m forward along the torso's heading and `code[1] / 5 ·
/// XY_REACH` m to its left, the heading being the torso's x-axis projected on the floor
/// (straight ahead in world x when the torso points up or down). An error names a wrong
/// length or a non-finite value.
pub fn xy_subgoal(obs: &[f32], code: &[f32], target: &mut [f32]) -> Result<(), Error> {
    for (len, expected) in [(obs.len(), ANT_OBS), (target.len(), ANT_OBS)] {
        if len != expected {
            return Err(Error::InputLength {
                expected,
                found: len,
            });
        }
    }
    let &[forward, left, ..] = code else {
        return Err(Error::InputLength {
            expected: 2,
            found: code.len(),
        });
    };
    if !(forward.is_finite() && left.is_finite()) {
        return Err(Error::NonFinite { what: "code" });
    }
    let (cx, cy) = (obs[ANT_TORSO_ROT], obs[ANT_TORSO_ROT + 3]);
    let (x, y) = (obs[ANT_TORSO_POS], obs[ANT_TORSO_POS + 1]);
    if !(cx.is_finite() && cy.is_finite() && x.is_finite() && y.is_finite()) {
        return Err(Error::NonFinite {
            what: "observation",
        });
    }
    let norm = libm::sqrtf(cx * cx + cy * cy);
    let (c, s) = if norm > 0.0 {
        (cx / norm, cy / norm)
    } else {
        (1.0, 0.0)
    };
    let (f, l) = (forward / 5.0 * XY_REACH, left / 5.0 * XY_REACH);
    let (gx, gy) = (x + (c * f - s * l), y + (s * f + c * l));
    target.copy_from_slice(obs);
    for at in [ANT_QPOS_X, ANT_TORSO_POS] {
        target[at] = gx;
        target[at + 1] = gy;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An ant at (1, 2) whose torso's x-axis points along world `(cos h, sin h)`.
    fn facing(h: f32) -> [f32; ANT_OBS] {
        let mut obs = [0.25; ANT_OBS];
        let (s, c) = libm::sincosf(h);
        obs[ANT_TORSO_ROT..ANT_TORSO_ROT + 9]
            .copy_from_slice(&[c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0]);
        for at in [ANT_QPOS_X, ANT_TORSO_POS] {
            obs[at] = 1.0;
            obs[at + 1] = 2.0;
        }
        obs
    }

    fn moved(obs: &[f32; ANT_OBS], code: &[f32]) -> [f32; ANT_OBS] {
        let mut t = [0.0; ANT_OBS];
        xy_subgoal(obs, code, &mut t).unwrap();
        t
    }

    #[test]
    fn forward_and_left_follow_the_heading() {
        // Facing world +y: forward is +y, left is −x.
        let obs = facing(core::f32::consts::FRAC_PI_2);
        let t = moved(&obs, &[5.0, 0.0]);
        assert!((t[ANT_TORSO_POS] - 1.0).abs() < 1e-6 && (t[ANT_TORSO_POS + 1] - 2.5).abs() < 1e-6);
        let t = moved(&obs, &[0.0, 5.0]);
        assert!((t[ANT_TORSO_POS] - 0.5).abs() < 1e-6 && (t[ANT_TORSO_POS + 1] - 2.0).abs() < 1e-6);
        // Facing world +x, half the reach back and to the right.
        let t = moved(&facing(0.0), &[-2.5, -2.5]);
        assert_eq!((t[ANT_TORSO_POS], t[ANT_TORSO_POS + 1]), (0.75, 1.75));
        // qpos's x-y move with the torso's; nothing else moves.
        assert_eq!((t[ANT_QPOS_X], t[ANT_QPOS_X + 1]), (0.75, 1.75));
        let mut rest = t;
        for at in [ANT_QPOS_X, ANT_TORSO_POS] {
            rest[at] = 1.0;
            rest[at + 1] = 2.0;
        }
        assert_eq!(rest, facing(0.0));
    }

    #[test]
    fn a_torso_pointing_up_moves_along_world_x() {
        let mut obs = facing(0.0);
        obs[ANT_TORSO_ROT] = 0.0;
        obs[ANT_TORSO_ROT + 3] = 0.0;
        let t = moved(&obs, &[5.0, 0.0]);
        assert_eq!((t[ANT_TORSO_POS], t[ANT_TORSO_POS + 1]), (1.5, 2.0));
    }

    #[test]
    fn bad_input_is_an_error_naming_it() {
        let obs = facing(0.0);
        let mut t = [0.0; ANT_OBS];
        assert_eq!(
            xy_subgoal(&obs[..124], &[0.0, 0.0], &mut t),
            Err(Error::InputLength {
                expected: 125,
                found: 124
            })
        );
        assert_eq!(
            xy_subgoal(&obs, &[0.0], &mut t),
            Err(Error::InputLength {
                expected: 2,
                found: 1
            })
        );
        assert_eq!(
            xy_subgoal(&obs, &[f32::NAN, 0.0], &mut t),
            Err(Error::NonFinite { what: "code" })
        );
        let mut bad = obs;
        bad[ANT_TORSO_POS] = f32::INFINITY;
        assert_eq!(
            xy_subgoal(&bad, &[0.0, 0.0], &mut t),
            Err(Error::NonFinite {
                what: "observation"
            })
        );
    }
}
