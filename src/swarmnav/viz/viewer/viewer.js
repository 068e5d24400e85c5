/*
 * The replay: playback state, the controls and the keys, and the drawing loop.
 *
 * Playback runs on simulated time: at speed 1 one second of the run takes one second. The
 * frame shown is the last one recorded at or before that time, rounded down to a multiple of
 * "every" (draw every N-th frame); stepping moves by "every" frames. A frame is drawn only
 * when something changed, at most once per animation frame of the browser.
 *
 * window.swarmnavViewer is the page's handle for scripts and tests: the run, the scene, the
 * state, what was drawn last (drawn.frame, drawn.count) and the same actions as the controls.
 */
(function (sn) {
  "use strict";

  const $ = (id) => document.getElementById(id);

  /** A metric as text: numbers to four significant digits, text as it is. */
  function shown(value) {
    if (typeof value === "number" && !Number.isInteger(value)) {
      return String(Number(value.toPrecision(4)));
    }
    return typeof value === "string" ? value : JSON.stringify(value);
  }

  function start() {
    const run = sn.loadRun();
    const meta = run.meta;
    const scene = new sn.Scene($("sn-scene"), run);
    const chart = new sn.Chart($("sn-chart"), run);
    const state = { frame: 0, time: run.time[0], playing: false, speed: 1, every: 1, follow: -1 };
    const drawn = { frame: -1, count: 0, ms: 0 };
    const rate = { since: performance.now(), draws: 0, fps: 0 };
    let pending = false;
    let last = null;

    // -- the controls ------------------------------------------------------------------
    $("sn-title").textContent = `${meta.name} [${meta.method}]: ${meta.n_robots} robots`;
    $("sn-scrub").max = String(run.frames - 1);
    meta.groups.forEach((g, k) => {
      const opt = document.createElement("option");
      opt.value = String(k);
      opt.textContent = g.name;
      $("sn-follow").appendChild(opt);
    });
    $("sn-legend").innerHTML =
      meta.groups
        .map((g) => `<span><i style="background:${g.colour}"></i>${sn.escape(g.name)} (${g.count})</span>`)
        .join("") +
      "<br>" +
      chart.legendHtml();
    $("sn-summary").innerHTML = Object.entries(meta.summary)
      .map(([k, v]) => `<tr><td>${sn.escape(k)}</td><td>${sn.escape(shown(v))}</td></tr>`)
      .join("");

    function snap(frame) {
      const f = Math.min(Math.max(Math.round(frame), 0), run.frames - 1);
      return f === run.frames - 1 ? f : f - (f % state.every);
    }

    function setFrame(frame) {
      state.frame = snap(frame);
      state.time = run.time[state.frame];
      requestDraw();
    }

    function step(direction) {
      pause();
      setFrame(state.frame + direction * state.every);
    }

    function play() {
      if (state.frame >= run.frames - 1) {
        setFrame(0);
      }
      state.playing = true;
      last = null;
      $("sn-play").innerHTML = "&#10074;&#10074; pause";
      requestDraw();
    }

    function pause() {
      state.playing = false;
      $("sn-play").innerHTML = "&#9654; play";
    }

    function setLayer(name, on) {
      scene.layers[name] = Boolean(on);
      const box = document.querySelector(`#sn-layers input[data-layer="${name}"]`);
      if (box) {
        box.checked = Boolean(on);
      }
      requestDraw();
    }

    function setView(view) {
      Object.assign(scene.view, view);
      requestDraw();
    }

    function fit() {
      scene.fit();
      requestDraw();
    }

    $("sn-play").addEventListener("click", () => (state.playing ? pause() : play()));
    $("sn-back").addEventListener("click", () => step(-1));
    $("sn-forward").addEventListener("click", () => step(1));
    $("sn-fit").addEventListener("click", fit);
    $("sn-scrub").addEventListener("input", (e) => {
      pause();
      setFrame(Number(e.target.value));
    });
    $("sn-speed").addEventListener("change", (e) => {
      state.speed = Number(e.target.value);
    });
    $("sn-every").addEventListener("change", (e) => {
      state.every = Math.max(1, Math.floor(Number(e.target.value)) || 1);
      e.target.value = String(state.every);
      setFrame(state.frame);
    });
    $("sn-follow").addEventListener("change", (e) => {
      state.follow = Number(e.target.value);
      requestDraw();
    });
    for (const box of document.querySelectorAll("#sn-layers input[data-layer]")) {
      box.addEventListener("change", () => setLayer(box.dataset.layer, box.checked));
    }

    // Pan by dragging, zoom with the wheel (around the pointer).
    const canvas = scene.canvas;
    let drag = null;
    canvas.addEventListener("pointerdown", (e) => {
      drag = { x: e.clientX, y: e.clientY };
      canvas.setPointerCapture(e.pointerId);
      canvas.style.cursor = "grabbing";
    });
    canvas.addEventListener("pointermove", (e) => {
      if (!drag) {
        return;
      }
      if (state.follow >= 0) {
        state.follow = -1;
        $("sn-follow").value = "-1";
      }
      scene.pan((e.clientX - drag.x) * scene.dpr, (e.clientY - drag.y) * scene.dpr);
      drag = { x: e.clientX, y: e.clientY };
      requestDraw();
    });
    const endDrag = () => {
      drag = null;
      canvas.style.cursor = "grab";
    };
    canvas.addEventListener("pointerup", endDrag);
    canvas.addEventListener("pointercancel", endDrag);
    canvas.addEventListener(
      "wheel",
      (e) => {
        e.preventDefault();
        const rect = canvas.getBoundingClientRect();
        const px = (e.clientX - rect.left) * scene.dpr;
        const py = (e.clientY - rect.top) * scene.dpr;
        scene.zoom(Math.exp(-e.deltaY * 0.0015), px, py);
        requestDraw();
      },
      { passive: false }
    );
    $("sn-chart").addEventListener("click", (e) => {
      const rect = e.target.getBoundingClientRect();
      pause();
      setFrame(sn.frameAt(run, chart.timeAt(e.clientX - rect.left)));
    });
    document.addEventListener("keydown", (e) => {
      if (e.target instanceof HTMLInputElement || e.target instanceof HTMLSelectElement) {
        return;
      }
      const c = scene.canvas;
      const keys = {
        " ": () => (state.playing ? pause() : play()),
        ArrowLeft: () => step(-1),
        ArrowRight: () => step(1),
        Home: () => setFrame(0),
        End: () => setFrame(run.frames - 1),
        "+": () => scene.zoom(1.25, c.width / 2, c.height / 2),
        "=": () => scene.zoom(1.25, c.width / 2, c.height / 2),
        "-": () => scene.zoom(0.8, c.width / 2, c.height / 2),
        f: () => scene.fit(),
      };
      const action = keys[e.key];
      if (action) {
        e.preventDefault();
        action();
        requestDraw();
      }
    });

    // -- drawing -----------------------------------------------------------------------
    function requestDraw() {
      if (!pending) {
        pending = true;
        requestAnimationFrame(tick);
      }
    }

    function tick(now) {
      pending = false;
      if (state.playing) {
        if (last !== null) {
          state.time += ((now - last) / 1000) * state.speed;
        }
        last = now;
        const end = run.time[run.frames - 1];
        if (state.time >= end) {
          state.time = end;
          pause();
        }
        state.frame = snap(sn.frameAt(run, state.time));
      }
      draw();
      if (state.playing) {
        requestDraw();
      }
    }

    function draw() {
      const t0 = performance.now();
      if (state.follow >= 0) {
        const e = sn.ellipse(run, state.frame, state.follow);
        scene.view.cx = e[0];
        scene.view.cy = e[1];
      }
      scene.draw(state.frame);
      chart.draw(state.time);
      $("sn-scrub").value = String(state.frame);
      const now = performance.now();
      drawn.ms = now - t0;
      if (drawn.frame !== state.frame) {
        rate.draws++;
      }
      if (now - rate.since >= 1000) {
        rate.fps = (rate.draws * 1000) / (now - rate.since);
        rate.since = now;
        rate.draws = 0;
      }
      drawn.frame = state.frame;
      drawn.count++;
      const f = state.frame;
      $("sn-status").textContent =
        `step ${run.steps[f]} of ${run.steps[run.frames - 1]} · t = ${run.time[f].toFixed(2)} s · ` +
        `frame ${f + 1}/${run.frames}` +
        (state.playing ? ` · ${rate.fps.toFixed(0)} frames/s` : "");
    }

    function resized() {
      scene.resize();
      chart.resize();
      requestDraw();
    }

    scene.onImage = requestDraw;
    scene.resize();
    chart.resize();
    scene.fit();
    new ResizeObserver(resized).observe($("sn-scene-box"));
    window.addEventListener("resize", resized);

    window.swarmnavViewer = {
      run: run,
      scene: scene,
      chart: chart,
      state: state,
      drawn: drawn,
      rate: rate,
      setFrame: setFrame,
      step: step,
      play: play,
      pause: pause,
      setLayer: setLayer,
      setView: setView,
      fit: fit,
      /** Draw now, without waiting for the browser's next animation frame. */
      drawNow: draw,
      worldToCanvas: (x, y) => scene.worldToCanvas(x, y),
    };
    requestDraw();
  }

  try {
    start();
  } catch (err) {
    document.body.insertAdjacentHTML(
      "afterbegin",
      `<p style="color:#b00;padding:1em">This replay cannot be shown: ${sn.escape(err.message)}</p>`
    );
    throw err;
  }
})((window.swarmnav = window.swarmnav || {}));
