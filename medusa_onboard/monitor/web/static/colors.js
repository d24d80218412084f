// One colour per vehicle, the same on the chart and in every time plot: followers in the
// order the state lists them, from the follower palette; leaders from the leader palette.
"use strict";
const MedusaColors = (() => {
  const FOLLOWERS = ["#d9480f", "#8f2bd6", "#0b8f5a", "#b8860b", "#c2185b", "#455a64"];
  const LEADERS = ["#1c6fd1", "#0097a7", "#3949ab", "#5c6bc0"];

  // st: a state message -> {sysid: colour}
  function of(st) {
    const out = {};
    let f = 0, l = 0;
    for (const v of st.vehicles) {
      out[v.sysid] = v.role === "leader" ? LEADERS[l++ % LEADERS.length]
                                         : FOLLOWERS[f++ % FOLLOWERS.length];
    }
    return out;
  }

  return { of, first: FOLLOWERS[0] };
})();
