// ripley dashboard: plain modern JS, no build step. Reads the dashboard routes
// (/v1/cameras/*, /v1/dashboard/state) and the API (/v1/stream, /v1/events, /v1/ask,
// /v1/training).
"use strict";

const CAMERA_POLL_MS = 120;      // both eyes refresh at about 8 Hz at most
const STATE_POLL_MS = 250;       // top view, header and stage figures
const EVENT_POLL_MS = 1000;      // only when the WebSocket is not available
const NO_EVENT_API_RETRY_MS = 5000;
const STREAM_RETRY_MS = 2000;
const EVENTS_KEPT = 1000;
const EVENT_PAGE_LIMIT = 500;
const FRAME_MATCH_TRIES = 3;     // frame and overlay are two requests: re-read until the seqs agree

// Table region both eyes see (DESIGN.md, default rig), metres, table frame.
const TABLE = { xMin: -0.25, xMax: 0.25, yMin: -0.15, yMax: 0.25 };
// What the top view shows: the table plus a margin and the forearm's entry beyond y = 0.3.
const VIEW = { xMin: -0.32, xMax: 0.32, yMin: -0.21, yMax: 0.40 };
const GRID_STEP_M = 0.05;
const ARM_LENGTH_M = 0.14;       // drawn behind the tip along the hand's axis
const RAY_MAX_M = 0.8;           // a pointing ray is drawn at most this far
const MIN_OBJECT_PX = 4;
const LIFTED_M = 0.01;           // an object this far above resting height is shown as lifted

const COLOURS = {
  hand: "#ff8c00", object: "#00dcff", tip: "#ff2040", ray: "#ff2040",
  accent: "#4fc3f7", table: "#1f262d", tableEdge: "#56616e", grid: "#2a323b", text: "#d8dee6", dim: "#8b95a1",
};
const KIND_COLOURS = {
  touch_start: "#ffb347", touch_end: "#c98a3a", pick_up: "#5fd38d", put_down: "#3fa56b",
  pointing_start: "#ff6fae", pointing_end: "#c0507f", appeared: "#4fc3f7", disappeared: "#2f86ad",
};

const $ = (sel) => document.querySelector(sel);
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const hex = (c) => "#" + [c.r, c.g, c.b].map((v) => v.toString(16).padStart(2, "0")).join("");
const fmt = (v, d = 2) => (typeof v === "number" && isFinite(v) ? v.toFixed(d) : "–");
const eventNumber = (id) => Number(String(id).replace(/^ev-/, ""));

function text(tag, content, cls) {
  const el = document.createElement(tag);
  if (content !== undefined) el.textContent = content;
  if (cls) el.className = cls;
  return el;
}

async function fetchJson(url, options) {
  const r = await fetch(url, Object.assign({ cache: "no-store" }, options));
  let body = null;
  try { body = await r.json(); } catch (_) { body = null; }
  return { status: r.status, ok: r.ok, body };
}

// ---------------------------------------------------------------- cameras

function drawOverlay(ctx, ov) {
  ctx.lineWidth = 2;
  ctx.font = "bold 13px DejaVu Sans Mono, monospace";
  for (const r of ov.regions) {
    const colour = r.class === "hand" ? COLOURS.hand : COLOURS.object;
    const e = r.ellipse;
    ctx.strokeStyle = colour;
    ctx.setLineDash([4, 3]);
    ctx.lineWidth = 1;
    ctx.strokeRect(r.bbox.x + 0.5, r.bbox.y + 0.5, r.bbox.width, r.bbox.height);
    ctx.setLineDash([]);
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.ellipse(e.centre.x, e.centre.y, Math.max(e.major / 2, 1), Math.max(e.minor / 2, 1), e.angle, 0, 2 * Math.PI);
    ctx.stroke();
    // Major axis, the line the hand endpoint is searched along.
    const ux = Math.cos(e.angle) * e.major / 2, uy = Math.sin(e.angle) * e.major / 2;
    ctx.lineWidth = 1;
    ctx.beginPath();
    ctx.moveTo(e.centre.x - ux, e.centre.y - uy);
    ctx.lineTo(e.centre.x + ux, e.centre.y + uy);
    ctx.stroke();
    // Region labels are per frame (r1, r2…), unlike the model's object ids (obj-N).
    const label = `${r.class === "hand" ? "hand " : ""}r${r.label} ${r.colour_name}`;
    const lx = r.bbox.x, ly = Math.max(r.bbox.y - 4, 12);
    const w = ctx.measureText(label).width + 22;
    ctx.fillStyle = "rgba(0,0,0,0.7)";
    ctx.fillRect(lx, ly - 12, w, 16);
    ctx.fillStyle = r.mean_colour;
    ctx.fillRect(lx + 3, ly - 9, 10, 10);
    ctx.fillStyle = colour;
    ctx.fillText(label, lx + 17, ly);
  }
  for (const tip of ov.hand_tips) {
    ctx.strokeStyle = COLOURS.tip;
    ctx.fillStyle = COLOURS.tip;
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(tip.x - 12, tip.y); ctx.lineTo(tip.x + 12, tip.y);
    ctx.moveTo(tip.x, tip.y - 12); ctx.lineTo(tip.x, tip.y + 12);
    ctx.stroke();
    ctx.beginPath();
    ctx.arc(tip.x, tip.y, 4, 0, 2 * Math.PI);
    ctx.fill();
  }
}

async function fetchFrame(cam) {
  const r = await fetch(`/v1/cameras/${cam}/frame.jpg`, { cache: "no-store" });
  if (!r.ok) return { status: r.status };
  const seq = Number(r.headers.get("x-ripley-frame-seq"));
  const bitmap = await createImageBitmap(await r.blob());
  return { status: r.status, seq, bitmap };
}

async function cameraLoop(cam) {
  const panel = $(`#camera-${cam}`);
  const canvas = panel.querySelector("canvas");
  const ctx = canvas.getContext("2d");
  const meta = $(`#camera-${cam}-meta`);
  let shown = null;
  for (;;) {
    try {
      let ov = await fetchJson(`/v1/cameras/${cam}/overlay`);
      if (ov.status === 404) {
        meta.textContent = "no frame yet";
      } else if (!ov.ok) {
        meta.textContent = ov.body && ov.body.error ? ov.body.error.message : `error ${ov.status}`;
      } else if (ov.body.seq !== shown) {
        let frame = await fetchFrame(cam);
        for (let i = 0; frame.bitmap && ov.ok && ov.body.seq !== frame.seq && i < FRAME_MATCH_TRIES; i++) {
          if (ov.body.seq < frame.seq) ov = await fetchJson(`/v1/cameras/${cam}/overlay`);
          else frame = await fetchFrame(cam);
        }
        if (frame.bitmap && ov.ok) {
          if (canvas.width !== frame.bitmap.width) canvas.width = frame.bitmap.width;
          if (canvas.height !== frame.bitmap.height) canvas.height = frame.bitmap.height;
          ctx.drawImage(frame.bitmap, 0, 0);
          const matched = ov.body.seq === frame.seq;
          if (matched) drawOverlay(ctx, ov.body);
          if (trainCamera() === cam) drawTrainBox(ctx, canvas);
          shown = frame.seq;
          panel.dataset.seq = String(frame.seq);
          const hands = ov.body.regions.filter((r) => r.class === "hand").length;
          meta.textContent = `#${frame.seq} · t ${fmt(ov.body.t_s)} s · ${frame.bitmap.width}×${frame.bitmap.height} · ` +
            `${hands} hand, ${ov.body.regions.length - hands} object regions` + (matched ? "" : " · overlay behind");
        }
      }
    } catch (err) {
      meta.textContent = `unreachable (${err.message})`;
    }
    await sleep(CAMERA_POLL_MS);
  }
}

// ---------------------------------------------------------------- top view

function topViewTransform(canvas) {
  const scale = Math.min(canvas.width / (VIEW.xMax - VIEW.xMin), canvas.height / (VIEW.yMax - VIEW.yMin));
  const ox = (canvas.width - scale * (VIEW.xMax - VIEW.xMin)) / 2;
  const oy = (canvas.height - scale * (VIEW.yMax - VIEW.yMin)) / 2;
  // Robot at the bottom (−y), human at the top (+y); x to the robot's right is screen right.
  return {
    scale,
    px: (x) => ox + (x - VIEW.xMin) * scale,
    py: (y) => oy + (VIEW.yMax - y) * scale,
  };
}

let hatchPattern = null;
function hatch(ctx) {
  if (hatchPattern) return hatchPattern;
  const tile = document.createElement("canvas");
  tile.width = tile.height = 6;
  const t = tile.getContext("2d");
  t.strokeStyle = "rgba(0,0,0,0.55)";
  t.lineWidth = 1.5;
  t.beginPath(); t.moveTo(0, 6); t.lineTo(6, 0); t.stroke();
  hatchPattern = ctx.createPattern(tile, "repeat");
  return hatchPattern;
}

function drawTable(ctx, tf, canvas) {
  ctx.fillStyle = "#15191d";
  ctx.fillRect(0, 0, canvas.width, canvas.height);
  ctx.fillStyle = COLOURS.table;
  ctx.fillRect(tf.px(TABLE.xMin), tf.py(TABLE.yMax), (TABLE.xMax - TABLE.xMin) * tf.scale, (TABLE.yMax - TABLE.yMin) * tf.scale);
  ctx.strokeStyle = COLOURS.grid;
  ctx.lineWidth = 1;
  ctx.beginPath();
  for (let x = TABLE.xMin; x <= TABLE.xMax + 1e-9; x += GRID_STEP_M) {
    ctx.moveTo(tf.px(x), tf.py(TABLE.yMin)); ctx.lineTo(tf.px(x), tf.py(TABLE.yMax));
  }
  for (let y = TABLE.yMin; y <= TABLE.yMax + 1e-9; y += GRID_STEP_M) {
    ctx.moveTo(tf.px(TABLE.xMin), tf.py(y)); ctx.lineTo(tf.px(TABLE.xMax), tf.py(y));
  }
  ctx.stroke();
  ctx.strokeStyle = COLOURS.tableEdge;
  ctx.lineWidth = 1.5;
  ctx.strokeRect(tf.px(TABLE.xMin), tf.py(TABLE.yMax), (TABLE.xMax - TABLE.xMin) * tf.scale, (TABLE.yMax - TABLE.yMin) * tf.scale);
  // Origin and axes.
  ctx.strokeStyle = COLOURS.dim;
  ctx.beginPath();
  ctx.moveTo(tf.px(0), tf.py(0)); ctx.lineTo(tf.px(0.04), tf.py(0));
  ctx.moveTo(tf.px(0), tf.py(0)); ctx.lineTo(tf.px(0), tf.py(0.04));
  ctx.stroke();
  ctx.fillStyle = COLOURS.dim;
  ctx.font = "11px DejaVu Sans Mono, monospace";
  ctx.fillText("x", tf.px(0.045), tf.py(0) + 4);
  ctx.fillText("y", tf.px(0) - 3, tf.py(0.048));
  ctx.fillText(`${TABLE.xMin.toFixed(2)}`, tf.px(TABLE.xMin), tf.py(TABLE.yMin) + 13);
  ctx.fillText(`${TABLE.xMax.toFixed(2)}`, tf.px(TABLE.xMax) - 30, tf.py(TABLE.yMin) + 13);
  ctx.fillText(`y ${TABLE.yMax.toFixed(2)}`, tf.px(TABLE.xMax) + 4, tf.py(TABLE.yMax) + 10);
  ctx.fillText(`y ${TABLE.yMin.toFixed(2)}`, tf.px(TABLE.xMax) + 4, tf.py(TABLE.yMin));
  ctx.textAlign = "center";
  ctx.fillText("robot (head above this edge)", tf.px(0), tf.py(VIEW.yMin) - 8);
  ctx.fillText("human", tf.px(0), tf.py(VIEW.yMax) + 14);
  ctx.textAlign = "left";
  // The head, above the robot's edge.
  ctx.fillStyle = COLOURS.accent;
  ctx.beginPath();
  ctx.arc(tf.px(0), tf.py(TABLE.yMin) + 12, 5, 0, 2 * Math.PI);
  ctx.fill();
}

function drawObject(ctx, tf, o, touched, pointed) {
  const x = tf.px(o.position.x), y = tf.py(o.position.y);
  const r = Math.max(o.radius * tf.scale, MIN_OBJECT_PX);
  const colour = hex(o.mean_colour);
  ctx.save();
  ctx.beginPath();
  ctx.arc(x, y, r, 0, 2 * Math.PI);
  if (o.presence === "imagined") {
    ctx.setLineDash([5, 4]);
    ctx.strokeStyle = colour;
    ctx.lineWidth = 2;
    ctx.stroke();
  } else if (o.presence === "occluded") {
    ctx.globalAlpha = 0.45;
    ctx.fillStyle = colour;
    ctx.fill();
    ctx.globalAlpha = 1;
    ctx.fillStyle = hatch(ctx);
    ctx.fill();
    ctx.strokeStyle = colour;
    ctx.lineWidth = 1;
    ctx.stroke();
  } else {
    ctx.fillStyle = colour;
    ctx.fill();
    ctx.strokeStyle = "rgba(0,0,0,0.6)";
    ctx.lineWidth = 1;
    ctx.stroke();
  }
  ctx.setLineDash([]);
  if (touched || pointed) {
    ctx.beginPath();
    ctx.arc(x, y, r + 4, 0, 2 * Math.PI);
    ctx.strokeStyle = touched ? "#ffffff" : COLOURS.ray;
    ctx.lineWidth = 2;
    if (!touched) ctx.setLineDash([3, 3]);
    ctx.stroke();
    ctx.setLineDash([]);
  }
  if (o.moving) {
    const [vx, vy] = o.velocity;
    ctx.strokeStyle = COLOURS.text;
    ctx.beginPath();
    ctx.moveTo(x, y);
    ctx.lineTo(x + vx * tf.scale * 0.5, y - vy * tf.scale * 0.5);
    ctx.stroke();
  }
  ctx.fillStyle = COLOURS.text;
  ctx.font = "11px DejaVu Sans Mono, monospace";
  const lifted = o.position.z - o.radius > LIFTED_M ? ` ↑${(100 * (o.position.z - o.radius)).toFixed(0)}cm` : "";
  ctx.fillText(`${o.id} ${o.colour}${lifted}`, x + r + 5, y - 2);
  ctx.fillStyle = COLOURS.dim;
  const extent = o.extent_m ? ` ${o.extent_m.map((e) => (100 * e).toFixed(1)).join("×")}cm` : "";
  ctx.fillText(`${o.size} ${o.shape}${extent}${o.presence === "seen" ? "" : " · " + o.presence}`, x + r + 5, y + 10);
  ctx.restore();
}

function drawHand(ctx, tf, h, objects) {
  const [dx, dy, dz] = h.direction;
  const tx = h.tip.x, ty = h.tip.y;
  const horizontal = Math.hypot(dx, dy) || 1;
  // The forearm, behind the tip along the hand's axis.
  ctx.strokeStyle = COLOURS.hand;
  ctx.lineWidth = 6;
  ctx.lineCap = "round";
  ctx.globalAlpha = 0.55;
  ctx.beginPath();
  ctx.moveTo(tf.px(tx), tf.py(ty));
  ctx.lineTo(tf.px(tx - (dx / horizontal) * ARM_LENGTH_M), tf.py(ty - (dy / horizontal) * ARM_LENGTH_M));
  ctx.stroke();
  ctx.globalAlpha = 1;
  ctx.lineCap = "butt";
  // The pointing ray: along the axis from the tip to the table (or to what it points at).
  let end = null;
  const target = h.pointing_at ? objects.find((o) => o.id === h.pointing_at) : null;
  if (target) {
    end = [target.position.x, target.position.y];
  } else if (dz < 0) {
    const s = Math.min(-h.tip.z / dz, RAY_MAX_M);
    end = [tx + dx * s, ty + dy * s];
  } else {
    end = [tx + dx * RAY_MAX_M, ty + dy * RAY_MAX_M];
  }
  ctx.strokeStyle = COLOURS.ray;
  ctx.lineWidth = target ? 2 : 1.2;
  ctx.setLineDash(target ? [] : [6, 4]);
  ctx.beginPath();
  ctx.moveTo(tf.px(tx), tf.py(ty));
  ctx.lineTo(tf.px(end[0]), tf.py(end[1]));
  ctx.stroke();
  ctx.setLineDash([]);
  ctx.fillStyle = COLOURS.tip;
  ctx.beginPath();
  ctx.arc(tf.px(tx), tf.py(ty), 5, 0, 2 * Math.PI);
  ctx.fill();
  ctx.fillStyle = COLOURS.text;
  ctx.font = "11px DejaVu Sans Mono, monospace";
  const what = [];
  if (h.touching.length) what.push(`touching ${h.touching.join(",")}`);
  if (h.pointing_at) what.push(`pointing at ${h.pointing_at}`);
  if (h.moving) what.push("moving");
  ctx.fillText(`${h.id} z ${(100 * h.tip.z).toFixed(0)}cm`, tf.px(tx) + 8, tf.py(ty) + 4);
  if (what.length) {
    ctx.fillStyle = COLOURS.dim;
    ctx.fillText(what.join(" · "), tf.px(tx) + 8, tf.py(ty) + 16);
  }
}

function drawTopView(moment) {
  const canvas = $("#top-view");
  const ctx = canvas.getContext("2d");
  const tf = topViewTransform(canvas);
  drawTable(ctx, tf, canvas);
  const touched = new Set(moment.hands.flatMap((h) => h.touching));
  const pointed = new Set(moment.hands.map((h) => h.pointing_at).filter(Boolean));
  // Imagined first, seen last: what the eyes see is drawn on top.
  const order = { imagined: 0, occluded: 1, seen: 2 };
  const objects = [...moment.objects].sort((a, b) => order[a.presence] - order[b.presence]);
  for (const o of objects) drawObject(ctx, tf, o, touched.has(o.id), pointed.has(o.id));
  for (const h of moment.hands) drawHand(ctx, tf, h, moment.objects);
  canvas.dataset.objects = String(moment.objects.length);
  canvas.dataset.hands = String(moment.hands.length);
}

// ---------------------------------------------------------------- state and figures

let sessionNow = 0;
let latestMoment = null;         // the shapes panel draws the voxel models of its objects

function renderStats(stats) {
  const body = $("#stats tbody");
  body.replaceChildren(...stats.stages.map((s) => {
    const tr = document.createElement("tr");
    tr.append(text("td", s.stage), text("td", fmt(s.rate_hz, 1)), text("td", fmt(s.latency_p50_ms)),
      text("td", fmt(s.latency_p99_ms)), text("td", String(s.processed)), text("td", String(s.dropped)),
      text("td", String(s.errors)), text("td", String(s.restarts)));
    if (s.errors > 0 || s.restarts > 0) tr.style.color = "var(--warn)";
    return tr;
  }));
  const sup = stats.supervision;
  const status = $("#pipeline-status");
  if (sup.failed.length) {
    status.textContent = `failed: ${sup.failed.join(", ")}`;
    status.style.color = "var(--bad)";
  } else {
    status.textContent = (sup.finished.length ? `finished: ${sup.finished.join(", ")}` : "running") +
      ` · ${sup.restarts} restarts`;
    status.style.color = "";
  }
}

async function stateLoop() {
  for (;;) {
    try {
      const r = await fetchJson("/v1/dashboard/state");
      if (r.ok) {
        const m = r.body.moment;
        sessionNow = m.t;
        $("#session-time").textContent = `${fmt(m.t)} s`;
        const occluded = m.objects.filter((o) => o.presence === "occluded").length;
        $("#moment-summary").textContent = `${m.objects.length} objects (${occluded} occluded), ${m.hands.length} hands`;
        drawTopView(m);
        latestMoment = m;
        renderStats(r.body.stats);
        $("#rig-origin").textContent = r.body.rig || "–";
        drawStrip();
      }
    } catch (err) {
      $("#moment-summary").textContent = `unreachable (${err.message})`;
    }
    await sleep(STATE_POLL_MS);
  }
}

// ---------------------------------------------------------------- events

const events = new Map();        // id number → event
let lastEventId = null;          // "ev-N", the cursor for catch-up
let matchedIds = new Set();

function thingCell(thing) {
  const td = document.createElement("td");
  if (!thing) { td.textContent = "–"; return td; }
  if (thing.color) {
    const dot = text("span", "", "dot");
    dot.style.background = thing.color;
    td.append(dot);
  }
  const words = [thing.id, thing.color, thing.size, thing.shape].filter(Boolean);
  td.append(document.createTextNode(words.join(" ")));
  return td;
}

function evidenceText(ev) {
  const e = ev.evidence || {};
  const parts = [];
  if (e.distance_m !== undefined) parts.push(`d ${(100 * e.distance_m).toFixed(1)}cm`);
  if (e.threshold_m !== undefined) parts.push(`< ${(100 * e.threshold_m).toFixed(1)}cm`);
  if (e.speed_m_s !== undefined) parts.push(`v ${fmt(e.speed_m_s)}m/s`);
  if (e.vz_m_s !== undefined) parts.push(`vz ${fmt(e.vz_m_s)}m/s`);
  if (e.camera) parts.push(`${e.camera} eye`);
  if (e.from_events && e.from_events.length) parts.push(`from ${e.from_events.join(",")}`);
  parts.push(`delay ${fmt((ev.detected_s - ev.t_s) * 1000, 0)}ms`);
  return parts.join(" ");
}

function addEvents(list, fresh) {
  let added = false;
  for (const ev of list) {
    const n = eventNumber(ev.id);
    if (!isFinite(n) || events.has(n)) continue;
    events.set(n, Object.assign({ fresh }, ev));
    if (lastEventId === null || n > eventNumber(lastEventId)) lastEventId = ev.id;
    added = true;
  }
  if (!added) return;
  const keys = [...events.keys()].sort((a, b) => a - b);
  for (const k of keys.slice(0, Math.max(0, keys.length - EVENTS_KEPT))) events.delete(k);
  renderEvents();
}

function renderEvents() {
  const rows = [...events.entries()].sort((a, b) => b[0] - a[0]).map(([, ev]) => {
    const tr = document.createElement("tr");
    tr.dataset.kind = ev.kind;
    tr.dataset.id = ev.id;
    if (ev.fresh) { tr.className = "fresh"; ev.fresh = false; }
    if (matchedIds.has(ev.id)) tr.style.outline = "1px solid var(--accent)";
    tr.append(text("td", ev.id), text("td", fmt(ev.t_s)));
    const kind = document.createElement("td");
    kind.append(text("span", ev.kind, `kind ${ev.kind}`));
    tr.append(kind, thingCell(ev.subject), thingCell(ev.object), text("td", evidenceText(ev)));
    return tr;
  });
  $("#events tbody").replaceChildren(...rows);
  $("#event-count").textContent = `${events.size} events`;
  drawStrip();
}

function drawStrip() {
  const canvas = $("#timeline-strip");
  const rect = canvas.getBoundingClientRect();
  if (rect.width > 0 && Math.abs(canvas.width - Math.round(rect.width)) > 1) canvas.width = Math.round(rect.width);
  const ctx = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height, pad = 8;
  ctx.fillStyle = "#15191d";
  ctx.fillRect(0, 0, w, h);
  const all = [...events.values()];
  const tMax = Math.max(sessionNow, ...all.map((e) => e.t_s), 1);
  const x = (t) => pad + (t / tMax) * (w - 2 * pad);
  ctx.strokeStyle = COLOURS.grid;
  ctx.fillStyle = COLOURS.dim;
  ctx.font = "10px DejaVu Sans Mono, monospace";
  const step = Math.max(1, Math.ceil(tMax / 12));
  for (let t = 0; t <= tMax; t += step) {
    ctx.beginPath(); ctx.moveTo(x(t), 0); ctx.lineTo(x(t), h - 12); ctx.stroke();
    ctx.fillText(`${t}s`, x(t) + 2, h - 2);
  }
  for (const ev of all) {
    const big = ev.kind.startsWith("touch") || ev.kind === "pick_up" || ev.kind === "put_down";
    ctx.fillStyle = KIND_COLOURS[ev.kind] || COLOURS.dim;
    const top = big ? 4 : 16;
    ctx.fillRect(x(ev.t_s) - 1, top, 3, h - 16 - top);
  }
  ctx.strokeStyle = COLOURS.text;
  ctx.beginPath(); ctx.moveTo(x(sessionNow), 0); ctx.lineTo(x(sessionNow), h - 12); ctx.stroke();
}

function setSource(state, label) {
  const el = $("#event-source");
  el.dataset.state = state;
  el.textContent = label;
}

// Reads every stored event after the cursor, page by page. Returns false when the
// server has no event API.
async function catchUp() {
  for (;;) {
    const cursor = lastEventId ? `&cursor=${encodeURIComponent(lastEventId)}` : "";
    const r = await fetchJson(`/v1/events?limit=${EVENT_PAGE_LIMIT}${cursor}`);
    if (r.status === 404 && !(r.body && r.body.events)) return false;
    if (!r.ok) throw new Error(r.body && r.body.error ? r.body.error.message : `status ${r.status}`);
    addEvents(r.body.events, true);
    if (!r.body.next_cursor) return true;
  }
}

async function pollEvents() {
  for (;;) {
    try {
      if (await catchUp()) {
        setSource("polling", "polling /v1/events");
        await sleep(EVENT_POLL_MS);
      } else {
        setSource("none", "no event API");
        await sleep(NO_EVENT_API_RETRY_MS);
      }
    } catch (err) {
      setSource("none", `events: ${err.message}`);
      await sleep(EVENT_POLL_MS);
    }
  }
}

function openStream() {
  return new Promise((resolve) => {
    let opened = false;
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    let ws;
    try { ws = new WebSocket(`${scheme}://${location.host}/v1/stream`); } catch (_) { resolve(false); return; }
    ws.onopen = () => {
      opened = true;
      const sub = { type: "subscribe" };
      if (lastEventId) sub.after = lastEventId;
      ws.send(JSON.stringify(sub));
      setSource("live", "live (WebSocket)");
    };
    ws.onmessage = (msg) => {
      let m;
      try { m = JSON.parse(msg.data); } catch (_) { return; }
      if (m.type === "event") addEvents([m.event], true);
      else if (m.type === "lagged") {
        setSource("live", `live, ${m.missed} missed: catching up`);
        catchUp().catch(() => {});
      } else if (m.type === "error") setSource("live", `stream: ${m.error.message}`);
    };
    ws.onclose = () => resolve(opened);
  });
}

async function eventLoop() {
  try { await catchUp(); } catch (_) { /* the stream or the poller reports it */ }
  for (;;) {
    const wasOpen = await openStream();
    if (!wasOpen) { await pollEvents(); return; }
    setSource("connecting", "stream closed, reconnecting…");
    await sleep(STREAM_RETRY_MS);
  }
}

// ---------------------------------------------------------------- ask

async function ask(question) {
  const answer = $("#answer"), detail = $("#answer-detail");
  answer.dataset.state = "pending";
  answer.textContent = "…";
  detail.textContent = "";
  try {
    const r = await fetchJson("/v1/ask", {
      method: "POST",
      headers: { "content-type": "application/json" },
      body: JSON.stringify({ question }),
    });
    if (!r.ok) {
      answer.dataset.state = "error";
      answer.textContent = r.body && r.body.error ? r.body.error.message : `the server answered ${r.status}`;
      return;
    }
    const reply = r.body;
    answer.dataset.state = "answered";
    answer.textContent = reply.answer;
    const matches = reply.matches || [];
    matchedIds = new Set(matches.filter((m) => m.event).map((m) => m.event.id));
    detail.textContent = `${reply.outcome} · confidence ${fmt(reply.confidence)} · ${matches.length} match${matches.length === 1 ? "" : "es"}`;
    renderEvents();
  } catch (err) {
    answer.dataset.state = "error";
    answer.textContent = `could not ask: ${err.message}`;
  }
}

$("#ask-form").addEventListener("submit", (e) => {
  e.preventDefault();
  const q = $("#ask-input").value.trim();
  if (q) ask(q);
});

// ---------------------------------------------------------------- train

// The middle of the view the service samples as foreground by default
// (DEFAULT_CENTRE_FRACTION in src/vision/training.rs), shown so a person knows where
// to hold the hand.
const TRAIN_CENTRE_FRACTION = 0.15;

const trainCamera = () => $("#train-camera").value;
const trainPath = () => `/v1/training/${trainCamera()}/${$("#train-class").value}`;

function drawTrainBox(ctx, canvas) {
  const w = Math.round(canvas.width * TRAIN_CENTRE_FRACTION), h = Math.round(canvas.height * TRAIN_CENTRE_FRACTION);
  ctx.save();
  ctx.setLineDash([6, 4]);
  ctx.lineWidth = 2;
  ctx.strokeStyle = "#ffffff";
  ctx.strokeRect(Math.floor((canvas.width - w) / 2), Math.floor((canvas.height - h) / 2), w, h);
  ctx.restore();
}

function showCounts(status) {
  const f = status.foreground, b = status.background;
  $("#train-counts").textContent =
    `${status.camera}-${status.class}: foreground ${f.samples} samples (${f.pixels} px), ` +
    `background ${b.samples} samples (${b.pixels} px)`;
  $("#train-panel").dataset.foreground = String(f.samples);
  $("#train-panel").dataset.background = String(b.samples);
}

function showRoc(path) {
  const img = $("#train-roc");
  img.onload = () => { img.hidden = false; img.dataset.loaded = "1"; };
  img.dataset.loaded = "";
  img.src = `${path}?t=${Date.now()}`;  // a new plot after every retrain
}

function trainSays(state, message) {
  const result = $("#train-result");
  result.dataset.state = state;
  result.textContent = message;
}

// One request at a time: the buttons wait for the answer.
async function trainCall(method, suffix, body) {
  const buttons = document.querySelectorAll(".train-buttons button");
  buttons.forEach((b) => { b.disabled = true; });
  try {
    const options = { method };
    if (body !== undefined) {
      options.headers = { "content-type": "application/json" };
      options.body = JSON.stringify(body);
    }
    const r = await fetchJson(`${trainPath()}${suffix}`, options);
    if (!r.ok) {
      trainSays("error", r.body && r.body.error ? r.body.error.message : `the server answered ${r.status}`);
      return null;
    }
    return r.body;
  } catch (err) {
    trainSays("error", `could not reach the service: ${err.message}`);
    return null;
  } finally {
    buttons.forEach((b) => { b.disabled = false; });
  }
}

async function trainStatus() {
  const r = await fetchJson(trainPath());
  if (r.ok) {
    showCounts(r.body);
    if (r.body.last_retrain) showRoc(r.body.last_retrain.roc_png);
    else $("#train-roc").hidden = true;
  } else {
    $("#train-counts").textContent = r.body && r.body.error ? r.body.error.message : `error ${r.status}`;
  }
}

async function trainSample(label) {
  const reply = await trainCall("POST", "/samples", { label });
  if (!reply) return;
  showCounts(reply.status);
  trainSays("sampled", `${label}: frame #${reply.frame_seq}, ${reply.added.pixels} px`);
}

async function trainRetrain() {
  trainSays("pending", "retraining…");
  const reply = await trainCall("POST", "/retrain", { merge: $("#train-merge").checked, save: $("#train-save").checked });
  if (!reply) return;
  const c = reply.retrain.chosen;
  const saved = reply.retrain.saved ? ` · saved ${reply.retrain.saved.model}` : "";
  trainSays("done", `in use: smoothing ${c.passes}, p(fg) ${fmt(c.prior_fg, 3)} · TPR ${fmt(c.tpr, 3)} FPR ${fmt(c.fpr, 3)} F1 ${fmt(c.f1, 3)} (held out)${saved}`);
  showRoc(reply.retrain.roc_png);
}

$("#train-fg").addEventListener("click", () => trainSample("foreground"));
$("#train-bg").addEventListener("click", () => trainSample("background"));
$("#train-retrain").addEventListener("click", trainRetrain);
$("#train-reset").addEventListener("click", async () => {
  const status = await trainCall("DELETE", "/samples");
  if (status) { showCounts(status); trainSays("idle", "samples cleared"); }
});
$("#train-camera").addEventListener("change", trainStatus);
$("#train-class").addEventListener("change", trainStatus);

// ---------------------------------------------------------------- shapes in 3-D

const SHAPE_POLL_MS = 1500;
const SHAPES_SHOWN = 4;          // voxel models drawn side by side at most

// The occupancy bits of /v1/objects/{id}/shape: voxel (i, j, k) has flat index
// n = (k·ny + j)·nx + i and is set when bit n % 8 of byte n / 8 is (docs/ARCHITECTURE.md).
function occupancy(voxels) {
  const bytes = atob(voxels.occupancy);
  const [nx, ny] = voxels.dims;
  return (i, j, k) => {
    const n = (k * ny + j) * nx + i;
    return (bytes.charCodeAt(n >> 3) >> (n & 7)) & 1;
  };
}

// One voxel model in an oblique view from the robot's side and above: far voxels first,
// so nearer ones cover them; the top of each drawn lighter than its front.
function drawVoxelModel(ctx, cx, cy, size, reply, colour) {
  const v = reply.voxels;
  const [nx, ny, nz] = v.dims;
  const set = occupancy(v);
  const cell = Math.max(1, Math.floor(size / (Math.max(nx, ny, nz) * 1.6)));
  const depth = 0.5 * cell;      // how far up the screen a voxel one step farther sits
  const ox = cx - (nx * cell) / 2 - (ny * depth) / 2, oy = cy + (nz * cell) / 2 - (ny * depth) / 4;
  let drawn = 0;
  for (let j = ny - 1; j >= 0; j--) {
    for (let k = 0; k < nz; k++) {
      for (let i = 0; i < nx; i++) {
        if (!set(i, j, k)) continue;
        const x = ox + i * cell + j * depth, y = oy - k * cell - j * depth / 2;
        ctx.fillStyle = colour;
        ctx.fillRect(x, y - cell, cell, cell);
        if (!set(i, j, k + 1)) {
          ctx.fillStyle = "rgba(255,255,255,0.35)";
          ctx.fillRect(x, y - cell, cell, Math.max(1, cell / 3));
        }
        drawn++;
      }
    }
  }
  return drawn;
}

async function shapeLoop() {
  const canvas = $("#shape-view");
  const ctx = canvas.getContext("2d");
  for (;;) {
    const objects = (latestMoment ? latestMoment.objects : [])
      .filter((o) => o.presence !== "imagined").slice(0, SHAPES_SHOWN);
    const replies = await Promise.all(objects.map(async (o) => {
      try {
        const r = await fetchJson(`/v1/objects/${o.id}/shape`);
        return r.ok ? { object: o, reply: r.body } : null;
      } catch (_) { return null; }
    }));
    ctx.fillStyle = "#15191d";
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    const shown = replies.filter(Boolean);
    const tile = canvas.width / SHAPES_SHOWN;
    ctx.font = "11px DejaVu Sans Mono, monospace";
    shown.forEach(({ object, reply }, n) => {
      const cx = tile * (n + 0.5);
      drawVoxelModel(ctx, cx, canvas.height / 2 - 8, tile, reply, hex(object.mean_colour));
      ctx.fillStyle = COLOURS.text;
      ctx.textAlign = "center";
      ctx.fillText(`${object.id} ${reply.shape} ${fmt(reply.shape_confidence)}`, cx, canvas.height - 22);
      ctx.fillStyle = COLOURS.dim;
      const cm = reply.extent_m.map((e) => (100 * e).toFixed(1)).join("×");
      ctx.fillText(`${cm} cm · ${fmt(reply.volume_m3 * 1e6, 0)} cm³ · ${reply.views} views`, cx, canvas.height - 8);
      ctx.textAlign = "left";
    });
    if (!shown.length) {
      ctx.fillStyle = COLOURS.dim;
      ctx.fillText("no voxel model yet: objects need a clear view while they stand still", 12, canvas.height / 2);
    }
    canvas.dataset.models = String(shown.length);
    await sleep(SHAPE_POLL_MS);
  }
}

// ---------------------------------------------------------------- calibrate
// Live calibration (/v1/calibration/live): the coverage bars are ROS camera_calibration's
// x, y, size and skew; a build without the opencv feature says so in the status (its
// POSTs answer 501), said here.

const CALIBRATE_POLL_MS = 500;

function calibrateSays(state, message) {
  const result = $("#calibrate-result");
  result.dataset.state = state;
  result.textContent = message;
}

function showCoverage(status) {
  const body = $("#calibrate-coverage tbody");
  body.replaceChildren();
  for (const p of status.coverage.parameters) {
    const row = document.createElement("tr");
    row.append(text("td", p.name));
    const cell = text("td", undefined, "bar");
    const bar = document.createElement("div");
    bar.style.width = `${Math.round(100 * p.progress)}%`;
    if (p.progress >= 1) bar.className = "full";
    cell.append(bar);
    row.append(cell, text("td", fmt(p.progress, 2)));
    body.append(row);
  }
  const ready = status.coverage.ready ? "ready to calibrate" : "not enough coverage yet";
  $("#calibrate-views").textContent =
    `${status.state} · ${status.coverage.views} views kept of ${status.pairs_seen} pairs · ${ready}` +
    (status.last_look ? ` · last: ${status.last_look}` : "");
  const panel = $("#calibrate-panel");
  panel.dataset.state = status.state;
  panel.dataset.views = String(status.coverage.views);
  panel.dataset.ready = String(status.coverage.ready);
  if (status.error) calibrateSays("error", status.error);
  else if (status.committed && status.state === "committed") {
    const c = status.committed;
    calibrateSays("done", `in use: ${c.pairs} pairs, rms ${fmt(c.rms_px, 3)} px, fx ${fmt(c.fx, 1)}, baseline ${fmt(1000 * c.baseline_m, 1)} mm · ${status.rig}`);
  }
}

async function calibrateCall(method, body) {
  const options = { method };
  if (body) {
    options.headers = { "content-type": "application/json" };
    options.body = JSON.stringify(body);
  }
  try {
    const r = await fetchJson("/v1/calibration/live", options);
    if (!r.ok) {
      calibrateSays("error", r.body && r.body.error ? r.body.error.message : `the server answered ${r.status}`);
      $("#calibrate-panel").dataset.available = String(r.status !== 501);
      return null;
    }
    $("#calibrate-panel").dataset.available = String(r.body.available);
    if (!r.body.available) {
      calibrateSays("error", r.body.unavailable);
      return null;
    }
    showCoverage(r.body);
    return r.body;
  } catch (err) {
    calibrateSays("error", `could not reach the service: ${err.message}`);
    return null;
  }
}

$("#calibrate-start").addEventListener("click", async () => {
  const square = Number($("#calibrate-square").value);
  const status = await calibrateCall("POST", { action: "start", board: $("#calibrate-board").value, square_mm: square });
  if (status) calibrateSays("pending", "collecting: move the board through both views");
});
$("#calibrate-stop").addEventListener("click", () => calibrateCall("POST", { action: "stop" }));
$("#calibrate-commit").addEventListener("click", async () => {
  calibrateSays("pending", "calibrating…");
  await calibrateCall("POST", { action: "commit" });
});

async function calibrateLoop() {
  for (;;) {
    const status = await calibrateCall("GET");
    // Without the feature there is nothing to follow: the message stays.
    if (status === null && $("#calibrate-panel").dataset.available === "false") return;
    await sleep(CALIBRATE_POLL_MS);
  }
}

trainStatus();
calibrateLoop();
shapeLoop();
cameraLoop("left");
cameraLoop("right");
stateLoop();
eventLoop();
