// The page around hgr_web.wasm: it draws the maze, steps the agent or a person through the
// module's exports, and keeps the episode's trace in the golden-trace format. No framework
// and no build step. `window.hgr` is what the browser test drives (the same functions the
// buttons call).
"use strict";

const ACTIONS = ["up", "down", "left", "right", "pick", "stop"];
const KEYS = { ArrowUp: 0, ArrowDown: 1, ArrowLeft: 2, ArrowRight: 3, p: 4, P: 4, s: 5, S: 5 };
const $ = (id) => document.getElementById(id);

let w = null; // the module's exports
const page = {
  agent: null, // what `load` said of the agent: {width, height, task, t_teacher, ...}
  grid: null, // rows of [marker, object] from the core's ASCII map, row 0 the top
  width: 0, height: 0,
  door: null, // the closed door's cell at the start, to draw it open later
  trace: [], // the episode's trace, chunk by chunk, as the module wrote it
  path: [], // cells the agent stood on
  decisions: [], // {step, cell, nearest}
  byPerson: false, // a person moved in this episode
  counted: false,
  playing: false, timer: null,
  stats: { agent: [0, 0], person: [0, 0] }, // [played, solved]
  episodeError: null,
};

function text() {
  const bytes = new Uint8Array(w.memory.buffer, w.text_ptr(), w.text_len());
  return new TextDecoder().decode(bytes);
}

function showError(message) {
  const box = $("error");
  box.textContent = message;
  box.style.display = message ? "block" : "none";
}

// ---- agent ---------------------------------------------------------------------------

/** Loads a blob; on an error shows the runtime's message and keeps the agent it had. */
function loadBlobBytes(bytes, name) {
  if (bytes.length > w.blob_capacity()) {
    showError(`Could not load ${name}: it is ${bytes.length} bytes, more than the ` +
      `${w.blob_capacity()} this page's agent holds.`);
    return false;
  }
  new Uint8Array(w.memory.buffer, w.blob_buffer(), bytes.length).set(bytes);
  if (w.load(bytes.length) !== 0) {
    showError(`Could not load ${name}: ${text()}`);
    return false;
  }
  const info = Object.fromEntries(text().split(" ").map((kv) => kv.split("=")));
  for (const k of ["width", "height", "task", "t_teacher", "k", "hidden"]) info[k] = Number(info[k]);
  page.agent = info;
  $("agent").textContent = `${name}: ${info.width}×${info.height} MazeBase` +
    (info.task ? `, trained on task ${info.task}` : "") +
    `; the teacher proposes a code every ${info.t_teacher} steps (K ${info.k}, ` +
    `hidden ${info.hidden}, ${info.encoder} encoder).`;
  $("size").value = String(info.width);
  if (info.task) $("task").value = String(info.task);
  showError("");
  reset();
  return true;
}

async function loadFile(file) {
  loadBlobBytes(new Uint8Array(await file.arrayBuffer()), file.name);
}

// ---- episode -------------------------------------------------------------------------

function parseMap(map) {
  const rows = map.replace(/\n+$/, "").split("\n");
  page.grid = rows.map((r) => {
    const cells = [];
    for (let i = 0; i < r.length; i += 2) cells.push([r[i], r[i + 1]]);
    return cells;
  });
  page.height = page.grid.length;
  page.width = page.grid[0].length;
}

function mapText() {
  return page.grid.map((r) => r.map((c) => c[0] + c[1]).join("")).join("\n") + "\n";
}

function refreshMap() {
  if (w.render() !== 0) throw new Error(text());
  parseMap(text());
}

function agentCell() {
  for (let row = 0; row < page.height; row++) {
    for (let x = 0; x < page.width; x++) {
      const m = page.grid[row][x][0];
      if (m === "@" || m === "&") return [x, page.height - 1 - row];
    }
  }
  return null;
}

function beginEpisode(header) {
  page.trace = [header];
  page.byPerson = false;
  page.counted = false;
  page.decisions = [];
  page.episodeError = null;
  refreshMap();
  const door = w.closed_door();
  page.door = door < 0 ? null : [door & 255, (door >> 8) & 255];
  page.path = [agentCell()];
  setBars(null, -1);
  $("teacher").textContent = "no decision yet";
  resizeBoard();
  update();
}

/** A new episode from the controls (a "random" seed is drawn here and shown). */
function reset() {
  pause();
  const task = Number($("task").value), size = Number($("size").value);
  const seed = BigInt($("seed").value || "0");
  const rc = w.new_episode(task, size, size, Number(seed >> 32n), Number(seed & 0xffffffffn),
    Number($("decoding").value));
  if (rc !== 0) { showError(text()); return; }
  beginEpisode(text());
  if (page.agent && page.agent.width !== size) {
    showError(`The agent plays ${page.agent.width}×${page.agent.height} mazes: take this ` +
      `${size}×${size} one over with the arrow keys, or load a ${size}×${size} blob.`);
  } else {
    showError("");
  }
}

function randomSeed() {
  const a = new Uint32Array(1);
  crypto.getRandomValues(a);
  $("seed").value = String(a[0]);
  reset();
}

function done() { return (w.status() & 1) === 1; }

function afterStep(byPerson) {
  page.trace.push(text());
  refreshMap();
  page.path.push(agentCell());
  const step = (w.status() >> 8) - 1;
  if (!byPerson) {
    const logits = new Float32Array(w.memory.buffer, w.logits_ptr(), 6);
    const chosen = ACTIONS.indexOf(/action=(\w+)/.exec(page.trace[page.trace.length - 1])[1]);
    setBars(logits, chosen);
    if (w.teacher_acted()) {
      const n = w.nearest();
      const nearest = n < 0 ? null : { cell: [n & 255, (n >> 8) & 255], held: (n >> 16) & 1, steps: n >>> 24 };
      page.decisions.push({ step, cell: page.path[page.path.length - 2], nearest });
      showTeacher();
    }
  } else {
    setBars(null, -1);
  }
  if (done()) finish();
  update();
}

/** The agent's step; false when there is nothing to step or it failed (shown). */
function stepAgent() {
  if (done()) return false;
  if (w.step_agent() !== 0) {
    page.episodeError = text();
    showError(page.episodeError);
    pause();
    return false;
  }
  afterStep(false);
  return true;
}

function stepPerson(action) {
  if (done()) return;
  if (w.step_person(action) !== 0) { showError(text()); return; }
  page.byPerson = true;
  afterStep(true);
}

function finish() {
  pause();
  if (page.counted) return;
  page.counted = true;
  const solved = (w.status() & 2) !== 0;
  const s = page.byPerson ? page.stats.person : page.stats.agent;
  s[0] += 1;
  s[1] += solved ? 1 : 0;
  const line = (name, [n, k]) => n ? `${name}: ${k} of ${n} solved (${(100 * k / n).toFixed(0)} %)` : "";
  $("stats").textContent = [line("agent alone", page.stats.agent),
    line("with a person's moves", page.stats.person)].filter(Boolean).join(" · ");
}

function play() {
  if (page.playing) { pause(); return; }
  if (done()) reset();
  page.playing = true;
  $("play").textContent = "pause";
  const tick = () => {
    if (!page.playing) return;
    if (!stepAgent() || done()) { pause(); return; }
    page.timer = setTimeout(tick, Number($("speed").max) - Number($("speed").value));
  };
  tick();
}

function pause() {
  page.playing = false;
  clearTimeout(page.timer);
  $("play").textContent = "play";
}

// ---- drawing -------------------------------------------------------------------------

function setBars(logits, chosen) {
  const bars = $("bars");
  if (!bars.children.length) {
    for (const a of ACTIONS) {
      const d = document.createElement("div");
      d.className = "bar";
      d.innerHTML = `<span>${a}</span><div class="track"><div class="fill"></div></div><span class="p"></span>`;
      bars.appendChild(d);
    }
  }
  let probs = null;
  if (logits) {
    const m = Math.max(...logits);
    const e = Array.from(logits, (l) => Math.exp(l - m));
    const z = e.reduce((a, b) => a + b, 0);
    probs = e.map((v) => v / z);
  }
  [...bars.children].forEach((d, i) => {
    d.classList.toggle("chosen", i === chosen);
    d.querySelector(".fill").style.width = probs ? `${(100 * probs[i]).toFixed(1)}%` : "0";
    d.querySelector(".p").textContent = probs ? probs[i].toFixed(3) : "–";
  });
}

function showTeacher() {
  const d = page.decisions;
  const last = d[d.length - 1];
  const near = last.nearest
    ? `its code is nearest (by φ) to the agent at (${last.nearest.cell}), ${last.nearest.held ? "holding the key" : "without the key"}, ${last.nearest.steps} step(s) away`
    : "no reachable state read back";
  $("teacher").textContent = `decisions at steps ${d.map((x) => x.step).join(", ")}; the last: ${near}.`;
}

function resizeBoard() {
  const c = $("board");
  const cell = Math.floor(Math.min(480, window.innerWidth - 40) / Math.max(page.width, page.height));
  page.cell = Math.max(cell, 20);
  c.width = page.cell * page.width;
  c.height = page.cell * page.height;
}

function center([x, y]) {
  const s = page.cell;
  return [x * s + s / 2, (page.height - 1 - y) * s + s / 2];
}

function draw() {
  const c = $("board"), g = c.getContext("2d"), s = page.cell;
  g.clearRect(0, 0, c.width, c.height);
  g.font = `${Math.floor(s * 0.6)}px system-ui, sans-serif`;
  g.textAlign = "center";
  g.textBaseline = "middle";
  for (let row = 0; row < page.height; row++) {
    for (let x = 0; x < page.width; x++) {
      const [, obj] = page.grid[row][x];
      const px = x * s, py = row * s, y = page.height - 1 - row;
      g.fillStyle = obj === "#" ? "#39404f" : "#fbfbfd";
      g.fillRect(px, py, s, s);
      g.strokeStyle = "#e3e6ee";
      g.strokeRect(px + 0.5, py + 0.5, s - 1, s - 1);
      if (obj === "D") { g.fillStyle = "#b5651d"; g.fillRect(px + s * 0.2, py + s * 0.1, s * 0.6, s * 0.8); }
      if (obj !== "D" && page.door && page.door[0] === x && page.door[1] === y) {
        g.strokeStyle = "#b5651d"; g.setLineDash([4, 3]);
        g.strokeRect(px + s * 0.2, py + s * 0.1, s * 0.6, s * 0.8); g.setLineDash([]);
      }
      if (obj === "K") { g.fillStyle = "#d4a017"; g.fillText("⚷", px + s / 2, py + s / 2); }
      if (obj === "G") { g.fillStyle = "#2e9d4f"; g.fillText("★", px + s / 2, py + s / 2); }
    }
  }
  // The path, then the teacher's decisions and the last subgoal.
  g.strokeStyle = "rgba(47,111,214,.55)"; g.lineWidth = Math.max(2, s / 10);
  g.beginPath();
  page.path.forEach((p, i) => { const [cx, cy] = center(p); i ? g.lineTo(cx, cy) : g.moveTo(cx, cy); });
  g.stroke(); g.lineWidth = 1;
  for (const d of page.decisions) {
    const [cx, cy] = center(d.cell), r = s / 6;
    g.fillStyle = "#8a3fd1";
    g.beginPath(); g.moveTo(cx, cy - r); g.lineTo(cx + r, cy); g.lineTo(cx, cy + r); g.lineTo(cx - r, cy); g.fill();
  }
  const last = page.decisions[page.decisions.length - 1];
  if (last && last.nearest) {
    const [cx, cy] = center(last.nearest.cell);
    g.strokeStyle = "#8a3fd1"; g.lineWidth = 3; g.setLineDash([5, 4]);
    g.beginPath(); g.arc(cx, cy, s * 0.42, 0, 2 * Math.PI); g.stroke();
    g.setLineDash([]); g.lineWidth = 1;
  }
  const a = agentCell();
  if (a) {
    const [cx, cy] = center(a);
    g.fillStyle = "#2f6fd6";
    g.beginPath(); g.arc(cx, cy, s * 0.3, 0, 2 * Math.PI); g.fill();
    if (page.grid[page.height - 1 - a[1]][a[0]][0] === "&") {
      g.fillStyle = "#d4a017"; g.font = `${Math.floor(s * 0.4)}px system-ui`; g.fillText("⚷", cx, cy);
    }
  }
}

function update() {
  draw();
  const st = w.status(), steps = st >> 8;
  const who = page.agent && page.agent.width === page.width ? "" : " (no agent of this size: play it by hand)";
  $("status").textContent = (st & 1)
    ? `${(st & 2) ? "solved" : "failed"} after ${steps} step(s)`
    : `step ${steps} of ${w.step_limit()}${(st & 4) ? ", key held" : ""}${who}`;
  $("trace").textContent = page.trace.join("");
}

// ---- editing -------------------------------------------------------------------------

let drag = null;

function cellAt(ev) {
  const r = $("board").getBoundingClientRect();
  const x = Math.floor((ev.clientX - r.left) / page.cell), row = Math.floor((ev.clientY - r.top) / page.cell);
  return x >= 0 && row >= 0 && x < page.width && row < page.height ? [x, row] : null;
}

/** Starts an episode from the edited map; the runtime's parser refuses a bad one. */
function applyMap(grid) {
  const saved = page.grid;
  page.grid = grid;
  const bytes = new TextEncoder().encode(mapText());
  page.grid = saved;
  if (bytes.length > w.input_capacity()) { showError("the map is too large"); return; }
  new Uint8Array(w.memory.buffer, w.input_buffer(), bytes.length).set(bytes);
  if (w.set_map(bytes.length, Number($("task").value), Number($("decoding").value)) !== 0) {
    showError(`That map is not valid: ${text()}`);
    return;
  }
  showError("");
  beginEpisode(text());
}

function onDown(ev) {
  if (!$("edit").checked) return;
  const c = cellAt(ev);
  if (!c) return;
  const [m, o] = page.grid[c[1]][c[0]];
  drag = { from: c, what: m === "@" || m === "&" ? "agent" : "KGD".includes(o) ? o : null, moved: false };
}

function onUp(ev) {
  if (!drag) return;
  const to = cellAt(ev), from = drag.from;
  const grid = page.grid.map((r) => r.map((c) => [...c]));
  if (to && (to[0] !== from[0] || to[1] !== from[1]) && drag.what) {
    const [src, dst] = [grid[from[1]][from[0]], grid[to[1]][to[0]]];
    if (drag.what === "agent") { dst[0] = src[0]; src[0] = " "; } else { dst[1] = src[1]; src[1] = "."; }
    applyMap(grid);
  } else if (to && to[0] === from[0] && to[1] === from[1]) {
    const cell = grid[to[1]][to[0]];
    if (cell[1] === "#" || cell[1] === ".") { cell[1] = cell[1] === "#" ? "." : "#"; applyMap(grid); }
  }
  drag = null;
}

// ---- wiring --------------------------------------------------------------------------

/** `window.hgr.bench(n)`: microseconds per agent step (the export and reading its outputs,
 * not the drawing), over `n` steps, starting new episodes as they end. */
function bench(n) {
  const task = Number($("task").value), size = Number($("size").value);
  let seed = 0;
  w.new_episode(task, size, size, 0, seed, 0);
  const t0 = performance.now();
  for (let i = 0; i < n; i++) {
    if (w.step_agent() !== 0) throw new Error(text());
    text();
    new Float32Array(w.memory.buffer, w.logits_ptr(), 6);
    if (w.status() & 1) w.new_episode(task, size, size, 0, ++seed, 0);
  }
  const us = (1000 * (performance.now() - t0)) / n;
  reset();
  return us;
}

async function main() {
  const sizes = $("size");
  for (let s = 5; s <= 12; s++) sizes.add(new Option(`${s}×${s}`, String(s), s === 9, s === 9));
  const { instance } = await WebAssembly.instantiateStreaming(fetch("hgr_web.wasm"), {});
  w = instance.exports;
  const blob = new Uint8Array(await (await fetch("agent.hgrb")).arrayBuffer());
  if (!loadBlobBytes(blob, "the committed agent (fixtures/maze9-task3-hgr)")) reset();
  $("play").onclick = play;
  $("step").onclick = () => { pause(); stepAgent(); };
  $("reset").onclick = reset;
  $("random").onclick = randomSeed;
  for (const id of ["task", "size", "seed", "decoding"]) $(id).onchange = reset;
  $("file").onchange = (e) => e.target.files[0] && loadFile(e.target.files[0]);
  document.addEventListener("dragover", (e) => { e.preventDefault(); document.body.classList.add("dragging"); });
  document.addEventListener("dragleave", () => document.body.classList.remove("dragging"));
  document.addEventListener("drop", (e) => {
    e.preventDefault();
    document.body.classList.remove("dragging");
    if (e.dataTransfer.files[0]) loadFile(e.dataTransfer.files[0]);
  });
  document.addEventListener("keydown", (e) => {
    if (e.target.tagName === "INPUT" && e.target.type !== "checkbox" && e.target.type !== "range") return;
    if (e.key in KEYS) { e.preventDefault(); pause(); stepPerson(KEYS[e.key]); }
  });
  $("board").addEventListener("pointerdown", onDown);
  $("board").addEventListener("pointerup", onUp);
  window.hgr = {
    ready: true,
    loadBlobBytes,
    reset,
    stepAgent,
    stepPerson,
    applyMap,
    done,
    trace: () => page.trace.join(""),
    error: () => ($("error").style.display === "none" ? "" : $("error").textContent),
    bench,
    page,
  };
}

main().catch((e) => showError(`The page could not start: ${e}`));
