/*
 * The metrics' time series beside the scene (trajectory.npz's series_*), with a cursor at the
 * current time. Fractions are drawn on 0..1; the mean speed is divided by its largest value.
 */
(function (sn) {
  "use strict";

  const SERIES = [
    ["cohesion", "inside own ellipse", "#1b9e77"],
    ["coherence", "nearest neighbour in own group", "#d95f02"],
    ["at_goal", "in goal region", "#e7298a"],
    ["congested", "congested", "#66a61e"],
    ["mean_speed", "mean speed", "#7570b3"],
  ];
  const PAD = { left: 30, right: 8, top: 8, bottom: 20 };

  class Chart {
    constructor(canvas, run) {
      this.canvas = canvas;
      this.ctx = canvas.getContext("2d");
      this.run = run;
      const series = run.meta.series || {};
      this.time = series.time || [];
      this.tEnd = Math.max(run.time[run.time.length - 1] || 0, this.time[this.time.length - 1] || 0, 1e-9);
      this.lines = [];
      for (const [key, label, colour] of SERIES) {
        const values = series[key];
        if (!values || values.length !== this.time.length || !values.length) {
          continue;
        }
        let top = 1;
        let name = label;
        if (key === "mean_speed") {
          top = Math.max(...values.filter((v) => v !== null), 1e-12);
          name = `${label} (÷ ${top.toPrecision(3)} m/s)`;
        }
        this.lines.push({ key: key, label: name, colour: colour, values: values, top: top });
      }
    }

    resize() {
      const dpr = window.devicePixelRatio || 1;
      this.dpr = dpr;
      this.canvas.width = Math.max(1, Math.round(this.canvas.clientWidth * dpr));
      this.canvas.height = Math.max(1, Math.round(this.canvas.clientHeight * dpr));
    }

    /** The plotting box in CSS pixels: [x0, y0, width, height]. */
    box() {
      const w = this.canvas.width / this.dpr;
      const h = this.canvas.height / this.dpr;
      return [PAD.left, PAD.top, Math.max(w - PAD.left - PAD.right, 1), Math.max(h - PAD.top - PAD.bottom, 1)];
    }

    /** The time under a CSS x coordinate in the canvas. */
    timeAt(x) {
      const [x0, , bw] = this.box();
      return Math.min(Math.max((x - x0) / bw, 0), 1) * this.tEnd;
    }

    draw(t) {
      const ctx = this.ctx;
      const dpr = this.dpr;
      ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
      const w = this.canvas.width / dpr;
      const h = this.canvas.height / dpr;
      ctx.clearRect(0, 0, w, h);
      const [x0, y0, bw, bh] = this.box();
      ctx.strokeStyle = "#bbbbbb";
      ctx.lineWidth = 1;
      ctx.strokeRect(x0, y0, bw, bh);
      ctx.fillStyle = "#555555";
      ctx.font = "10px sans-serif";
      ctx.textAlign = "right";
      ctx.fillText("1", x0 - 4, y0 + 8);
      ctx.fillText("0", x0 - 4, y0 + bh);
      ctx.textAlign = "center";
      ctx.fillText("0 s", x0, y0 + bh + 14);
      ctx.fillText(`${this.tEnd.toFixed(1)} s`, x0 + bw - 12, y0 + bh + 14);
      const xOf = (time) => x0 + (time / this.tEnd) * bw;
      for (const line of this.lines) {
        ctx.beginPath();
        let started = false;
        line.values.forEach((v, k) => {
          if (v === null) {
            started = false;
            return;
          }
          const x = xOf(this.time[k]);
          const y = y0 + bh - Math.min(Math.max(v / line.top, 0), 1) * bh;
          if (started) {
            ctx.lineTo(x, y);
          } else {
            ctx.moveTo(x, y);
            started = true;
          }
        });
        ctx.strokeStyle = line.colour;
        ctx.lineWidth = 1.5;
        ctx.stroke();
      }
      // The cursor at the current time.
      ctx.beginPath();
      ctx.moveTo(xOf(t), y0);
      ctx.lineTo(xOf(t), y0 + bh);
      ctx.strokeStyle = "#000000";
      ctx.lineWidth = 1;
      ctx.stroke();
    }

    /** The legend's HTML: one entry per series drawn. */
    legendHtml() {
      return this.lines
        .map((l) => `<span><i style="background:${l.colour}"></i>${sn.escape(l.label)}</span>`)
        .join("");
    }
  }

  /** Text made safe inside HTML. */
  sn.escape = function (text) {
    return String(text).replace(/[&<>"']/g, (c) => `&#${c.charCodeAt(0)};`);
  };

  sn.Chart = Chart;
})((window.swarmnav = window.swarmnav || {}));
