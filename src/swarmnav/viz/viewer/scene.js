/*
 * The scene: the map, the goal regions, the planned paths, the groups' ellipses and the robots
 * of one frame, drawn on a 2-D canvas.
 *
 * The view is the world point at the canvas's centre (cx, cy) and a scale in CSS pixels per
 * metre; y points up. Robots smaller than a few pixels are stamped into a pixel buffer (one
 * write per pixel, no path), which keeps 10^5 robots fast; larger ones are drawn as discs,
 * one path per group, and only those in view.
 */
(function (sn) {
  "use strict";

  /** Below this radius in device pixels a robot is stamped, not drawn as a disc. */
  const STAMP_RADIUS = 3;
  const MAP_FILL = "#737373";
  const MAP_EDGE = "#4d4d4d";
  const BACKGROUND = "#ffffff";

  /** A colour "#rrggbb" as a pixel of a little-endian Uint32 view of RGBA bytes. */
  function packed(hex) {
    const v = parseInt(hex.slice(1), 16);
    const r = (v >> 16) & 255;
    const g = (v >> 8) & 255;
    const b = v & 255;
    return (0xff000000 | (b << 16) | (g << 8) | r) >>> 0;
  }

  /** "#rrggbb" with an alpha, as rgba(). */
  function withAlpha(hex, alpha) {
    const v = parseInt(hex.slice(1), 16);
    return `rgba(${(v >> 16) & 255}, ${(v >> 8) & 255}, ${v & 255}, ${alpha})`;
  }

  /** The pixel offsets [dx, dy] of a disc of radius r (at least the centre pixel). */
  function stampOf(r) {
    const out = [];
    const reach = Math.ceil(r);
    const limit = (r + 0.25) * (r + 0.25);
    for (let dy = -reach; dy <= reach; dy++) {
      for (let dx = -reach; dx <= reach; dx++) {
        if (dx * dx + dy * dy <= limit) {
          out.push(dx, dy);
        }
      }
    }
    return out.length ? out : [0, 0];
  }

  class Scene {
    constructor(canvas, run) {
      this.canvas = canvas;
      this.ctx = canvas.getContext("2d");
      this.run = run;
      this.layers = { map: true, goals: true, paths: true, ellipses: true, robots: true };
      this.view = { cx: 0, cy: 0, scale: 1 };
      this.dpr = 1;
      this.colours = run.meta.groups.map((g) => g.colour);
      this.pixels = run.meta.groups.map((g) => packed(g.colour));
      this.buffer = null; // the robots' pixel buffer, made at the canvas's size
      this.layerCanvas = document.createElement("canvas");
      this.mapImage = null;
      this.onImage = null; // called once the map's image has loaded
      const map = run.meta.map;
      if (map && map.kind === "grid") {
        const img = new Image();
        img.onload = () => {
          this.mapImage = img;
          if (this.onImage) {
            this.onImage();
          }
        };
        img.src = map.image;
      }
    }

    /** Match the canvas's pixels to its size on screen; true if they changed. */
    resize() {
      const dpr = window.devicePixelRatio || 1;
      const w = Math.max(1, Math.round(this.canvas.clientWidth * dpr));
      const h = Math.max(1, Math.round(this.canvas.clientHeight * dpr));
      if (w === this.canvas.width && h === this.canvas.height && dpr === this.dpr) {
        return false;
      }
      this.canvas.width = w;
      this.canvas.height = h;
      this.layerCanvas.width = w;
      this.layerCanvas.height = h;
      this.dpr = dpr;
      this.buffer = null;
      return true;
    }

    /** Show the whole run. */
    fit() {
      const [x0, y0, x1, y1] = this.run.meta.extent;
      const w = this.canvas.width / this.dpr;
      const h = this.canvas.height / this.dpr;
      this.view.cx = (x0 + x1) / 2;
      this.view.cy = (y0 + y1) / 2;
      this.view.scale = Math.min(w / Math.max(x1 - x0, 1e-9), h / Math.max(y1 - y0, 1e-9));
    }

    /** Zoom by a factor, keeping the world point under canvas pixel (px, py) in place. */
    zoom(factor, px, py) {
      const [wx, wy] = this.canvasToWorld(px, py);
      this.view.scale = Math.min(Math.max(this.view.scale * factor, 1e-3), 1e6);
      const [nx, ny] = this.canvasToWorld(px, py);
      this.view.cx += wx - nx;
      this.view.cy += wy - ny;
    }

    /** Move the view by (dx, dy) canvas pixels. */
    pan(dx, dy) {
      const k = this.view.scale * this.dpr;
      this.view.cx -= dx / k;
      this.view.cy += dy / k;
    }

    /** World (x, y) in canvas pixels [px, py]. */
    worldToCanvas(x, y) {
      const k = this.view.scale * this.dpr;
      return [
        this.canvas.width / 2 + (x - this.view.cx) * k,
        this.canvas.height / 2 - (y - this.view.cy) * k,
      ];
    }

    /** Canvas pixels (px, py) in world [x, y]. */
    canvasToWorld(px, py) {
      const k = this.view.scale * this.dpr;
      return [
        this.view.cx + (px - this.canvas.width / 2) / k,
        this.view.cy - (py - this.canvas.height / 2) / k,
      ];
    }

    /** Draw a frame, every layer that is on. */
    draw(frame) {
      const ctx = this.ctx;
      ctx.setTransform(1, 0, 0, 1, 0, 0);
      ctx.fillStyle = BACKGROUND;
      ctx.fillRect(0, 0, this.canvas.width, this.canvas.height);
      if (this.layers.map) {
        this.drawMap();
      }
      if (this.layers.goals) {
        this.drawGoals();
      }
      if (this.layers.paths) {
        this.drawPaths();
      }
      if (this.layers.ellipses) {
        this.drawEllipses(frame);
      }
      if (this.layers.robots) {
        this.drawRobots(frame);
      }
    }

    drawMap() {
      const map = this.run.meta.map;
      if (!map) {
        return;
      }
      const ctx = this.ctx;
      if (map.kind === "grid") {
        if (!this.mapImage) {
          return;
        }
        const [x0, y0, x1, y1] = map.bounds;
        const [px0, py0] = this.worldToCanvas(x0, y1);
        const [px1, py1] = this.worldToCanvas(x1, y0);
        ctx.imageSmoothingEnabled = false;
        ctx.drawImage(this.mapImage, px0, py0, px1 - px0, py1 - py0);
        return;
      }
      ctx.beginPath();
      for (const poly of map.polygons) {
        poly.forEach(([x, y], k) => {
          const [px, py] = this.worldToCanvas(x, y);
          if (k === 0) {
            ctx.moveTo(px, py);
          } else {
            ctx.lineTo(px, py);
          }
        });
        ctx.closePath();
      }
      ctx.fillStyle = MAP_FILL;
      ctx.fill("nonzero");
      ctx.strokeStyle = MAP_EDGE;
      ctx.lineWidth = this.dpr;
      ctx.stroke();
    }

    /** The outline of ellipse [x, y, theta, s, t] as the current path. */
    ellipsePath(e) {
      const k = this.view.scale * this.dpr;
      const [px, py] = this.worldToCanvas(e[0], e[1]);
      this.ctx.beginPath();
      // y points down on the canvas, so the angle turns the other way.
      this.ctx.ellipse(px, py, Math.max(e[3] * k, 0.5), Math.max(e[4] * k, 0.5), -e[2], 0, 2 * Math.PI);
    }

    drawGoals() {
      const ctx = this.ctx;
      this.run.meta.goals.forEach((e, g) => {
        this.ellipsePath(e);
        ctx.fillStyle = withAlpha(this.colours[g], 0.15);
        ctx.fill();
        ctx.setLineDash([2 * this.dpr, 3 * this.dpr]);
        ctx.strokeStyle = this.colours[g];
        ctx.lineWidth = this.dpr;
        ctx.stroke();
      });
      ctx.setLineDash([]);
    }

    drawPaths() {
      const ctx = this.ctx;
      this.run.meta.paths.forEach((path, g) => {
        const wps = path.waypoints;
        ctx.strokeStyle = withAlpha(this.colours[g], 0.8);
        ctx.fillStyle = this.colours[g];
        ctx.lineWidth = 1.5 * this.dpr;
        if (wps.length > 1) {
          ctx.beginPath();
          wps.forEach((w, k) => {
            const [px, py] = this.worldToCanvas(w[0], w[1]);
            if (k === 0) {
              ctx.moveTo(px, py);
            } else {
              ctx.lineTo(px, py);
            }
          });
          ctx.stroke();
        }
        // The planner's own configurations where it planned, else the waypoints.
        const marks = path.planned.length ? path.planned : wps;
        const r = 2.5 * this.dpr;
        ctx.beginPath();
        for (const w of marks) {
          const [px, py] = this.worldToCanvas(w[0], w[1]);
          ctx.moveTo(px + r, py);
          ctx.arc(px, py, r, 0, 2 * Math.PI);
        }
        ctx.fill();
      });
    }

    drawEllipses(frame) {
      const ctx = this.ctx;
      ctx.lineWidth = 2 * this.dpr;
      ctx.setLineDash([6 * this.dpr, 4 * this.dpr]);
      for (let g = 0; g < this.run.nGroups; g++) {
        this.ellipsePath(sn.ellipse(this.run, frame, g));
        ctx.strokeStyle = this.colours[g];
        ctx.stroke();
      }
      ctx.setLineDash([]);
    }

    drawRobots(frame) {
      const run = this.run;
      const k = this.view.scale * this.dpr;
      // One radius decides the way of drawing: the largest (robots of a run share one, mostly).
      let rMax = 0;
      for (let i = 0; i < run.n; i++) {
        rMax = Math.max(rMax, run.radius[i]);
      }
      if (rMax * k < STAMP_RADIUS) {
        this.stampRobots(frame, k);
      } else {
        this.discRobots(frame, k);
      }
    }

    /** Small robots: stamped into a pixel buffer, then laid over the scene. */
    stampRobots(frame, k) {
      const run = this.run;
      const w = this.canvas.width;
      const h = this.canvas.height;
      if (!this.buffer) {
        this.image = new ImageData(w, h);
        this.buffer = new Uint32Array(this.image.data.buffer);
      }
      const buf = this.buffer;
      buf.fill(0);
      const x0 = w / 2 - this.view.cx * k;
      const y0 = h / 2 + this.view.cy * k;
      const ox = run.origin[0];
      const oy = run.origin[1];
      const sx = run.step[0];
      const sy = run.step[1];
      const q = run.q;
      const base = frame * run.n * 2;
      let stamp = stampOf(run.radius[0] * k);
      let stampRadius = run.radius[0];
      for (let i = 0; i < run.n; i++) {
        if (run.radius[i] !== stampRadius) {
          stampRadius = run.radius[i];
          stamp = stampOf(stampRadius * k);
        }
        const px = Math.floor(x0 + (ox + q[base + 2 * i] * sx) * k);
        const py = Math.floor(y0 - (oy + q[base + 2 * i + 1] * sy) * k);
        if (px < -4 || py < -4 || px >= w + 4 || py >= h + 4) {
          continue;
        }
        const colour = this.pixels[run.group[i]];
        for (let s = 0; s < stamp.length; s += 2) {
          const x = px + stamp[s];
          const y = py + stamp[s + 1];
          if (x >= 0 && y >= 0 && x < w && y < h) {
            buf[y * w + x] = colour;
          }
        }
      }
      const lctx = this.layerCanvas.getContext("2d");
      lctx.putImageData(this.image, 0, 0);
      this.ctx.drawImage(this.layerCanvas, 0, 0);
    }

    /** Robots of a few pixels or more: discs, one path per group, headings as lines. */
    discRobots(frame, k) {
      const run = this.run;
      const ctx = this.ctx;
      const w = this.canvas.width;
      const h = this.canvas.height;
      const outline = 0.15 * STAMP_RADIUS;
      for (let g = 0; g < run.nGroups; g++) {
        const members = run.byGroup[g];
        ctx.beginPath();
        for (let m = 0; m < members.length; m++) {
          const i = members[m];
          const r = run.radius[i] * k;
          const [px, py] = this.worldToCanvas(...sn.position(run, frame, i));
          if (px < -r || py < -r || px > w + r || py > h + r) {
            continue;
          }
          ctx.moveTo(px + r, py);
          ctx.arc(px, py, r, 0, 2 * Math.PI);
        }
        ctx.fillStyle = this.colours[g];
        ctx.fill();
        ctx.strokeStyle = "#000000";
        ctx.lineWidth = outline;
        ctx.stroke();
      }
      if (!run.headings) {
        return;
      }
      ctx.beginPath();
      for (let i = 0; i < run.n; i++) {
        const r = run.radius[i] * k;
        const [px, py] = this.worldToCanvas(...sn.position(run, frame, i));
        if (px < -r || py < -r || px > w + r || py > h + r) {
          continue;
        }
        const a = sn.heading(run, frame, i);
        ctx.moveTo(px, py);
        ctx.lineTo(px + r * Math.cos(a), py - r * Math.sin(a));
      }
      ctx.strokeStyle = "#000000";
      ctx.lineWidth = Math.max(1, 0.12 * run.radius[0] * k);
      ctx.stroke();
    }
  }

  sn.Scene = Scene;
})((window.swarmnav = window.swarmnav || {}));
