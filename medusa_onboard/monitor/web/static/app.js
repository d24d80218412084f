// The page: one WebSocket to the ground station (/ws), a "state" message at <= 10 Hz drawn
// into the map, the tables and the plots; commands confirmed in a dialog (set d asks for d)
// and sent to the server, which signs them (the terminal monitor's path); a replay's time
// slider; PNG export of any view. window.medusa holds what the page shows (for tests).
"use strict";
(() => {
  const $ = id => document.getElementById(id);
  const MAX_LOG = 500;
  const page = { hello: null, state: null, tracks: {}, trackMax: 3600, states: 0, errors: [], results: [] };
  window.medusa = page;
  let ws, dragging = false, pending = null;

  const fmt = (v, d) => (v === null || v === undefined ? "-" : Number(v).toFixed(d));
  const esc = s => String(s).replace(/[&<>"]/g, c => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" }[c]));
  const hms = t => new Date(t * 1000).toISOString().substr(11, 8);

  function connect() {
    ws = new WebSocket(`ws://${location.host}/ws`);
    ws.onmessage = ev => on(JSON.parse(ev.data));
    ws.onclose = () => { $("source").textContent = "disconnected: reconnecting..."; setTimeout(connect, 1000); };
  }

  function on(m) {
    if (m.type === "hello") return onHello(m);
    if (m.type === "state") return onState(m);
    if (m.type === "command_result") return onResult(m);
    if (m.type === "error") { page.errors.push(m.text); return logLine(`error: ${m.text}`, "err"); }
  }

  function onHello(m) {
    page.hello = m; page.trackMax = m.track_max;
    $("source").textContent = m.source + (m.tlog ? ` | tlog ${m.tlog}` : m.replay ? "" : " | no tlog");
    $("cmdstate").textContent = m.commands_unavailable ? `commands unavailable (${m.commands_unavailable})` : "commands signed";
    $("replaybar").hidden = !m.replay;
  }

  function onState(st) {
    if (st.reset) { page.tracks = {}; MedusaPlots.reset(); $("log").innerHTML = ""; }
    for (const id in st.tracks) {
      const t = page.tracks[id] || (page.tracks[id] = []);
      for (const p of st.tracks[id]) t.push(p);
      if (t.length > page.trackMax) t.splice(0, t.length - page.trackMax);
    }
    page.state = st; page.states += 1;
    MedusaPlots.add(st);
    if (!drawPending) { drawPending = true; requestAnimationFrame(draw); }  // one per frame
    for (const e of st.log) logLine(`${hms(e.t)} [${e.sysid}] ${e.kind.padEnd(6)} ${e.text}`, e.severity <= 4 ? "warn" : "");
    const s = st.stats;
    $("stats").textContent = `${s.malformed} malformed | ${s.bad_messages} bad page messages | ${s.track_points} track points`;
    if (st.replay) replayBar(st.replay);
  }

  // The vehicle table: rows built when the fleet changes, then only their cells' text is
  // updated (the command buttons stay the same elements: a click is never lost to a redraw).
  const COLS = ["sysid", "role", "mode", "armed", "x", "y", "lat", "lon", "hdg", "speed", "depth", "rate", "drop", "silent", "trust"];
  let tableIds = "", tableOff = null;
  function cells(v) {
    return [v.sysid, v.role, v.mode, v.armed ? "yes" : "no", fmt(v.x, 1), fmt(v.y, 1), fmt(v.lat, 5), fmt(v.lon, 5),
      v.heading === null ? "-" : (v.heading * 180 / Math.PI).toFixed(0), fmt(v.speed, 2), fmt(v.depth, 1), fmt(v.rate, 1),
      v.drop_rate === null ? "-" : (100 * v.drop_rate).toFixed(0) + " %", fmt(v.silent, 1) + " s", v.trust];
  }
  let drawPending = false;
  function draw() {  // the newest state, at most once per display frame
    drawPending = false;
    const st = page.state;
    page.drawn = MedusaMap.draw($("map"), st, page.tracks, $("fit").value);
    vehicles(st); formation(st);
  }

  function vehicles(st) {
    const off = page.hello && page.hello.commands_unavailable;
    const ids = st.vehicles.map(v => v.sysid).join();
    if (ids !== tableIds || off !== tableOff) {
      tableIds = ids; tableOff = off;
      const btn = (a, id, label) => `<button class="cmd" data-action="${a}" data-sysid="${id}"${off ? ` disabled title="${esc(off)}"` : ""}>${label}</button>`;
      let h = "<tr><th>id</th><th class=l>type</th><th class=l>mode</th><th>armed</th><th>N [m]</th><th>E [m]</th>" +
        "<th>lat</th><th>lon</th><th>hdg [°]</th><th>speed</th><th>depth</th><th>msg/s</th><th>drop</th><th>heard</th><th class=l>trust</th><th class=l>commands</th></tr>";
      for (const v of st.vehicles) {
        h += `<tr data-sysid="${v.sysid}">` + COLS.map(k => `<td class="${["role", "mode", "trust"].includes(k) ? "l " : ""}${k}"></td>`).join("") +
          `<td class=l>${btn("hold", v.sysid, "hold")}${btn("resume", v.sysid, "resume")}${btn("abort", v.sysid, "abort")}${btn("set_d", v.sysid, "set d")}</td></tr>`;
      }
      $("vehicles").innerHTML = h;
    }
    for (const v of st.vehicles) {
      const row = $("vehicles").querySelector(`tr[data-sysid="${v.sysid}"]`), c = cells(v);
      row.className = v.stale ? "stale" : "";
      COLS.forEach((k, i) => { const td = row.cells[i], t = String(c[i]); if (td.textContent !== t) td.textContent = t; });
      row.cells[2].className = `l mode mode-${v.mode}`;
    }
  }

  function formation(st) {
    let h = "<tr><th>follower</th><th>eps [m]</th><th>delta [m]</th><th>ranges ok</th><th>pos_sd [m]</th><th class=l>relayed mode</th><th>reconstructed N, E [m]</th></tr>";
    for (const f of st.formations) {
      h += `<tr><td>${f.follower}</td><td>${fmt(f.eps, 2)}</td><td>${fmt(f.delta, 2)}</td>` +
        `<td>${f.range_success === null ? "-" : (100 * f.range_success).toFixed(0) + " %"}</td><td>${fmt(f.pos_sd, 2)}</td>` +
        `<td class=l>${esc(f.relayed_mode || "-")}</td><td>${f.reconstructed ? f.reconstructed.map(c => c.toFixed(1)).join(", ") : "-"}</td></tr>`;
    }
    $("formation").innerHTML = h;
    $("alerts").innerHTML = st.alerts.map(a => `<li>${esc(a.text)}</li>`).join("");
  }

  function logLine(text, cls) {
    const el = $("log"), d = document.createElement("div");
    d.textContent = text; if (cls) d.className = cls;
    el.appendChild(d);
    while (el.childNodes.length > MAX_LOG) el.removeChild(el.firstChild);
    el.scrollTop = el.scrollHeight;
  }

  // ------------------------------------------------------------------ commands
  document.addEventListener("click", ev => {
    const b = ev.target.closest("button.cmd");
    if (b) return ask(b.dataset.action, Number(b.dataset.sysid));
    const p = ev.target.closest("button.png");
    if (p) return exportPng(p.dataset.target);
  });

  function ask(action, sysid) {
    const c = page.hello.commands[action];
    pending = { action, sysid, needs: c.needs_value };
    $("modal-text").textContent = `Send ${c.label} to vehicle ${sysid}?`;
    $("modal-value-row").hidden = !c.needs_value;
    $("modal-value").value = "";
    $("modal").hidden = false;
  }
  $("modal-no").onclick = () => { pending = null; $("modal").hidden = true; };
  $("modal-yes").onclick = () => {
    if (!pending) return;
    let value = null;
    if (pending.needs) {
      value = parseFloat($("modal-value").value);
      if (!(value > 0)) { $("modal-value").focus(); return; }
    }
    ws.send(JSON.stringify({ type: "command", action: pending.action, sysids: [pending.sysid], value }));
    pending = null; $("modal").hidden = true;
  };

  function onResult(m) {
    page.results.push(m);
    for (const r of m.results) {
      const t = page.state && page.state.t !== null ? hms(page.state.t) + " " : "";
      const what = `${t}[${r.sysid}] sent   ${m.label}${m.value !== null ? " " + m.value : ""}`;
      logLine(r.sent ? what : `${what} (not sent: ${r.why})`, r.sent ? "sent" : "err");
    }
  }

  // ------------------------------------------------------------------ replay
  function replayBar(r) {
    $("play").textContent = r.playing ? "pause" : "play";
    $("replaytime").textContent = `${hms(r.t)} (${(r.t - r.t0).toFixed(0)} / ${(r.t_end - r.t0).toFixed(0)} s)`;
    if (!dragging) $("slider").value = String(Math.round(1000 * (r.t - r.t0) / Math.max(1e-9, r.t_end - r.t0)));
  }
  $("slider").addEventListener("input", () => { dragging = true; });
  $("slider").addEventListener("change", () => {
    const r = page.state && page.state.replay; dragging = false;
    if (r) ws.send(JSON.stringify({ type: "seek", t: r.t0 + (r.t_end - r.t0) * Number($("slider").value) / 1000 }));
  });
  $("play").onclick = () => {
    const r = page.state && page.state.replay;
    if (r) ws.send(JSON.stringify({ type: r.playing ? "pause" : "play" }));
  };
  $("fit").onchange = () => { if (page.state) draw(); };
  $("speed").onchange = () => ws.send(JSON.stringify({ type: "speed", speed: Number($("speed").value) }));

  // ------------------------------------------------------------------ PNG export
  function download(canvas, name) {
    const a = document.createElement("a");
    a.href = canvas.toDataURL("image/png"); a.download = name;
    document.body.appendChild(a); a.click(); a.remove();
  }
  function exportPng(target) {
    const c = target === "map" ? $("map") : MedusaPlots.canvasOf(target);
    if (c) download(c, `medusa-${target}.png`);
  }
  $("png-all").onclick = () => {  // the map with the plots beside it, one image
    const map = $("map"), plots = MedusaPlots.canvases();
    const pw = plots.reduce((w, c) => Math.max(w, c.width), 0);
    const out = document.createElement("canvas");
    out.width = map.width + pw; out.height = Math.max(map.height, plots.reduce((h, c) => h + c.height, 0));
    const ctx = out.getContext("2d");
    ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, out.width, out.height); ctx.drawImage(map, 0, 0);
    let y = 0; for (const c of plots) { ctx.drawImage(c, map.width, y); y += c.height; }
    download(out, "medusa-view.png");
  };

  connect();
})();
