// The local-frame chart: a canvas with a metric grid and lat/lon labels, every vehicle
// with its heading and thinned track, the slots, each follower's estimate with its 1-sigma
// ellipse (from the covariance it sends; a circle of pos_sd without one), its position
// reconstructed on the leaders' fixes, and the last cycle's ranges: measured (solid, fading
// with age) and estimated (dashed).
// Frame: x [m] north, y [m] east of the mission origin; drawn east right, north up, one
// scale on both axes, fitted to what is shown: everything (the tracks too), or with
// fit = "fleet" the vehicles, slots and estimates only (the formation close up; the tracks
// drawn, cut at the edges).
"use strict";
const MedusaMap = (() => {

  function niceStep(span, lines) {
    const raw = span / lines, p = Math.pow(10, Math.floor(Math.log10(raw)));
    for (const m of [1, 2, 5, 10]) if (m * p >= raw) return m * p;
    return 10 * p;
  }

  // points: every [x, y] that must be in view -> {toPx(x, y), scale [px/m], bounds}
  function fit(points, w, h, pad) {
    let xmin = Infinity, xmax = -Infinity, ymin = Infinity, ymax = -Infinity;
    for (const [x, y] of points) {
      xmin = Math.min(xmin, x); xmax = Math.max(xmax, x);
      ymin = Math.min(ymin, y); ymax = Math.max(ymax, y);
    }
    if (!isFinite(xmin)) { xmin = -50; xmax = 50; ymin = -50; ymax = 50; }
    const span = Math.max(xmax - xmin, ymax - ymin, 20);
    const cx = (xmin + xmax) / 2, cy = (ymin + ymax) / 2;
    const scale = Math.min(w - 2 * pad, h - 2 * pad) / (span * 1.1);
    const toPx = (x, y) => [w / 2 + (y - cy) * scale, h / 2 - (x - cx) * scale];
    return { toPx, scale, cx, cy };
  }

  function draw(canvas, st, tracks, fitTo) {
    const ctx = canvas.getContext("2d"), w = canvas.width, h = canvas.height;
    ctx.fillStyle = "#fbfdff"; ctx.fillRect(0, 0, w, h);
    const pts = [];
    for (const v of st.vehicles) if (v.x !== null) pts.push([v.x, v.y]);
    if (fitTo !== "fleet") for (const id in tracks) for (const p of tracks[id]) pts.push(p);
    for (const f of st.formations) for (const k of ["slot", "reconstructed", "estimate"])
      if (f[k]) pts.push(f[k]);
    const view = fit(pts, w, h, 40), P = view.toPx;
    const drawn = { ellipses: [], circles: 0, measured: 0 };  // what was drawn (for tests)
    grid(ctx, view, w, h, st.origin);
    const color = MedusaColors.of(st);
    // tracks
    ctx.lineWidth = 1.2;
    for (const id in tracks) {
      const t = tracks[id];
      if (t.length < 2) continue;
      ctx.strokeStyle = color[id] || "#888"; ctx.globalAlpha = 0.55; ctx.beginPath();
      t.forEach(([x, y], i) => { const [px, py] = P(x, y); i ? ctx.lineTo(px, py) : ctx.moveTo(px, py); });
      ctx.stroke(); ctx.globalAlpha = 1;
    }
    for (const f of st.formations) {
      const c = color[f.follower] || MedusaColors.first;
      for (const r of f.ranges) {  // the last cycle's ranges, leader -> follower estimate
        const [ax, ay] = P(...r.from), [bx, by] = P(...r.to);
        ctx.setLineDash([5, 4]); ctx.strokeStyle = "#777"; ctx.beginPath();
        ctx.moveTo(ax, ay); ctx.lineTo(bx, by); ctx.stroke(); ctx.setLineDash([]);
        ctx.fillStyle = "#555"; ctx.font = "11px sans-serif";
        ctx.fillText(r.range.toFixed(1) + " m", (ax + bx) / 2 + 4, (ay + by) / 2 - 4);
      }
      for (const r of f.measured || []) {  // measured: solid, fading out at max_age
        const [ax, ay] = P(...r.from), [bx, by] = P(...r.to);
        ctx.globalAlpha = Math.max(0.15, 1 - r.age / r.max_age); ctx.strokeStyle = c;
        ctx.lineWidth = 2; ctx.beginPath(); ctx.moveTo(ax, ay); ctx.lineTo(bx, by); ctx.stroke();
        ctx.beginPath(); ctx.arc(bx, by, 2.5, 0, 2 * Math.PI); ctx.fillStyle = c; ctx.fill();
        ctx.lineWidth = 1; ctx.globalAlpha = 1; ctx.font = "11px sans-serif";
        ctx.fillText(r.range.toFixed(1) + " m", ax + 0.3 * (bx - ax) + 6, ay + 0.3 * (by - ay) + 14);
        drawn.measured += 1;
      }
      if (f.slot) {
        const [sx, sy] = P(...f.slot);
        ctx.strokeStyle = c; ctx.lineWidth = 1.5; ctx.strokeRect(sx - 6, sy - 6, 12, 12);
        ctx.fillStyle = c; ctx.font = "10px sans-serif"; ctx.fillText("slot " + f.follower, sx + 8, sy + 12);
      }
      if (f.estimate && (f.ellipse || f.pos_sd !== null)) {
        const [ex, ey] = P(...f.estimate), e = f.ellipse;
        ctx.strokeStyle = c; ctx.globalAlpha = 0.8; ctx.setLineDash([3, 3]); ctx.beginPath();
        if (e) {  // semi-axes [m], angle of a clockwise from north = screen x turned by angle - 90 deg
          ctx.ellipse(ex, ey, Math.max(2, e.a * view.scale), Math.max(1, e.b * view.scale),
                      e.angle - Math.PI / 2, 0, 2 * Math.PI);
          drawn.ellipses.push({ follower: f.follower, rx: e.a * view.scale, ry: e.b * view.scale,
                                rotation: e.angle - Math.PI / 2 });
        } else {
          ctx.arc(ex, ey, Math.max(2, f.pos_sd * view.scale), 0, 2 * Math.PI);
          drawn.circles += 1;
        }
        ctx.stroke();
        ctx.setLineDash([]); ctx.globalAlpha = 0.22; ctx.fillStyle = c; ctx.fill(); ctx.globalAlpha = 1;
      }
      if (f.reconstructed) {
        const [rx, ry] = P(...f.reconstructed);
        ctx.strokeStyle = "#6a1b9a"; ctx.lineWidth = 2; ctx.beginPath();
        ctx.moveTo(rx - 5, ry - 5); ctx.lineTo(rx + 5, ry + 5); ctx.moveTo(rx + 5, ry - 5);
        ctx.lineTo(rx - 5, ry + 5); ctx.stroke(); ctx.lineWidth = 1;
      }
    }
    for (const v of st.vehicles) {
      if (v.x === null) continue;
      const [px, py] = P(v.x, v.y), hd = v.heading === null ? 0 : v.heading;
      ctx.save(); ctx.translate(px, py); ctx.rotate(hd);  // clockwise from north = screen up
      ctx.fillStyle = color[v.sysid]; ctx.globalAlpha = v.stale ? 0.35 : 1;
      ctx.beginPath(); ctx.moveTo(0, -11); ctx.lineTo(7, 8); ctx.lineTo(0, 4); ctx.lineTo(-7, 8);
      ctx.closePath(); ctx.fill(); ctx.restore();
      ctx.fillStyle = "#111"; ctx.font = "bold 12px sans-serif";
      ctx.fillText(v.sysid + " " + v.mode, px + 10, py - 8);
    }
    scaleBar(ctx, view, w, h);
    return drawn;
  }

  function grid(ctx, view, w, h, origin) {
    const spanY = w / view.scale, spanX = h / view.scale, step = niceStep(Math.max(spanX, spanY), 8);
    ctx.strokeStyle = "#e1e6ee"; ctx.lineWidth = 1; ctx.fillStyle = "#6b7786"; ctx.font = "10px sans-serif";
    const y0 = view.cy - spanY / 2, x0 = view.cx - spanX / 2;
    for (let y = Math.ceil(y0 / step) * step; y <= y0 + spanY; y += step) {  // east lines
      const [px] = view.toPx(0, y);
      ctx.beginPath(); ctx.moveTo(px, 0); ctx.lineTo(px, h); ctx.stroke();
      ctx.fillText(`${Math.round(y)} m E`, px + 2, h - 16);
      if (origin) ctx.fillText((origin.lon0 + y / origin.m_per_deg_lon).toFixed(5) + "°", px + 2, h - 4);
    }
    for (let x = Math.ceil(x0 / step) * step; x <= x0 + spanX; x += step) {  // north lines
      const [, py] = view.toPx(x, 0);
      ctx.beginPath(); ctx.moveTo(0, py); ctx.lineTo(w, py); ctx.stroke();
      ctx.fillText(`${Math.round(x)} m N`, 2, py - 2);
      if (origin) ctx.fillText((origin.lat0 + x / origin.m_per_deg_lat).toFixed(5) + "°", 2, py + 10);
    }
  }

  function scaleBar(ctx, view, w, h) {
    const m = niceStep(120 / view.scale, 1), px = m * view.scale;
    ctx.strokeStyle = "#222"; ctx.lineWidth = 2; ctx.beginPath();
    ctx.moveTo(w - 20 - px, 20); ctx.lineTo(w - 20, 20); ctx.stroke(); ctx.lineWidth = 1;
    ctx.fillStyle = "#222"; ctx.fillText(`${m} m`, w - 20 - px, 34);
    ctx.fillText("N ↑", w - 40, 52);
  }

  return { draw };
})();
