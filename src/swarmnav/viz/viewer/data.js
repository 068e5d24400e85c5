/*
 * The run embedded in the page: the JSON meta (script#sn-meta) and the base64 blobs
 * (script#sn-positions, #sn-params, #sn-group, #sn-radius, #sn-headings), decoded into typed
 * arrays once. The blobs are little-endian, as every browser's typed arrays are in practice.
 */
(function (sn) {
  "use strict";

  /** The bytes of a base64 blob (script#id), or null if the page has none. */
  function bytesOf(id) {
    const el = document.getElementById(id);
    if (!el) {
      return null;
    }
    const text = atob(el.textContent.trim());
    const bytes = new Uint8Array(text.length);
    for (let i = 0; i < text.length; i++) {
      bytes[i] = text.charCodeAt(i);
    }
    return bytes;
  }

  /** Everything the viewer draws from, decoded from the page. */
  sn.loadRun = function () {
    const meta = JSON.parse(document.getElementById("sn-meta").textContent);
    const n = meta.n_robots;
    const frames = meta.n_frames;
    const q = new Uint16Array(bytesOf("sn-positions").buffer);
    const params = new Float32Array(bytesOf("sn-params").buffer);
    const group = new Uint16Array(bytesOf("sn-group").buffer);
    const radius = new Float32Array(bytesOf("sn-radius").buffer);
    const headings = meta.headings ? bytesOf("sn-headings") : null;
    if (q.length !== frames * n * 2 || group.length !== n || radius.length !== n) {
      throw new Error("the page's frames do not match its meta (a truncated file?)");
    }
    const nGroups = meta.groups.length;
    // The robots of each group, so that each group is drawn in one path of its colour.
    const counts = new Int32Array(nGroups);
    for (let i = 0; i < n; i++) {
      counts[group[i]]++;
    }
    const byGroup = Array.from(counts, (c) => new Int32Array(c));
    const fill = new Int32Array(nGroups);
    for (let i = 0; i < n; i++) {
      const g = group[i];
      byGroup[g][fill[g]++] = i;
    }
    return {
      meta: meta,
      n: n,
      frames: frames,
      nGroups: nGroups,
      q: q,
      params: params,
      group: group,
      radius: radius,
      headings: headings,
      byGroup: byGroup,
      origin: meta.position_origin,
      step: meta.position_step,
      time: meta.time,
      steps: meta.steps,
    };
  };

  /** Robot i's position [x, y] in a frame. */
  sn.position = function (run, frame, i) {
    const k = (frame * run.n + i) * 2;
    return [run.origin[0] + run.q[k] * run.step[0], run.origin[1] + run.q[k + 1] * run.step[1]];
  };

  /** Group g's ellipse [x, y, theta, s, t] in a frame. */
  sn.ellipse = function (run, frame, g) {
    const k = (frame * run.nGroups + g) * 5;
    return Array.from(run.params.subarray(k, k + 5));
  };

  /** Robot i's heading (radians) in a frame; only where the page has headings. */
  sn.heading = function (run, frame, i) {
    return (run.headings[frame * run.n + i] * 2 * Math.PI) / 256;
  };

  /** The last frame at or before time t (the first frame before the run starts). */
  sn.frameAt = function (run, t) {
    const time = run.time;
    let lo = 0;
    let hi = time.length - 1;
    if (t >= time[hi]) {
      return hi;
    }
    while (lo < hi) {
      const mid = (lo + hi + 1) >> 1;
      if (time[mid] <= t) {
        lo = mid;
      } else {
        hi = mid - 1;
      }
    }
    return lo;
  };
})((window.swarmnav = window.swarmnav || {}));
