//! The web page's agent: `hgr-runtime` built for wasm32-unknown-unknown, no_std and without
//! an allocator, behind plain C-ABI exports that `site/app.js` calls (no bindings
//! generator, no JS build step). `cargo xtask web` builds it into `target/web/`.
//!
//! The page's episodes are [`MazeEpisode`]s, the runtime's own step-at-a-time episode, and
//! their traces are written by the runtime's trace writer, so an episode the agent plays
//! alone is its golden trace, bit for bit (the browser test checks it).
//!
//! Calling convention: an export that can fail returns 0 on success and 1 on an error,
//! whose message (the runtime's `Display`) is then in the text buffer ([`text_ptr`],
//! [`text_len`]); other outputs are in the text buffer too (a trace's lines, a map) or
//! are read from small arrays in the module's memory ([`logits_ptr`], [`code_ptr`]).
//! Blobs and maps are written by the page into buffers this module owns
//! ([`blob_buffer`], [`input_buffer`]). Nothing here panics on bad input.
#![no_std]
// No `unsafe` block or function: the exports' `#[unsafe(no_mangle)]` is the only unsafe
// attribute (which is why `unsafe_code` cannot be forbidden here), and the statics are
// `spin` mutexes.

use core::fmt::{self, Write};

use hgr_core::maze::{Action, Config, State, Task};
use hgr_core::policy::EncoderForm;
use hgr_runtime::maze::{
    Decoding, MazeEpisode, MazeEvent, nearest_state, write_trace_end, write_trace_event,
};
use hgr_runtime::{Env, Error};
use spin::Mutex;

/// The page's agent: any MazeBase size up to 12 × 12 (12·12·7 inputs), hidden 64, K 8,
/// 6 actions.
type WebAgent = hgr_runtime::Agent<1008, 64, 8, 6>;
/// The largest blob [`WebAgent`] loads, bytes.
const BLOB_CAPACITY: usize = WebAgent::MAX_BLOB_LEN;
/// Bytes of the map text the page hands in ([`set_map`]).
const INPUT_CAPACITY: usize = 4096;
/// Bytes of text one call hands out.
const TEXT_CAPACITY: usize = 8192;
/// States [`nearest`] may visit, on its stack: more than a 12 × 12 map has (144 cells ×
/// key on the map, held with the door closed, held with it open).
const SCRATCH: usize = 512;

static AGENT: Mutex<WebAgent> = Mutex::new(WebAgent::ZERO);
static BLOB: Mutex<[u8; BLOB_CAPACITY]> = Mutex::new([0; BLOB_CAPACITY]);
static INPUT: Mutex<[u8; INPUT_CAPACITY]> = Mutex::new([0; INPUT_CAPACITY]);
// Every large static is zero bytes, so the module's file holds no image of it.
static TEXT: Mutex<Text> = Mutex::new(Text {
    buf: [0; TEXT_CAPACITY],
    len: 0,
});
static PAGE: Mutex<Page> = Mutex::new(Page::EMPTY);

/// Text handed to the page: a bounded buffer that refuses to overflow.
struct Text {
    buf: [u8; TEXT_CAPACITY],
    len: usize,
}

impl Write for Text {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let end = self.len + s.len();
        let slot = self.buf.get_mut(self.len..end).ok_or(fmt::Error)?;
        slot.copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}

impl Text {
    fn clear(&mut self) {
        self.len = 0;
    }

    /// Replaces the text by `message`'s.
    fn set(&mut self, message: impl fmt::Display) {
        self.clear();
        let _ = write!(self, "{message}");
    }
}

/// Everything the page plays besides the agent.
struct Page {
    episode: Option<MazeEpisode<8, 6>>,
    /// The seed the episode was generated from (0 for an edited map), for its trace.
    seed: u64,
    /// T_Tea of the loaded agent, for the trace header (0 with no agent).
    t_teacher: u32,
    /// Whether the teacher proposed a code on the last step.
    teacher_acted: bool,
    /// The state before the teacher's last decision: where its code was proposed.
    decided_at: Option<State>,
    /// The student's logits and the teacher's code of the last agent step.
    logits: [f32; 6],
    code: [f32; 8],
}

impl Page {
    const EMPTY: Page = Page {
        episode: None,
        seed: 0,
        t_teacher: 0,
        teacher_acted: false,
        decided_at: None,
        logits: [0.0; 6],
        code: [0.0; 8],
    };
}

/// Records `e` in the text and returns 1: the exports' error return.
fn fail(text: &mut Text, e: impl fmt::Display) -> u32 {
    text.set(e);
    1
}

/// Capacity of [`blob_buffer`], bytes.
#[unsafe(no_mangle)]
pub extern "C" fn blob_capacity() -> u32 {
    BLOB_CAPACITY as u32
}

/// Where the page writes a blob of at most [`blob_capacity`] bytes before [`load`].
#[unsafe(no_mangle)]
pub extern "C" fn blob_buffer() -> *mut u8 {
    BLOB.lock().as_mut_ptr()
}

/// Capacity of [`input_buffer`], bytes.
#[unsafe(no_mangle)]
pub extern "C" fn input_capacity() -> u32 {
    INPUT_CAPACITY as u32
}

/// Where the page writes a map before [`set_map`].
#[unsafe(no_mangle)]
pub extern "C" fn input_buffer() -> *mut u8 {
    INPUT.lock().as_mut_ptr()
}

/// The text buffer: an error message, a trace's lines, a map or the agent's description.
#[unsafe(no_mangle)]
pub extern "C" fn text_ptr() -> *const u8 {
    TEXT.lock().buf.as_ptr()
}

/// Bytes of text in [`text_ptr`].
#[unsafe(no_mangle)]
pub extern "C" fn text_len() -> u32 {
    TEXT.lock().len as u32
}

/// The student's logits of the last agent step (6 f32).
#[unsafe(no_mangle)]
pub extern "C" fn logits_ptr() -> *const f32 {
    PAGE.lock().logits.as_ptr()
}

/// The teacher's code at its last decision (8 f32).
#[unsafe(no_mangle)]
pub extern "C" fn code_ptr() -> *const f32 {
    PAGE.lock().code.as_ptr()
}

/// Loads the first `len` bytes of [`blob_buffer`] as the page's agent. On success the text
/// describes it (`width=9 height=9 task=3 t_teacher=5 k=8 hidden=64 encoder=difference
/// codes=absolute`, the teacher's codes absolute or relative to φ at its decision,
/// task 0 when the blob names none) and the episode is over (a new one must start); on
/// an error the agent is unchanged and the text is the runtime's message.
#[unsafe(no_mangle)]
pub extern "C" fn load(len: u32) -> u32 {
    let blob = BLOB.lock();
    let mut page = PAGE.lock();
    let mut text = TEXT.lock();
    let Some(bytes) = blob.get(..len as usize) else {
        return fail(
            &mut text,
            format_args!("the blob is {len} bytes; this page holds at most {BLOB_CAPACITY}"),
        );
    };
    // Checked before loading, so a blob of another environment leaves the agent as it was.
    match hgr_runtime::inspect(bytes).map(|spec| spec.env()) {
        Err(e) => return fail(&mut text, e),
        Ok(Env::AntGather { .. }) => {
            return fail(
                &mut text,
                "this is an AntGather agent; the page plays MazeBase agents",
            );
        }
        Ok(Env::MazeBase { .. }) => {}
    }
    let mut agent = AGENT.lock();
    let spec = match agent.load(bytes) {
        Ok(spec) => *spec,
        Err(e) => return fail(&mut text, e),
    };
    let Env::MazeBase {
        width,
        height,
        task,
    } = spec.env()
    else {
        return fail(&mut text, "not a MazeBase agent");
    };
    page.episode = None;
    page.t_teacher = spec.t_teacher();
    text.clear();
    let _ = write!(
        *text,
        "width={width} height={height} task={} t_teacher={} k={} hidden={} encoder={} codes={}",
        task.unwrap_or(0),
        spec.t_teacher(),
        spec.k(),
        spec.hidden(),
        match spec.encoder() {
            EncoderForm::TargetOnly => "target",
            EncoderForm::Difference => "difference",
        },
        if spec.relative_codes() {
            "relative"
        } else {
            "absolute"
        }
    );
    0
}

fn decoding(code: u32) -> Decoding {
    if code == 1 {
        Decoding::Greedy
    } else {
        Decoding::Effective
    }
}

/// A new episode: the layout `State::generate` draws for `seed` (`seed_hi · 2³² +
/// seed_lo`) on a `width × height` map of `task`, with the default step limit; the agent
/// acts by `decoding_code` (0 the deployed agent's decoding, 1 plain greedy). The text is
/// the trace's header line.
#[unsafe(no_mangle)]
pub extern "C" fn new_episode(
    task: u32,
    width: u32,
    height: u32,
    seed_hi: u32,
    seed_lo: u32,
    decoding_code: u32,
) -> u32 {
    let seed = (u64::from(seed_hi) << 32) | u64::from(seed_lo);
    let mut page = PAGE.lock();
    let mut text = TEXT.lock();
    let config = match Config::new(width as usize, height as usize, task.min(255) as u8) {
        Ok(c) => c,
        Err(e) => return fail(&mut text, Error::Core(e)),
    };
    start(
        &mut page,
        &mut text,
        State::generate(config, seed),
        seed,
        decoding(decoding_code),
    )
}

/// A new episode from the map in the first `len` bytes of [`input_buffer`] (the core's
/// ASCII format, parsed and validated by `State::parse`) for `task`, with the default step
/// limit of its size. On an error the episode is unchanged and the text says what is wrong
/// with the map, and where.
#[unsafe(no_mangle)]
pub extern "C" fn set_map(len: u32, task: u32, decoding_code: u32) -> u32 {
    let input = INPUT.lock();
    let mut page = PAGE.lock();
    let mut text = TEXT.lock();
    let Some(map) = input
        .get(..len as usize)
        .and_then(|b| core::str::from_utf8(b).ok())
    else {
        return fail(
            &mut text,
            "the map is not UTF-8 text within the input buffer",
        );
    };
    let task = match Task::try_from(task.min(255) as u8) {
        Ok(t) => t,
        Err(e) => return fail(&mut text, Error::Core(e)),
    };
    let rows = map.trim_end_matches(['\n', '\r']).split('\n');
    let height = rows.clone().count();
    let width = rows
        .clone()
        .next()
        .map_or(0, |r| r.trim_end_matches('\r').len() / 2);
    let step_limit = Config::with_task(width, height, task).map_or(0, Config::step_limit);
    match State::parse(map, task, step_limit) {
        Ok(state) => start(&mut page, &mut text, state, 0, decoding(decoding_code)),
        Err(e) => fail(&mut text, Error::Core(e)),
    }
}

fn start(page: &mut Page, text: &mut Text, state: State, seed: u64, decoding: Decoding) -> u32 {
    let episode = MazeEpisode::new(state, decoding);
    page.seed = seed;
    page.teacher_acted = false;
    page.decided_at = None;
    page.logits = [0.0; 6];
    page.code = [0.0; 8];
    text.clear();
    let header = write_trace_event(
        text,
        seed,
        page.t_teacher,
        decoding,
        false,
        &MazeEvent::Start(episode.state()),
    );
    page.episode = Some(episode);
    match header {
        Ok(()) => 0,
        Err(e) => fail(text, e),
    }
}

/// The agent's step. The text is the step's trace lines (a `teacher` line when it
/// proposed a code, the `step` line, and the `return` line when the episode ended).
#[unsafe(no_mangle)]
pub extern "C" fn step_agent() -> u32 {
    let agent = AGENT.lock();
    let mut page = PAGE.lock();
    let mut text = TEXT.lock();
    step(&mut page, &mut text, |episode, sink| {
        episode.step(&*agent, sink)
    })
}

/// A person's step: `action` is the head index (0 up, 1 down, 2 left, 3 right, 4 pick,
/// 5 stop). The text is its trace lines, as for [`step_agent`].
#[unsafe(no_mangle)]
pub extern "C" fn step_person(action: u32) -> u32 {
    let mut page = PAGE.lock();
    let mut text = TEXT.lock();
    let action = match Action::try_from(action as usize) {
        Ok(a) => a,
        Err(e) => return fail(&mut text, Error::Core(e)),
    };
    step(&mut page, &mut text, |episode, sink| {
        episode.step_with(action, sink)
    })
}

type Sink<'s> = dyn FnMut(MazeEvent<'_>) -> Result<(), Error> + 's;

fn step(
    page: &mut Page,
    text: &mut Text,
    take: impl FnOnce(
        &mut MazeEpisode<8, 6>,
        &mut Sink<'_>,
    ) -> Result<hgr_runtime::maze::MazeStep, Error>,
) -> u32 {
    let Page {
        episode,
        seed,
        t_teacher,
        teacher_acted,
        decided_at,
        logits,
        code,
    } = page;
    let Some(episode) = episode.as_mut() else {
        text.set("no episode: start one first");
        return 1;
    };
    text.clear();
    let before = *episode.state();
    let mut acted = false;
    let decoding = episode.decoding();
    let result = take(episode, &mut |event| {
        acted |= matches!(event, MazeEvent::Teacher { .. });
        write_trace_event(text, *seed, *t_teacher, decoding, false, &event)
    });
    if let Err(e) = result {
        text.set(e);
        return 1;
    }
    *teacher_acted = acted;
    match episode.control() {
        Some(control) => {
            copy(logits, control.logits());
            if acted {
                copy(code, control.code());
                *decided_at = Some(before);
            }
        }
        None => *logits = [0.0; 6],
    }
    if episode.state().is_done() && write_trace_end(text, episode.total()).is_err() {
        text.set("the trace did not fit the text buffer");
        return 1;
    }
    0
}

fn copy(to: &mut [f32], from: &[f32]) {
    for (t, f) in to.iter_mut().zip(from) {
        *t = *f;
    }
}

/// Whether the teacher proposed a code on the last step (1) or not (0).
#[unsafe(no_mangle)]
pub extern "C" fn teacher_acted() -> u32 {
    u32::from(PAGE.lock().teacher_acted)
}

/// The episode's status as bits: 1 done, 2 the task completed (a positive return), 4 the
/// agent holds the key; then the step count in bits 8–23. 0 with no episode.
#[unsafe(no_mangle)]
pub extern "C" fn status() -> u32 {
    let page = PAGE.lock();
    let Some(episode) = page.episode.as_ref() else {
        return 0;
    };
    let s = episode.state();
    u32::from(s.is_done())
        | (u32::from(episode.total() > 0.0) << 1)
        | (u32::from(s.holding_key()) << 2)
        | (u32::from(s.steps()) << 8)
}

/// The episode's step limit (0 with no episode).
#[unsafe(no_mangle)]
pub extern "C" fn step_limit() -> u32 {
    PAGE.lock()
        .episode
        .as_ref()
        .map_or(0, |e| u32::from(e.state().step_limit()))
}

/// The closed door's cell as `x | y << 8`, or −1 when there is none (Task 1, or opened).
#[unsafe(no_mangle)]
pub extern "C" fn closed_door() -> i32 {
    PAGE.lock()
        .episode
        .as_ref()
        .and_then(|e| e.state().closed_door())
        .map_or(-1, |(x, y)| (x | (y << 8)) as i32)
}

/// The map now, in the core's ASCII format, into the text.
#[unsafe(no_mangle)]
pub extern "C" fn render() -> u32 {
    let page = PAGE.lock();
    let mut text = TEXT.lock();
    let Some(episode) = page.episode.as_ref() else {
        text.set("no episode: start one first");
        return 1;
    };
    text.clear();
    match episode.state().render(&mut *text) {
        Ok(()) => 0,
        Err(_) => fail(&mut text, "the map did not fit the text buffer"),
    }
}

/// The state the teacher's last code points at, read back with
/// `hgr_runtime::maze::nearest_state` over the states reachable in T_Tea steps from where
/// it decided: `x | y << 8 | held << 16 | steps << 24`, or −1 (the text says why).
#[unsafe(no_mangle)]
pub extern "C" fn nearest() -> i32 {
    let agent = AGENT.lock();
    let page = PAGE.lock();
    let mut text = TEXT.lock();
    let Some(from) = page.decided_at else {
        text.set("the teacher has not decided yet");
        return -1;
    };
    let mut scratch = [from; SCRATCH];
    match nearest_state(&*agent, &from, &page.code, page.t_teacher, &mut scratch) {
        Ok(near) => {
            let (x, y) = near.state.agent();
            (x | (y << 8) | (usize::from(near.state.holding_key()) << 16)) as i32
                | ((near.steps.min(127) as i32) << 24)
        }
        Err(e) => {
            text.set(e);
            -1
        }
    }
}

#[cfg(target_arch = "wasm32")]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    core::arch::wasm32::unreachable()
}
