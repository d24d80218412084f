// Time plots (uPlot): eps and delta per follower, depth and speed per vehicle. Each keeps
// at most MAX_POINTS samples, one per SAMPLE_EVERY s of the source's clock at most, so a
// one-hour run keeps the page's memory bounded.
"use strict";
const MedusaPlots = (() => {
  const MAX_POINTS = 3000, SAMPLE_EVERY = 0.5;
  const SPECS = [
    { id: "plot-eps", title: "eps [m]", of: st => st.formations.map(f => [f.follower, f.eps]) },
    { id: "plot-delta", title: "delta [m]", of: st => st.formations.map(f => [f.follower, f.delta]) },
    { id: "plot-depth", title: "depth [m]", of: st => st.vehicles.map(v => [v.sysid, v.depth]) },
    { id: "plot-speed", title: "speed [m/s]", of: st => st.vehicles.map(v => [v.sysid, v.speed]) },
  ];
  const plots = {};  // id -> {u, key (the series' ids and colours), data}
  let lastT = -Infinity;

  function make(spec, ids, color, key) {
    const el = document.getElementById(spec.id);
    el.innerHTML = "";
    const head = document.createElement("div");
    head.className = "title";
    head.innerHTML = `${spec.title} <button class="png" data-target="${spec.id}">PNG</button>`;
    el.appendChild(head);
    const opts = {
      width: Math.max(200, el.clientWidth - 4), height: 150,
      series: [{}, ...ids.map(id => ({ label: String(id), stroke: color[id] || "#888", width: 1.5, points: { show: false } }))],
      axes: [{}, { size: 50 }], legend: { show: true }, cursor: { show: false },
    };
    const data = [[], ...ids.map(() => [])];
    return { u: new uPlot(opts, data, el), key, data };
  }

  function reset() {
    lastT = -Infinity;
    for (const k in plots) { plots[k].data.forEach(a => { a.length = 0; }); plots[k].u.setData(plots[k].data); }
  }

  function add(st) {
    if (st.t === null || st.t - lastT < SAMPLE_EVERY) return;
    lastT = st.t;
    const color = MedusaColors.of(st);
    for (const spec of SPECS) {
      const pairs = spec.of(st), ids = pairs.map(p => p[0]);
      const key = ids.map(id => `${id}:${color[id]}`).join();
      let p = plots[spec.id];
      if (!p || p.key !== key) p = plots[spec.id] = make(spec, ids, color, key);
      p.data[0].push(st.t);
      pairs.forEach(([, v], i) => p.data[i + 1].push(v));
      if (p.data[0].length > MAX_POINTS) p.data.forEach(a => a.splice(0, a.length - MAX_POINTS));
      p.u.setData(p.data);
    }
  }

  function canvases() { return SPECS.map(s => plots[s.id] && plots[s.id].u.ctx.canvas).filter(Boolean); }
  function canvasOf(id) { return plots[id] ? plots[id].u.ctx.canvas : null; }
  function points() { return Object.values(plots).reduce((n, p) => n + p.data[0].length, 0); }

  return { add, reset, canvases, canvasOf, points };
})();
