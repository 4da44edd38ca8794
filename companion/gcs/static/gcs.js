// AeroBelief ground station page: state from /api/stream (Server-Sent Events), drawn on one canvas.
// World frame: local NED; the map shows north up and east right. Grid PNGs have row 0 at the south edge.
"use strict";

const STALE_AFTER_MS = 3000; // telemetry older than this marks the link stale
const CONFIRM_MS = 4000; // second click within this confirms a command that ends the search
const CONFIRM = new Set(["abort", "land", "rtl"]);
const MIN_SPAN_M = 60; // smallest map extent when no grid is known yet
const MAX_EVENTS_SHOWN = 60;

const gcs = {
  state: { latest: {}, trajectory: [], events: [], command_phases: {}, commands_enabled: false },
  poseCount: 0,
  lastPose: null,
  layers: { belief: null, coverage: null },
  renders: 0,
  lastPoseAt: 0,
};
window.gcs = gcs;

const $ = (id) => document.getElementById(id);
const fmt = (v, d = 1) => (v === null || v === undefined || Number.isNaN(v) ? "-" : Number(v).toFixed(d));

// ------------------------------------------------------------------ grid layers

function heat(v) {
  // dark red -> orange -> yellow with rising value
  const t = v / 255;
  return [Math.round(120 + 135 * Math.min(1, t * 1.6)), Math.round(255 * Math.max(0, t - 0.35) * 1.5), 30,
          Math.round(40 + 190 * t)];
}
function teal(v) {
  return [47, 143, 131, Math.round(110 * (v / 255))];
}

function decodeGrid(grid, palette, slot) {
  const img = new Image();
  img.onload = () => {
    const c = document.createElement("canvas");
    c.width = grid.cols;
    c.height = grid.rows;
    const ctx = c.getContext("2d");
    ctx.drawImage(img, 0, 0);
    const data = ctx.getImageData(0, 0, c.width, c.height);
    const px = data.data;
    for (let i = 0; i < px.length; i += 4) {
      const v = px[i];
      const [r, g, b, a] = v === 0 ? [0, 0, 0, 0] : palette(v);
      px[i] = r; px[i + 1] = g; px[i + 2] = b; px[i + 3] = a;
    }
    ctx.putImageData(data, 0, 0);
    gcs.layers[slot] = { canvas: c, grid };
    schedule();
  };
  img.src = "data:image/png;base64," + grid.data_b64;
}

// ------------------------------------------------------------------ map

function bounds() {
  const L = gcs.state.latest;
  const g = (L["state/belief"] && L["state/belief"].fused) || (L["state/coverage"] && L["state/coverage"].coverage);
  if (g) {
    return { n0: g.origin_north_m, e0: g.origin_east_m, span: Math.max(g.rows, g.cols) * g.resolution_m };
  }
  const pts = gcs.state.trajectory.slice();
  if (gcs.lastPose) pts.push([gcs.lastPose.north_m, gcs.lastPose.east_m]);
  if (!pts.length) return { n0: -MIN_SPAN_M / 2, e0: -MIN_SPAN_M / 2, span: MIN_SPAN_M };
  let nMin = Infinity, nMax = -Infinity, eMin = Infinity, eMax = -Infinity;
  for (const [n, e] of pts) {
    nMin = Math.min(nMin, n); nMax = Math.max(nMax, n); eMin = Math.min(eMin, e); eMax = Math.max(eMax, e);
  }
  const span = Math.max(MIN_SPAN_M, nMax - nMin + 20, eMax - eMin + 20);
  return { n0: (nMin + nMax) / 2 - span / 2, e0: (eMin + eMax) / 2 - span / 2, span };
}

function render() {
  scheduled = false;
  const canvas = $("map");
  const ctx = canvas.getContext("2d");
  const W = canvas.width, H = canvas.height;
  const b = bounds();
  const k = Math.min(W, H) / b.span; // pixels per metre
  const X = (e) => (e - b.e0) * k;
  const Y = (n) => H - (n - b.n0) * k;
  ctx.clearRect(0, 0, W, H);
  ctx.imageSmoothingEnabled = false;

  // metre grid
  const stepM = Math.pow(10, Math.floor(Math.log10(b.span / 4)));
  ctx.strokeStyle = "#1f2731";
  ctx.lineWidth = 1;
  ctx.beginPath();
  for (let n = Math.ceil(b.n0 / stepM) * stepM; n < b.n0 + b.span; n += stepM) { ctx.moveTo(0, Y(n)); ctx.lineTo(W, Y(n)); }
  for (let e = Math.ceil(b.e0 / stepM) * stepM; e < b.e0 + b.span; e += stepM) { ctx.moveTo(X(e), 0); ctx.lineTo(X(e), H); }
  ctx.stroke();

  for (const slot of ["coverage", "belief"]) {
    const layer = gcs.layers[slot];
    if (!layer) continue;
    const g = layer.grid;
    ctx.save();
    ctx.translate(X(g.origin_east_m), Y(g.origin_north_m));
    ctx.scale(k * g.resolution_m, -k * g.resolution_m);
    ctx.drawImage(layer.canvas, 0, 0);
    ctx.restore();
  }

  // trajectory
  const traj = gcs.state.trajectory;
  if (traj.length > 1) {
    ctx.strokeStyle = "#e8eef5";
    ctx.lineWidth = 2;
    ctx.beginPath();
    traj.forEach(([n, e], i) => (i ? ctx.lineTo(X(e), Y(n)) : ctx.moveTo(X(e), Y(n))));
    ctx.stroke();
    ctx.fillStyle = "#8a96a3";
    ctx.fillRect(X(traj[0][1]) - 4, Y(traj[0][0]) - 4, 8, 8);
  }

  const belief = gcs.state.latest["state/belief"];
  if (belief) {
    ctx.strokeStyle = "#ffb020";
    ctx.fillStyle = "#ffb020";
    ctx.lineWidth = 2;
    ctx.font = "11px monospace";
    for (const h of belief.hotspots) {
      ctx.beginPath();
      ctx.arc(X(h.east_m), Y(h.north_m), 5 + 12 * Math.min(1, h.score), 0, 2 * Math.PI);
      ctx.stroke();
      ctx.fillText(h.score.toFixed(2), X(h.east_m) + 8, Y(h.north_m) - 8);
    }
  }
  const pose = gcs.lastPose;
  if (belief && belief.committed && pose) {
    const c = belief.committed;
    ctx.strokeStyle = "#4fb3d9";
    ctx.setLineDash([6, 5]);
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(X(pose.east_m), Y(pose.north_m));
    ctx.lineTo(X(c.east_m), Y(c.north_m));
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.strokeRect(X(c.east_m) - 7, Y(c.north_m) - 7, 14, 14);
  }
  if (pose) {
    ctx.save();
    ctx.translate(X(pose.east_m), Y(pose.north_m));
    ctx.rotate((pose.yaw_deg * Math.PI) / 180); // clockwise from north = clockwise on screen
    ctx.fillStyle = "#4fb3d9";
    ctx.strokeStyle = "#0b0e12";
    ctx.beginPath();
    ctx.moveTo(0, -12); ctx.lineTo(8, 9); ctx.lineTo(0, 4); ctx.lineTo(-8, 9); ctx.closePath();
    ctx.fill(); ctx.stroke();
    ctx.restore();
  }
  // scale bar
  ctx.fillStyle = "#8a96a3";
  ctx.fillRect(12, H - 16, stepM * k, 3);
  ctx.font = "11px monospace";
  ctx.fillText(`${stepM} m`, 12, H - 22);
  ctx.fillText("N\u2191", W - 28, 18);
  gcs.renders += 1;
}

let scheduled = false;
function schedule() {
  if (!scheduled) {
    scheduled = true;
    setTimeout(render, 30);
  }
}

// ------------------------------------------------------------------ panels

function setBadge(id, text, cls) {
  const el = $(id);
  el.textContent = text;
  el.className = "badge " + (cls || "");
}

function showPose(p) {
  gcs.lastPose = p;
  gcs.poseCount += 1;
  gcs.lastPoseAt = Date.now();
  $("pose-north").textContent = fmt(p.north_m, 2);
  $("pose-east").textContent = fmt(p.east_m, 2);
  $("pose-alt").textContent = fmt(p.altitude_agl_m, 1);
  $("pose-yaw").textContent = fmt(p.yaw_deg, 0);
  $("pose-mode").textContent = `${p.flight_mode}${p.armed ? "" : " (disarmed)"}`;
}

function showMission(m) {
  $("m-phase").textContent = m.phase;
  $("m-step").textContent = m.max_steps ? `${m.step} / ${m.max_steps}` : `${m.step}`;
  $("m-action").textContent = m.action || "-";
  $("m-reason").textContent = m.reason || "-";
  $("m-termination").textContent = m.termination || "-";
  setBadge("phase-badge", m.phase, m.phase === "searching" ? "ok" : "warn");
  updateButtons();
}

function showViews(v) {
  for (const t of v.views) {
    const img = $("view-" + t.name);
    if (img) img.src = "data:image/jpeg;base64," + t.jpeg_b64;
  }
}

function showBattery(b) {
  $("battery-bar").style.width = `${b.remaining_percent}%`;
  $("battery-bar").style.background = b.remaining_percent < 25 ? "var(--bad)" : "var(--ok)";
  $("battery-text").textContent = `${fmt(b.remaining_percent, 0)} %` + (b.voltage_v ? ` \u00b7 ${fmt(b.voltage_v, 2)} V` : "");
}

function showLink(l) {
  $("link-text").textContent = `queue ${l.queue_depth} \u00b7 dropped ${l.telemetry_dropped_total} \u00b7 ` +
    `events pending ${l.events_pending} \u00b7 reconnects ${l.reconnects_total} \u00b7 up ${fmt(l.uptime_s, 0)} s`;
}

const SAFETY_KINDS = new Set(["failsafe", "stop", "override", "recovery", "planner_stall", "command"]);
function addEvent(ev, prepend = true) {
  const li = document.createElement("li");
  const t = new Date(ev.timestamp_us / 1000).toLocaleTimeString();
  const data = JSON.stringify(ev.data);
  li.textContent = `${t} [${ev.step ?? "-"}] ${ev.kind} ${data.length > 140 ? data.slice(0, 140) + "\u2026" : data}`;
  if (SAFETY_KINDS.has(ev.kind)) li.className = "safety";
  const list = $("events");
  if (prepend) list.prepend(li); else list.append(li);
  while (list.children.length > MAX_EVENTS_SHOWN) list.lastChild.remove();
}

function apply(leaf, p, point) {
  const L = gcs.state.latest;
  if (leaf !== "events") L[leaf] = p;
  switch (leaf) {
    case "telemetry/pose":
      showPose(p);
      if (point) gcs.state.trajectory.push(point);
      break;
    case "telemetry/battery": showBattery(p); break;
    case "telemetry/link": showLink(p); break;
    case "state/mission": showMission(p); break;
    case "state/belief":
      decodeGrid(p.fused, heat, "belief");
      $("m-gating").textContent = p.gating;
      break;
    case "state/coverage":
      decodeGrid(p.coverage, teal, "coverage");
      $("m-coverage").textContent = `${fmt(100 * p.covered_fraction, 1)} %`;
      break;
    case "state/views": showViews(p); break;
    case "status":
      setBadge("status-badge", p.state, p.state === "online" ? "ok" : "off");
      break;
    case "events": addEvent(p); break;
    default:
      if (leaf.endsWith("/reply")) showReply(p);
  }
  schedule();
}

// ------------------------------------------------------------------ commands

function phase() {
  const m = gcs.state.latest["state/mission"];
  return m ? m.phase : null;
}

function updateButtons() {
  const ph = phase();
  for (const btn of document.querySelectorAll("#commands button")) {
    const allowed = gcs.state.command_phases[btn.dataset.cmd] || [];
    btn.disabled = !gcs.state.commands_enabled || !allowed.includes(ph);
    btn.title = gcs.state.commands_enabled ? `allowed in: ${allowed.join(", ")}` : "this station holds no command key";
  }
}

function showReply(r) {
  const el = $("cmd-result");
  el.textContent = `${r.command}: ${r.result} \u2014 ${r.detail}`;
  el.className = "mono " + (r.accepted ? "" : "muted");
}

async function sendCommand(name) {
  $("cmd-result").textContent = `${name}: sent\u2026`;
  try {
    const res = await fetch(`/api/command/${name}`, { method: "POST", headers: { "X-AeroBelief-GCS": "1" } });
    const body = await res.json();
    if (res.ok) showReply(body);
    else $("cmd-result").textContent = `${name}: ${body.error || res.status}`;
  } catch (err) {
    $("cmd-result").textContent = `${name}: ${err}`;
  }
}

function buildButtons() {
  const box = $("commands");
  box.textContent = "";
  for (const name of gcs.state.commands || []) {
    const btn = document.createElement("button");
    btn.id = "cmd-" + name;
    btn.dataset.cmd = name;
    btn.textContent = name.toUpperCase();
    if (CONFIRM.has(name)) btn.classList.add("danger");
    let armedUntil = 0;
    btn.addEventListener("click", () => {
      if (CONFIRM.has(name) && Date.now() > armedUntil) {
        armedUntil = Date.now() + CONFIRM_MS;
        btn.classList.add("confirm");
        btn.textContent = `confirm ${name}?`;
        setTimeout(() => { btn.classList.remove("confirm"); btn.textContent = name.toUpperCase(); }, CONFIRM_MS);
        return;
      }
      armedUntil = 0;
      sendCommand(name);
    });
    box.append(btn);
  }
  updateButtons();
}

// ------------------------------------------------------------------ stream

function loadSnapshot(s) {
  gcs.state = s;
  gcs.layers = { belief: null, coverage: null };
  $("vehicle-id").textContent = s.vehicle_id;
  setBadge("broker-badge", s.broker_connected ? "broker ok" : "broker down", s.broker_connected ? "ok" : "off");
  buildButtons();
  $("events").textContent = "";
  const latest = s.latest;
  s.latest = {};
  for (const [leaf, p] of Object.entries(latest)) apply(leaf, p, null);
  s.events.slice(-MAX_EVENTS_SHOWN).forEach((ev) => addEvent(ev));
  schedule();
}

function connect() {
  const es = new EventSource("/api/stream");
  es.addEventListener("snapshot", (e) => loadSnapshot(JSON.parse(e.data)));
  es.addEventListener("update", (e) => {
    const u = JSON.parse(e.data);
    if (u.leaf === "events") gcs.state.events.push(u.payload);
    apply(u.leaf, u.payload, u.point);
  });
  es.addEventListener("gcs", (e) => {
    const ok = JSON.parse(e.data).broker_connected;
    setBadge("broker-badge", ok ? "broker ok" : "broker down", ok ? "ok" : "off");
  });
  es.onerror = () => setBadge("broker-badge", "page link lost", "off");
}

setInterval(() => {
  const stale = gcs.lastPoseAt > 0 && Date.now() - gcs.lastPoseAt > STALE_AFTER_MS;
  $("stale-badge").classList.toggle("hidden", !stale);
}, 1000);

connect();
schedule();
