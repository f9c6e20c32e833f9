// radarnav monitor page: one card per vehicle, updated by the server's WebSocket push.
// Message format: docs/planner-state-format.md; the WebSocket messages: docs/monitor.md.
"use strict";

const MOVES = ["+x", "-x", "+y", "-y", "hover"];
const MAP_W = 430, MAP_MAX_H = 430, CURVES_W = 300, CURVES_H = 170; // canvas sizes, CSS pixels
const vehicles = new Map(); // vehicle_id -> {state, history, counters, lastSeenMs, el}
let staleS = 3.0;
let retryMs = 250;

// Test and benchmark hook: one entry per rendered state (rendered_unix_ms: Date.now() after drawing).
window.radarnavMonitor = { updates: [], snapshots: 0, vehicles };

function $(root, sel) { return root.querySelector(sel); }
function fmt(v, digits) { return v === null || v === undefined ? "–" : Number(v).toFixed(digits); }

function setBadge(el, text, cls, title) {
  el.textContent = text;
  if (el.dataset.base === undefined) el.dataset.base = el.className; // e.g. "badge hb"
  el.className = el.dataset.base + (cls ? " " + cls : "");
  if (title !== undefined) el.title = title;
}

// ---- WebSocket -------------------------------------------------------------------------------
function connect() {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  const ws = new WebSocket(proto + "//" + location.host + "/ws");
  const conn = document.getElementById("conn");
  ws.onopen = () => { retryMs = 250; setBadge(conn, "live", "ok"); };
  ws.onmessage = (ev) => {
    try { onMessage(JSON.parse(ev.data)); } catch (err) { showPageError(err); }
  };
  ws.onclose = () => {
    setBadge(conn, "disconnected – retrying", "bad");
    setTimeout(connect, retryMs);
    retryMs = Math.min(retryMs * 2, 5000);
  };
}

function showPageError(err) {
  const conn = document.getElementById("conn");
  conn.title = "last page error: " + err;
  console.error(err);
}

function onMessage(msg) {
  if (msg.type === "snapshot") {
    staleS = msg.config && msg.config.stale_s ? msg.config.stale_s : staleS;
    document.getElementById("source").textContent = msg.source || "";
    for (const [vid, v] of Object.entries(msg.vehicles)) {
      const veh = vehicle(vid);
      veh.history = v.history || [];
      veh.counters = v.counters;
      veh.state = v.state;
      veh.lastSeenMs = v.age_s === null ? null : performance.now() - 1000 * v.age_s;
      render(vid, veh);
    }
    window.radarnavMonitor.snapshots += 1;
  } else if (msg.type === "state") {
    const veh = vehicle(msg.vehicle_id);
    if (msg.restarted) veh.history = [];
    const entry = historyEntry(msg.state);
    const last = veh.history[veh.history.length - 1];
    if (last && last.step === entry.step) veh.history[veh.history.length - 1] = entry;
    else veh.history.push(entry);
    veh.state = msg.state;
    veh.counters = msg.counters;
    veh.lastSeenMs = performance.now();
    render(msg.vehicle_id, veh);
    window.radarnavMonitor.updates.push({
      vehicle_id: msg.vehicle_id, step: msg.state.step,
      time_unix_s: msg.state.time_unix_s, rendered_unix_ms: Date.now(),
    });
    if (window.radarnavMonitor.updates.length > 10000) window.radarnavMonitor.updates.splice(0, 5000);
  } else if (msg.type === "counters") {
    const veh = vehicle(msg.vehicle_id);
    veh.counters = msg.counters;
    renderCounters(veh);
  }
  renderTotals();
}

function historyEntry(s) {
  const det = s.detector || {}, tgt = s.target || {};
  return { step: s.step, pose_m: s.pose_m, entropy_nats: s.entropy_nats, planned_pd: s.planned_pd,
           statistic: det.statistic, threshold: det.threshold, p_present: tgt.p_present };
}

function vehicle(vid) {
  let veh = vehicles.get(vid);
  if (veh) return veh;
  const tpl = document.getElementById("vehicle-card");
  const el = tpl.content.firstElementChild.cloneNode(true);
  el.id = "vehicle-" + vid;
  el.dataset.vehicle = vid;
  $(el, ".vid").textContent = vid === "?" ? "(no vehicle id)" : vid;
  const main = document.getElementById("vehicles");
  // cards in vehicle-id order
  const after = [...main.querySelectorAll(".vehicle")].find((c) => c.dataset.vehicle > vid);
  main.insertBefore(el, after || null);
  document.getElementById("empty").hidden = true;
  veh = { state: null, history: [], counters: null, lastSeenMs: null, el, beliefKey: null, beliefImg: null };
  vehicles.set(vid, veh);
  return veh;
}

// ---- rendering -------------------------------------------------------------------------------
function render(vid, veh) {
  const el = veh.el, s = veh.state;
  renderCounters(veh);
  if (!s) return;
  $(el, ".step").textContent = s.step;
  $(el, ".steps").textContent = s.steps === null || s.steps === undefined ? "–" : s.steps;
  const phase = $(el, ".phase");
  const pcls = { done: "ok", aborted: "bad", failed: "bad", flying: "info", scanning: "info" }[s.phase] || "";
  setBadge(phase, s.phase || "–", pcls);
  $(el, ".mission").textContent = [s.mission, s.seed === null || s.seed === undefined ? null : "seed " + s.seed]
    .filter((x) => x !== null && x !== undefined).join(" · ");
  renderLink(veh);
  drawMap(veh);
  renderQ(el, s);
  renderDetection(el, s);
  drawCurves(veh);
}

function renderCounters(veh) {
  const c = veh.counters, el = veh.el;
  if (!c) return;
  const refused = c.bad + c.unsupported;
  setBadge($(el, ".refused"), "refused " + refused + (c.unsupported ? " (" + c.unsupported + " version)" : ""),
           refused ? "bad" : "ok", c.last_error ? "last: " + c.last_error : "no refused message");
  $(el, ".error").textContent = refused && c.last_error ? "Last refused message: " + c.last_error : "";
}

function renderTotals() {
  let refused = 0;
  const steps = [];
  for (const [vid, v] of vehicles) {
    if (v.counters) refused += v.counters.bad + v.counters.unsupported;
    if (v.state) steps.push(vid + " " + v.state.step + "/" + v.state.steps);
  }
  document.title = "radarnav monitor" + (steps.length ? " – " + steps.join(", ") : ""); // the tab shows progress
  setBadge(document.getElementById("bad-total"), "refused: " + refused, refused ? "bad" : "ok");
}

function renderLink(veh) {
  const el = veh.el, link = (veh.state && veh.state.link) || {};
  const done = veh.state && (veh.state.phase === "done" || veh.state.phase === "aborted");
  const age = veh.lastSeenMs === null ? null : (performance.now() - veh.lastSeenMs) / 1000;
  const stale = age !== null && age > staleS;
  setBadge($(el, ".age"), "state " + (age === null ? "–" : age.toFixed(1) + " s ago"),
           age === null ? "" : stale ? (done ? "warn" : "bad") : "ok",
           "no state for " + staleS + " s shows red (amber once the mission has ended)");
  const hb = link.heartbeat_age_s;
  // once the state is stale its link values are old: red in flight, grey after the mission's end
  const old = stale ? (done ? "" : "bad") : null;
  setBadge($(el, ".hb"), "heartbeat " + (hb === null || hb === undefined ? "–" : hb.toFixed(1) + " s"),
           hb === null || hb === undefined ? "" : old !== null ? old : hb > 1.5 ? "bad" : "ok");
  const mode = link.mode;
  setBadge($(el, ".mode"), "mode " + (mode || "–"), !mode ? "" : mode === "OFFBOARD" ? "ok" : "warn");
  const armed = link.armed;
  setBadge($(el, ".armed"), armed === true ? "armed" : armed === false ? "disarmed" : "armed –",
           armed === true ? "ok" : armed === false ? "warn" : "");
  const sp = link.setpoint_rate_hz;
  setBadge($(el, ".sp"), "setpoints " + (sp === null || sp === undefined ? "–" : sp.toFixed(1) + " Hz"),
           sp === null || sp === undefined ? "" : old !== null ? old : sp < 2 ? "bad" : sp < 10 ? "warn" : "ok",
           "OFFBOARD setpoint stream rate (PX4 leaves OFFBOARD below 2 Hz)");
  const acc = link.scans_accepted, rej = link.scans_rejected;
  setBadge($(el, ".scans"), "scans " + (acc === undefined || acc === null ? "–" : acc + " ok / " + rej + " rejected"),
           acc === undefined || acc === null ? "" : rej > 0 ? "warn" : "ok");
  const dropped = link.states_dropped, dEl = $(el, ".dropped");
  dEl.hidden = dropped === undefined || dropped === null;
  if (!dEl.hidden) setBadge(dEl, "states dropped " + dropped, dropped > 0 ? "warn" : "ok");
}

function renderQ(el, s) {
  const q = s.q_moves || {};
  const moves = MOVES.filter((m) => m in q);
  const vals = moves.map((m) => q[m]).filter((v) => v !== null && v !== undefined);
  // bars from just below the lowest admissible Q: the differences between moves are what decide
  const hi = Math.max(...vals), span = hi - Math.min(...vals);
  const lo = Math.min(...vals) - (span > 0 ? 0.25 * span : Math.abs(hi) || 1);
  $(el, ".move").textContent = (s.move || "–") + (s.explored ? " (ε-random)" : "");
  const box = $(el, ".qbars");
  box.textContent = "";
  if (!moves.length) { box.textContent = "no Q values (a baseline policy, an ε move or the first state)"; return; }
  for (const m of moves) {
    const v = q[m];
    const row = document.createElement("div");
    row.className = "qrow" + (m === s.move ? " chosen" : "") + (v === null || v === undefined ? " none" : "");
    const w = v === null || v === undefined ? 0 : (100 * (v - lo)) / (hi - lo);
    row.innerHTML = '<span class="lab"></span><span class="track"><span class="fill"></span></span><span class="val"></span>';
    $(row, ".lab").textContent = m;
    $(row, ".fill").style.display = "block";
    $(row, ".fill").style.width = w.toFixed(1) + "%";
    $(row, ".val").textContent = v === null || v === undefined ? "blocked" : v.toFixed(2);
    $(row, ".val").title = v === null || v === undefined ? "inadmissible (occupied, outside, pruned)"
      : "Q = " + v.toFixed(3) + (hi - v > 0 ? ", " + (hi - v).toFixed(3) + " below the best" : ", the best");
    box.appendChild(row);
  }
}

function renderDetection(el, s) {
  const d = s.detector || {}, t = s.target || {};
  const stat = d.statistic, thr = d.threshold;
  const top = Math.max(stat || 0, thr || 0) * 1.25 || 1;
  const gbar = $(el, ".gbar"), gthr = $(el, ".gthr");
  gbar.style.width = stat === null || stat === undefined ? "0" : ((100 * stat) / top).toFixed(1) + "%";
  gbar.classList.toggle("hit", d.detected === true);
  gthr.style.display = thr === null || thr === undefined ? "none" : "block";
  gthr.style.left = thr === null || thr === undefined ? "0" : ((100 * thr) / top).toFixed(1) + "%";
  const decided = d.detected === true ? '<b class="yes">target detected</b>'
    : d.detected === false ? '<b class="no">no detection</b>' : "no decision";
  $(el, ".det").innerHTML = "Λ = " + fmt(stat, 1) + " vs ξ = " + fmt(thr, 1) + " → " + decided;
  const parts = [t.p_present === null || t.p_present === undefined ? "P(present): not estimated"
    : "P(present) = " + fmt(t.p_present, 3)];
  if (t.map_m) parts.push("MAP (" + fmt(t.map_m[0], 1) + ", " + fmt(t.map_m[1], 1) + ") m" +
                          (t.std_m === null || t.std_m === undefined ? "" : " ± " + fmt(t.std_m, 2) + " m"));
  if (t.p_error !== null && t.p_error !== undefined) parts.push("P_e = " + fmt(t.p_error, 3));
  $(el, ".target-info").textContent = parts.join(" · ");
}

// ---- canvas helpers --------------------------------------------------------------------------
// A canvas of w x h CSS pixels drawn at the screen's pixel density; returns [ctx, w, h], cleared.
function prepCanvas(canvas, w, h) {
  const dpr = window.devicePixelRatio || 1;
  if (canvas.dataset.size !== w + "x" + h + "@" + dpr) {
    canvas.dataset.size = w + "x" + h + "@" + dpr;
    canvas.style.width = w + "px"; canvas.style.height = h + "px";
    canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
  }
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, w, h);
  return [ctx, w, h];
}

function niceStep(span, n) {
  const raw = span / n, p = Math.pow(10, Math.floor(Math.log10(raw)));
  for (const m of [1, 2, 5, 10]) if (m * p >= raw) return m * p;
  return 10 * p;
}

// P(occupied) from the quantised log-odds (docs/planner-state-format.md), as grey levels (gray_r,
// like the run report's figures: white free, black occupied).
function beliefImage(veh, s) {
  const b = s.belief, g = s.grid;
  const key = b.data + "|" + b.clamp + "|" + g.nx + "x" + g.ny;
  if (veh.beliefKey === key) return veh.beliefImg;
  const raw = atob(b.data);
  const img = new ImageData(g.nx, g.ny);
  for (let ix = 0; ix < g.nx; ix++) {
    for (let iy = 0; iy < g.ny; iy++) {
      let v = raw.charCodeAt(ix * g.ny + iy);
      if (v > 127) v -= 256;
      const p = 1 / (1 + Math.exp((-v * b.clamp) / 127));
      const grey = Math.round(255 * (1 - p));
      const o = 4 * ((g.ny - 1 - iy) * g.nx + ix); // x to the right, y up
      img.data[o] = grey; img.data[o + 1] = grey; img.data[o + 2] = grey; img.data[o + 3] = 255;
    }
  }
  const off = document.createElement("canvas");
  off.width = g.nx; off.height = g.ny;
  off.getContext("2d").putImageData(img, 0, 0);
  veh.beliefKey = key; veh.beliefImg = off;
  return off;
}

function trajectoryOf(veh, s) {
  const fromMsg = s.trajectory_m || [];
  const fromHist = veh.history.map((h) => h.pose_m);
  return fromHist.length > fromMsg.length ? fromHist : fromMsg;
}

function drawMap(veh) {
  const s = veh.state, canvas = $(veh.el, ".map");
  const g = s.grid, traj = trajectoryOf(veh, s);
  const m = { l: 40, r: 66, t: 8, b: 34 };
  let x0, x1, y0, y1;
  if (g) {
    x0 = g.x_min_m - g.cell_m / 2; x1 = g.x_min_m + (g.nx - 0.5) * g.cell_m;
    y0 = g.y_min_m - g.cell_m / 2; y1 = g.y_min_m + (g.ny - 0.5) * g.cell_m;
  } else {
    const pts = traj.concat([s.pose_m]);
    x0 = Math.min(...pts.map((p) => p[0])) - 1; x1 = Math.max(...pts.map((p) => p[0])) + 1;
    y0 = Math.min(...pts.map((p) => p[1])) - 1; y1 = Math.max(...pts.map((p) => p[1])) + 1;
  }
  // the canvas as tall as the area's aspect needs (200..MAP_MAX_H px): no empty band under a wide area
  const fitH = Math.round(m.t + m.b + ((MAP_W - m.l - m.r) * (y1 - y0)) / (x1 - x0));
  const [ctx, W, H] = prepCanvas(canvas, MAP_W, Math.max(200, Math.min(MAP_MAX_H, fitH)));
  const k = Math.min((W - m.l - m.r) / (x1 - x0), (H - m.t - m.b) / (y1 - y0));
  const pw = k * (x1 - x0), ph = k * (y1 - y0), px = m.l, py = m.t;
  const X = (x) => px + (x - x0) * k, Y = (y) => py + ph - (y - y0) * k;

  if (g && s.belief) {
    ctx.imageSmoothingEnabled = false;
    ctx.drawImage(beliefImage(veh, s), px, py, pw, ph);
  } else {
    ctx.fillStyle = "#eceff2"; ctx.fillRect(px, py, pw, ph);
    ctx.fillStyle = "#5c6670"; ctx.font = "12px sans-serif"; ctx.textAlign = "center";
    ctx.fillText("no per-step map in this run (steps.jsonl): trajectory only", px + pw / 2, py + 18);
  }
  ctx.strokeStyle = "#1b1f24"; ctx.lineWidth = 1; ctx.strokeRect(px + 0.5, py + 0.5, pw - 1, ph - 1);

  // axes in metres
  ctx.fillStyle = "#1b1f24"; ctx.font = "11px sans-serif";
  const st = niceStep(Math.max(x1 - x0, y1 - y0), 6);
  ctx.textAlign = "center"; ctx.textBaseline = "top";
  for (let x = Math.ceil(x0 / st) * st; x <= x1 + 1e-9; x += st) {
    ctx.fillRect(X(x), py + ph, 1, 4); ctx.fillText(+x.toFixed(2), X(x), py + ph + 5);
  }
  ctx.fillText("x [m] (north)", px + pw / 2, py + ph + 19);
  ctx.textAlign = "right"; ctx.textBaseline = "middle";
  for (let y = Math.ceil(y0 / st) * st; y <= y1 + 1e-9; y += st) {
    ctx.fillRect(px - 4, Y(y), 4, 1); ctx.fillText(+y.toFixed(2), px - 6, Y(y));
  }
  ctx.save(); ctx.translate(11, py + ph / 2); ctx.rotate(-Math.PI / 2);
  ctx.textAlign = "center"; ctx.fillText("y [m] (east)", 0, 0); ctx.restore();

  // colour scale: P(occupied), 0 white (free) .. 1 black (occupied)
  const lx = px + pw + 12, lw = 12;
  const grad = ctx.createLinearGradient(0, py + ph, 0, py);
  grad.addColorStop(0, "#ffffff"); grad.addColorStop(1, "#000000");
  ctx.fillStyle = grad; ctx.fillRect(lx, py, lw, ph);
  ctx.strokeRect(lx + 0.5, py + 0.5, lw - 1, ph - 1);
  ctx.fillStyle = "#1b1f24"; ctx.textAlign = "left";
  for (const p of [0, 0.5, 1]) ctx.fillText(p.toFixed(1), lx + lw + 3, py + ph - p * ph);
  ctx.save(); ctx.translate(lx + lw + 30, py + ph / 2); ctx.rotate(-Math.PI / 2);
  ctx.textAlign = "center"; ctx.fillText("P(occupied)", 0, 0); ctx.restore();

  ctx.save();
  ctx.beginPath(); ctx.rect(px, py, pw, ph); ctx.clip();
  // target MAP location and its 1-sigma circle
  const t = s.target || {};
  if (t.map_m) {
    ctx.strokeStyle = "#d500f9"; ctx.lineWidth = 2; ctx.setLineDash([5, 4]);
    ctx.beginPath(); ctx.arc(X(t.map_m[0]), Y(t.map_m[1]), Math.max(4, (t.std_m || 0) * k), 0, 2 * Math.PI);
    ctx.stroke(); ctx.setLineDash([]);
    ctx.beginPath(); ctx.moveTo(X(t.map_m[0]) - 5, Y(t.map_m[1])); ctx.lineTo(X(t.map_m[0]) + 5, Y(t.map_m[1]));
    ctx.moveTo(X(t.map_m[0]), Y(t.map_m[1]) - 5); ctx.lineTo(X(t.map_m[0]), Y(t.map_m[1]) + 5); ctx.stroke();
  }
  // trajectory: a dark halo under an orange line, so it reads on white and on black cells
  if (traj.length > 1) {
    for (const [col, w] of [["rgba(0,0,0,0.55)", 5], ["#ff6d00", 2.5]]) {
      ctx.strokeStyle = col; ctx.lineWidth = w; ctx.lineJoin = "round"; ctx.beginPath();
      traj.forEach((p, i) => (i ? ctx.lineTo(X(p[0]), Y(p[1])) : ctx.moveTo(X(p[0]), Y(p[1]))));
      ctx.stroke();
    }
  }
  if (traj.length) {  // start
    ctx.fillStyle = "#ff6d00"; ctx.strokeStyle = "#fff"; ctx.lineWidth = 1.5;
    ctx.fillRect(X(traj[0][0]) - 4, Y(traj[0][1]) - 4, 8, 8); ctx.strokeRect(X(traj[0][0]) - 4, Y(traj[0][1]) - 4, 8, 8);
  }
  if (s.vehicle_m) {
    ctx.strokeStyle = "#00b8d4"; ctx.lineWidth = 2.5;
    ctx.beginPath(); ctx.arc(X(s.vehicle_m[0]), Y(s.vehicle_m[1]), 9, 0, 2 * Math.PI); ctx.stroke();
  }
  ctx.fillStyle = "#ff6d00"; ctx.strokeStyle = "#fff"; ctx.lineWidth = 2;
  ctx.beginPath(); ctx.arc(X(s.pose_m[0]), Y(s.pose_m[1]), 6, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
  ctx.restore();
}

function drawCurves(veh) {
  const canvas = $(veh.el, ".curves");
  const [ctx, W, H] = prepCanvas(canvas, CURVES_W, CURVES_H);
  const m = { l: 44, r: 34, t: 16, b: 22 };
  const hist = veh.history.filter((h) => h.step !== null && h.step !== undefined);
  if (!hist.length) return;
  const s = veh.state;
  const k0 = Math.min(...hist.map((h) => h.step)), kmax = Math.max(...hist.map((h) => h.step));
  const k1 = Math.max(kmax, s.steps === null || s.steps === undefined ? kmax : s.steps - 1, k0 + 1);
  const ents = hist.map((h) => h.entropy_nats).filter((v) => v !== null && v !== undefined);
  const eMax = ents.length ? Math.max(...ents) * 1.05 || 1 : 1;
  const pw = W - m.l - m.r, ph = H - m.t - m.b;
  const X = (kk) => m.l + ((kk - k0) / (k1 - k0)) * pw;
  const YE = (e) => m.t + ph - (e / eMax) * ph, YP = (p) => m.t + ph - p * ph;
  ctx.strokeStyle = "#d5dae0"; ctx.lineWidth = 1; ctx.strokeRect(m.l + 0.5, m.t + 0.5, pw, ph);
  ctx.font = "10px sans-serif"; ctx.fillStyle = "#1565c0"; ctx.textAlign = "right"; ctx.textBaseline = "middle";
  for (const f of [0, 0.5, 1]) ctx.fillText((eMax * f).toFixed(0), m.l - 3, YE(eMax * f));
  ctx.fillStyle = "#e65100"; ctx.textAlign = "left";
  for (const f of [0, 0.5, 1]) ctx.fillText(f.toFixed(1), m.l + pw + 3, YP(f));
  ctx.fillStyle = "#1b1f24"; ctx.textAlign = "center"; ctx.textBaseline = "top";
  const st = niceStep(k1 - k0, 6);
  for (let kk = Math.ceil(k0 / st) * st; kk <= k1; kk += st) ctx.fillText(kk, X(kk), m.t + ph + 3);
  ctx.textBaseline = "alphabetic";
  ctx.textAlign = "left";
  ctx.fillStyle = "#1565c0"; ctx.fillText("H [nats]", 2, 10);
  ctx.fillStyle = "#e65100"; ctx.fillText("P_D", 64, 10);
  ctx.fillStyle = "#2e7d32"; ctx.fillText("P(present)", 94, 10);
  ctx.fillStyle = "#5c6670"; ctx.fillText("step k", W - 44, 10);
  const line = (key, Y, col) => {
    const pts = hist.filter((h) => h[key] !== null && h[key] !== undefined);
    if (!pts.length) return;
    ctx.strokeStyle = col; ctx.fillStyle = col; ctx.lineWidth = 2; ctx.beginPath();
    pts.forEach((h, i) => (i ? ctx.lineTo(X(h.step), Y(h[key])) : ctx.moveTo(X(h.step), Y(h[key]))));
    ctx.stroke();
    for (const h of pts) { ctx.beginPath(); ctx.arc(X(h.step), Y(h[key]), 2.2, 0, 2 * Math.PI); ctx.fill(); }
  };
  line("entropy_nats", YE, "#1565c0");
  line("planned_pd", YP, "#e65100");
  line("p_present", YP, "#2e7d32");
}

// staleness badges tick even when no message arrives
setInterval(() => { for (const veh of vehicles.values()) if (veh.state) renderLink(veh); }, 250);
connect();
