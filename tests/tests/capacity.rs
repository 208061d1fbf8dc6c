//! Loading an agent into larger capacity storage gives the same bits as exact-sized core
//! networks: zero padding never changes an accumulator (see `hgr_runtime::agent`).
use hgr_core::heads::HeadLayout;
use hgr_core::policy::{EncoderForm, Obs, Phi, Student, StudentActs, Teacher};
use hgr_core::rng::Pcg32;
use hgr_runtime::format::{LAYERS_V1, LayerId};
use hgr_runtime::{Controller, Env, Spec};
use hgr_tests::AnyAgent;

/// Exact-sized copies of the loaded agent's networks.
struct Exact<const SO: usize, const TO: usize, const H: usize, const K: usize, const A: usize> {
    phi: Phi<SO, H, K>,
    student: Student<SO, H, K, A>,
    teacher: Teacher<TO, H, K>,
}

impl<const SO: usize, const TO: usize, const H: usize, const K: usize, const A: usize>
    Exact<SO, TO, H, K, A>
{
    fn from(agent: &AnyAgent) -> Box<Self> {
        let mut e = Box::new(Exact {
            phi: Phi::ZERO,
            student: Student::ZERO,
            teacher: Teacher::ZERO,
        });
        for id in LAYERS_V1 {
            let dst: &mut [f32] = match id {
                LayerId::PhiL1 => e.phi.l1.as_mut_slice(),
                LayerId::PhiL2 => e.phi.l2.as_mut_slice(),
                LayerId::StudentW1 => e.student.w1.as_mut_slice(),
                LayerId::StudentW2 => e.student.w2.as_mut_slice(),
                LayerId::StudentWg => e.student.wg.as_mut_slice(),
                LayerId::StudentPi => e.student.pi.as_mut_slice(),
                LayerId::StudentV => e.student.v.as_mut_slice(),
                LayerId::TeacherL1 => e.teacher.l1.as_mut_slice(),
                LayerId::TeacherL2 => e.teacher.l2.as_mut_slice(),
                LayerId::TeacherMean => e.teacher.mean.as_mut_slice(),
                LayerId::TeacherV => e.teacher.v.as_mut_slice(),
                LayerId::TeacherLogStd => &mut e.teacher.log_std,
            };
            let shape = agent.spec().unwrap().layer_shapes();
            let (_, rows, cols) = shape.iter().find(|s| s.0 == id).copied().unwrap();
            assert_eq!(dst.len(), rows as usize * cols as usize, "{id}");
            for c in 0..cols as usize {
                for r in 0..rows as usize {
                    dst[c * rows as usize + r] = agent.weight(id, r, c).unwrap();
                }
            }
        }
        e
    }

    /// The hierarchical agent on exact-sized core networks, step by step; compared with
    /// the controller over `steps` random observations.
    fn compare(&self, agent: &AnyAgent, steps: u32, sparse: bool, seed: u64) {
        let spec = *agent.spec().unwrap();
        let layout = HeadLayout::new(spec.heads(), spec.bins()).unwrap();
        let mut c = Controller::new(agent).unwrap();
        let mut rng = Pcg32::new(seed, 1);
        let mut z = [0.0f32; K];
        for step in 0..steps {
            let dense: Vec<f32> = (0..TO).map(|_| 2.0 * rng.next_f32() - 1.0).collect();
            let active: Vec<u16> = (0..TO as u16).filter(|_| rng.below(20) == 0).collect();
            let (full, student_obs) = if sparse {
                let split = active.partition_point(|&i| usize::from(i) < SO);
                (Obs::Sparse(&active), Obs::Sparse(&active[..split]))
            } else {
                (Obs::Dense(&dense), Obs::Dense(&dense[..SO]))
            };
            if step.is_multiple_of(spec.t_teacher()) {
                z = self.teacher.greedy_code(full).unwrap();
            }
            let mut g = z;
            if spec.encoder() == EncoderForm::Difference {
                let now = self.phi.embed(student_obs).unwrap();
                for (gi, ni) in g.iter_mut().zip(now) {
                    *gi -= ni;
                }
            }
            let mut acts = StudentActs::<H, A>::ZERO;
            self.student.forward(student_obs, &g, &mut acts).unwrap();
            let mut expected = vec![0u8; spec.heads()];
            layout.greedy(&acts.logits, &mut expected).unwrap();

            let mut actions = [0u8; 64];
            c.act(full, &mut actions).unwrap();
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(c.code()), bits(&z), "step {step}: z");
            assert_eq!(bits(c.goal()), bits(&g), "step {step}: g");
            assert_eq!(
                &actions[..spec.heads()],
                &expected[..],
                "step {step}: actions"
            );
        }
    }
}

fn loaded(spec: &Spec, seed: u64) -> Box<AnyAgent> {
    let mut agent = AnyAgent::boxed();
    agent.init_random(spec, seed).unwrap();
    // Through the blob, as a deployment would.
    let blob = agent.to_vec().unwrap();
    let mut fresh = AnyAgent::boxed();
    fresh.load(&blob).unwrap();
    fresh
}

#[test]
fn maze7_in_large_storage_matches_exact_networks() {
    let agent = loaded(&Spec::maze_base(7, 7, Some(3)).unwrap(), 3);
    Exact::<343, 343, 64, 8, 6>::from(&agent).compare(&agent, 30, true, 1);
}

#[test]
fn ant_gather_in_large_storage_matches_exact_networks() {
    let agent = loaded(&Spec::ant_gather().unwrap(), 4);
    Exact::<125, 145, 64, 8, 40>::from(&agent).compare(&agent, 120, false, 2);
}

#[test]
fn odd_sizes_in_large_storage_match_exact_networks() {
    // Hidden 40 and 9 logits are not multiples of the kernels' 16-row blocks, K 5 < 8.
    let spec = Spec::new(
        Env::AntGather {
            student_obs: 37,
            teacher_obs: 50,
        },
        EncoderForm::Difference,
        40,
        5,
        3,
        3,
        3,
        &[-1.0, 0.0, 1.0],
    )
    .unwrap();
    let agent = loaded(&spec, 5);
    let exact = Exact::<37, 50, 40, 5, 9>::from(&agent);
    exact.compare(&agent, 20, false, 3);
    exact.compare(&agent, 20, true, 4);
}
