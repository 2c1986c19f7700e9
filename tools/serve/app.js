// The page of `blocks serve`: a live session (instruction, advice and how it was read, go, the
// move's animation) and the list of sessions. Plain JavaScript; everything it shows comes from the
// server's JSON (/api/...), which also writes every step to the session's log.
"use strict";

const $ = (id) => document.getElementById(id);
const BOARD_HALF = 0.8;   // m: the corpus's blocks lie within x, z in [-0.8, 0.8]
const BLOCK = 0.1524;     // m, one block length
let state = null;         // the live session as the server last described it
let busy = false;
let readTimer = null;

async function api(method, path, body) {
  const headers = body === undefined ? {} : {"Content-Type": "application/json"};
  // A session is acted on with the key its start gave (kept for this tab only).
  if (state && state.key && path.startsWith("/api/sessions/")) headers["X-Session-Key"] = state.key;
  const res = await fetch(path, {
    method,
    headers,
    body: body === undefined ? undefined : JSON.stringify(body),
    credentials: "same-origin",
  });
  let data = null;
  try { data = await res.json(); } catch (e) { data = {error: "HTTP " + res.status}; }
  if (!res.ok) {
    const retry = res.headers.get("Retry-After");
    throw new Error((data && data.error ? data.error : "HTTP " + res.status) + (retry ? " (retry in " + retry + " s)" : ""));
  }
  return data;
}

function fmtPoint(p) { return p ? "(" + p.map((v) => v.toFixed(3)).join(", ") + ")" : "—"; }
function fmtErr(v) { return v === null || v === undefined ? "—" : v.toFixed(2); }
function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === "class") e.className = v; else if (k === "text") e.textContent = v; else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c);
  return e;
}

function setStatus(text, error) {
  const s = $("status");
  s.textContent = text || "";
  s.className = error ? "error" : "muted";
}

async function step(label, fn) {
  if (busy) return;
  busy = true;
  document.body.classList.add("working");
  setStatus(label + "…");
  try {
    await fn();
    setStatus("");
  } catch (e) {
    setStatus(e.message, true);
  } finally {
    busy = false;
    document.body.classList.remove("working");
    render();
  }
}

// ---- the region the advice names, drawn on a small map of the board (x right, +z up) ----------
function drawRegion(reading) {
  const c = $("region"), g = c.getContext("2d"), w = c.width, h = c.height;
  const px = (x) => (x + BOARD_HALF) / (2 * BOARD_HALF) * w;
  const pz = (z) => (BOARD_HALF - z) / (2 * BOARD_HALF) * h;
  g.clearRect(0, 0, w, h);
  g.fillStyle = "#f3efe6";
  g.fillRect(0, 0, w, h);
  g.fillStyle = reading.about === "source" ? "rgba(30,160,80,0.55)" : "rgba(30,80,255,0.5)";
  for (const [x0, x1, z0, z1] of reading.cells || []) g.fillRect(px(x0), pz(z1), px(x1) - px(x0), pz(z0) - pz(z1));
  g.strokeStyle = "#bbb";
  g.beginPath();
  g.moveTo(w / 2, 0); g.lineTo(w / 2, h); g.moveTo(0, h / 2); g.lineTo(w, h / 2);
  g.stroke();
  g.strokeStyle = "#888";
  g.strokeRect(0.5, 0.5, w - 1, h - 1);
  const dot = (p, colour) => {
    g.fillStyle = colour;
    g.beginPath();
    g.arc(px(p[0]), pz(p[2]), 4, 0, 2 * Math.PI);
    g.fill();
  };
  if (state && state.prediction) {
    for (const b of (state.blocks || [])) dot(b, "#999");
  }
  if (reading.corrected_from && reading.corrected_to) {
    g.strokeStyle = "#d33";
    g.lineWidth = 2;
    g.beginPath();
    g.moveTo(px(reading.corrected_from[0]), pz(reading.corrected_from[2]));
    g.lineTo(px(reading.corrected_to[0]), pz(reading.corrected_to[2]));
    g.stroke();
    g.lineWidth = 1;
    dot(reading.corrected_from, "#777");
    dot(reading.corrected_to, "#d33");
  }
}

function showReading(r, used) {
  $("reading").hidden = false;
  $("reading").dataset.understood = r.understood ? "yes" : "no";
  const verdict = $("reading-verdict");
  if (r.understood && !r.refusal) {
    verdict.className = "ok";
    verdict.textContent = (used === false ? "would be read as " : "read as ") + r.kind + " advice";
  } else {
    verdict.className = "error";
    verdict.textContent = "not used: " + (r.refusal || "not understood");
  }
  $("reading-about").textContent = "about the " + r.about + (r.about_named ? "" : " (it names neither block nor target: taken as the target)") +
    (r.kind === "restrictive" && r.cells && r.cells.length ? " · region: " + r.cells.length + " of 256 cells" : "") +
    (r.corrected_to ? " · moves it to " + fmtPoint(r.corrected_to) : "");
  const ign = $("reading-ignored");
  ign.replaceChildren();
  // (Words read past matter only when the advice is used; a refusal says why on its own.)
  if (r.understood && !r.refusal && r.ignored_words && r.ignored_words.length) {
    ign.append("ignored words: ");
    for (const w of r.ignored_words) ign.append(el("span", {class: "chip", text: w}), " ");
  }
  $("reading-notes").textContent = r.notes && r.notes !== r.refusal ? "reader: " + r.notes : "";
  drawRegion(r);
}

// ---- the live session -------------------------------------------------------------------
function render() {
  if (!state) return;
  const b = state.board;
  $("board-label").textContent = "board: " + b.split + " " + b.index + (b.task ? " · task " + b.task.replace(/\.json$/, "") : "");
  $("move-label").textContent = "moves done: " + state.moves;
  const corpus = state.corpus;
  $("corpus-instruction").textContent = corpus ? corpus.instruction : "(the task has no recorded move left: type an instruction)";
  const note = $("goal-note");
  const drift = corpus && corpus.board && !corpus.board.as_recorded ? corpus.board : null;
  note.hidden = !drift;
  if (drift)
    note.textContent = "This instruction was written for the recorded board, not the one here: block " + drift.drifted_block +
      " is " + drift.drift_block_lengths.toFixed(1) + " block lengths from where it was recorded (an earlier move did not go as recorded).";
  $("goal-box").hidden = !corpus || !(state.images && state.images.goal);
  $("use-corpus").disabled = busy || !corpus || state.ended;
  $("current-instruction").textContent = state.instruction ? "now: " + state.instruction : "no instruction yet";
  const has = !!state.instruction;
  for (const id of ["give-advice", "retry", "go", "advice"]) $(id).disabled = busy || !has || state.ended;
  $("predict").disabled = busy || state.ended;
  const p = state.prediction;
  $("prediction").textContent = p ? "source " + fmtPoint(p.source) + " · block " + p.grasped_block + "\ntarget " + fmtPoint(p.target) : "";
  $("end").disabled = state.ended;
}

function showImages(images) {
  if (!images) return;
  if (images.board) $("board-img").src = images.board;
  if (images.goal) {
    $("goal-img").src = images.goal;
    state.images = Object.assign(state.images || {}, {goal: images.goal});
  }
  if (images.animation) {
    $("animation").src = images.animation + "?t=" + Date.now();
    $("animation-box").hidden = false;
  }
}

function addEvent(ev) {
  const li = el("li", {class: "ev-" + ev.event, "data-seq": ev.seq});
  let text = "";
  if (ev.event === "instruction") text = "instruction (" + ev.from + "): " + ev.text;
  else if (ev.event === "advice") text = "advice \"" + ev.text + "\": " + (ev.used ? "used" : "not used: " + ev.reading.refusal);
  else if (ev.event === "retry") text = "retry: " + (ev.used ? "\"" + ev.advice + "\"" : ev.refusal);
  else if (ev.event === "go") {
    const r = ev.record;
    text = "go: block " + r.physics.grasped_block + " moved" + (r.model_error ? ", target error " + fmtErr(r.model_error.target) + " bl" : "") +
      (r.physics.fallen ? ", " + r.physics.fallen + " fell" : "");
  } else text = ev.event;
  li.textContent = (ev.seq !== undefined ? ev.seq + " · " : "") + text;
  $("events").prepend(li);  // newest first
}

function afterStep(out) {
  // A step's answer names only the images it drew; the others (the goal) stay as they were.
  const images = Object.assign({}, (state && state.images) || {}, out.images || {});
  state = Object.assign(state || {}, out, {images});
  showImages(out.images);
  if (out.event) addEvent(out.event);
}

async function startSession(random) {
  $("start-error").textContent = "";
  const participant = $("participant").value.trim();
  const body = {participant, split: $("split").value};
  if (!random && $("index").value !== "") body.index = Number($("index").value);
  try {
    const out = await api("POST", "/api/sessions", body);
    state = out;
    sessionStorage.setItem("participant", participant);
    sessionStorage.setItem("key:" + out.session, out.key);
    history.replaceState(null, "", "/?session=" + out.session);
    showSession();
    showImages(out.images);
    render();
  } catch (e) {
    $("start-error").textContent = e.message;
  }
}

function showSession() {
  $("start-view").hidden = true;
  $("sessions-view").hidden = true;
  $("session-view").hidden = false;
  $("events").replaceChildren();
  $("animation-box").hidden = true;
  $("reading").hidden = true;
  $("result").replaceChildren();
}

function showResult(ev) {
  const r = ev.record, box = $("result");
  box.replaceChildren(el("h3", {text: "move " + (ev.move + 1) + ": " + r.instruction}));
  $("animation-caption").textContent = "move " + (ev.move + 1) + " in physics (grasp, lift, carry, lower, settle)";
  const rows = [["came to rest", fmtPoint(r.physics.rest_position)],
    ["from the predicted target", fmtErr(r.physics.placement_error_vs_prediction) + " block lengths"]];
  if (r.model_error) {
    rows.push(["source error", fmtErr(r.model_error.source) + " block lengths"]);
    rows.push(["target error", fmtErr(r.model_error.target) + " block lengths"]);
    rows.push(["placement vs gold", fmtErr(r.physics.placement_error_vs_gold) + " block lengths"]);
    if (r.physics.success !== undefined)
      rows.push(["success", (r.physics.success ? "yes" : "no") + " (the gold block " + (r.physics.right_block ? "was" : "was not") +
        " moved; success: at rest within 1 block length of the gold target)"]);
  }
  rows.push(["blocks fallen", String(r.physics.fallen)]);
  const t = el("table", {class: "result", id: "result-table"});
  for (const [k, v] of rows) t.append(el("tr", {}, el("th", {text: k}), el("td", {text: v})));
  box.append(t);
}

function wire() {
  $("start-form").addEventListener("submit", (e) => { e.preventDefault(); startSession(false); });
  $("start-random").addEventListener("click", () => { if ($("start-form").reportValidity()) startSession(true); });
  $("use-corpus").addEventListener("click", () => step("predicting", async () => {
    afterStep(await api("POST", "/api/sessions/" + state.session + "/instruction", {corpus: true}));
    $("reading").hidden = true;
  }));
  $("predict").addEventListener("click", () => step("predicting", async () => {
    afterStep(await api("POST", "/api/sessions/" + state.session + "/instruction", {text: $("instruction").value}));
    $("reading").hidden = true;
  }));
  $("instruction").addEventListener("input", () => {
    const n = [...$("instruction").value].length;
    $("instruction-count").textContent = n + " / 2000";
  });
  const give = (text) => step("reading the advice", async () => {
    clearTimeout(readTimer);
    const out = await api("POST", "/api/sessions/" + state.session + "/advice", {text});
    afterStep(out);
    const ev = out.event;
    if (ev.reading) showReading(ev.reading, true);
    else if (ev.event === "retry") {
      $("reading").hidden = false;
      $("reading-verdict").className = "error";
      $("reading-verdict").textContent = "retry: " + ev.refusal;
    }
    if (ev.used) $("advice").value = "";
  });
  $("give-advice").addEventListener("click", () => give($("advice").value));
  $("advice").addEventListener("keydown", (e) => { if (e.key === "Enter") give($("advice").value); });
  $("retry").addEventListener("click", () => give("retry"));
  // As the person types, how the advice would be read (nothing is used or written until "Give").
  $("advice").addEventListener("input", () => {
    clearTimeout(readTimer);
    const text = $("advice").value;
    if (!text.trim() || !state || text.trim().toLowerCase() === "retry") return;
    readTimer = setTimeout(async () => {
      if (busy) return;
      try {
        const r = await api("POST", "/api/sessions/" + state.session + "/read", {text});
        if (!busy && $("advice").value === text) showReading(r, false);  // still what is typed
      } catch (e) { /* the preview is a courtesy; "Give" reports errors */ }
    }, 350);
  });
  $("go").addEventListener("click", () => step("executing the move in physics", async () => {
    clearTimeout(readTimer);
    const out = await api("POST", "/api/sessions/" + state.session + "/go", {});
    afterStep(out);
    showResult(out.event);
    $("reading").hidden = true;
  }));
  $("end").addEventListener("click", () => step("ending", async () => {
    afterStep(await api("POST", "/api/sessions/" + state.session + "/end", {}));
    addEvent({event: "end"});
  }));
}

// A rate of the session's gold moves with its 95% interval: "50% [0, 100] of 2".
function fmtRate(r) {
  if (!r) return "-";
  return r.rate_percent.toFixed(0) + "% [" + r.ci95[0].toFixed(0) + ", " + r.ci95[1].toFixed(0) + "] of " + r.n;
}

// ---- the sessions page ------------------------------------------------------------------
async function showSessions() {
  $("start-view").hidden = true;
  $("session-view").hidden = true;
  $("sessions-view").hidden = false;
  const data = await api("GET", "/api/sessions");
  const body = $("sessions-table").querySelector("tbody");
  body.replaceChildren();
  $("sessions-count").textContent = "(" + data.sessions.length + ")";
  for (const s of data.sessions) {
    const b = s.board || {};
    const tr = el("tr", {class: "clickable", "data-session": s.session},
      el("td", {text: s.participant}), el("td", {class: "mono", text: s.session}), el("td", {text: (s.started || "").replace("T", " ").slice(0, 19)}),
      el("td", {text: (b.split || "") + " " + (b.index ?? "")}), el("td", {text: s.model_name}), el("td", {class: "num", text: s.moves}),
      el("td", {class: "num", text: s.instructions}), el("td", {class: "num", text: s.advice_used + " / " + s.advice_refused}),
      el("td", {class: "num", text: s.retries}), el("td", {class: "num", text: fmtErr(s.source_error_mean)}),
      el("td", {class: "num", text: fmtErr(s.target_error_mean)}), el("td", {class: "num", text: fmtErr(s.placement_error_mean)}),
      el("td", {class: "num", text: fmtRate(s.success)}), el("td", {class: "num", text: fmtRate(s.right_block)}),
      el("td", {class: "num", text: s.fallen}), el("td", {text: s.live ? "live" : (s.ended || "unfinished")}));
    tr.addEventListener("click", () => showDetail(s));
    body.append(tr);
  }
}

async function showDetail(s) {
  const res = await fetch(s.log, {credentials: "same-origin"});
  const text = await res.text();
  $("session-detail").hidden = false;
  $("detail-title").textContent = s.participant + " · " + s.session;
  const list = $("detail-events");
  list.replaceChildren();
  for (const line of text.split("\n")) {
    if (!line.trim()) continue;
    let ev;
    try { ev = JSON.parse(line); } catch (e) { list.append(el("li", {class: "error", text: "unreadable line"})); continue; }
    const li = el("li", {}, el("div", {class: "ev-head", text: ev.seq + " · " + ev.event + " · " + (ev.time || "").slice(11, 19)}));
    let desc = "";
    if (ev.event === "start") desc = "board " + ev.board.split + " " + ev.board.index + ", models " + ev.model_name;
    else if (ev.event === "instruction") desc = ev.text + " (" + ev.from + ")";
    else if (ev.event === "advice") desc = "\"" + ev.text + "\" " + (ev.used ? "used" : "refused: " + ev.reading.refusal);
    else if (ev.event === "retry") desc = ev.used ? "\"" + ev.advice + "\"" : ev.refusal;
    else if (ev.event === "go" && ev.record.model_error) desc = "source error " + fmtErr(ev.record.model_error.source) + ", target error " + fmtErr(ev.record.model_error.target);
    else if (ev.event === "end") desc = ev.reason;
    li.append(el("div", {text: desc}));
    if (ev.images) {
      const row = el("div", {class: "thumbs"});
      for (const v of Object.values(ev.images)) row.append(el("a", {href: "/files/" + v, target: "_blank"}, el("img", {src: "/files/" + v, loading: "lazy", alt: ev.event})));
      li.append(row);
    }
    list.append(li);
  }
}

async function main() {
  wire();
  try {
    const info = await api("GET", "/api/info");
    $("model-info").textContent = info.model_name + (info.takes_advice ? " · takes advice" : " · takes no advice") +
      (info.corrective ? " · corrective" : "") + " · " + info.live_sessions + " live";
  } catch (e) {
    $("model-info").textContent = e.message;
  }
  const p = sessionStorage.getItem("participant");
  if (p) $("participant").value = p;
  if (location.pathname === "/sessions") return showSessions();
  const sid = new URLSearchParams(location.search).get("session");
  if (sid) {
    try {
      state = {key: sessionStorage.getItem("key:" + sid)};
      state = Object.assign(await api("GET", "/api/sessions/" + encodeURIComponent(sid)), {key: state.key});
      showSession();
      showImages(state.images);
      render();
      return;
    } catch (e) { state = null; /* ended, unknown, or opened in another tab (no key): start anew */ }
  }
  $("start-view").hidden = false;
}

main();
