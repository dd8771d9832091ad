"use strict";
// jaxrod viewer: the rod on a <canvas> (tube following R(s), centre-line, tip trace, ghosted
// comparison rod, density colour, target dots), with playback, zoom/pan and hover read-outs.
(function () {
  const J = (window.jaxrod = window.jaxrod || {});
  const ROD = "rgba(12,44,107,0.35)"; // the appendix's plot colour, as in the GIF
  const LINE = "#4e596e";
  const GHOST = "rgba(154,163,181,0.25)";
  const GHOST_LINE = "#9aa3b5";
  const TRACE = "rgba(217,119,6,0.9)";
  const BACKGROUND = "#f4f4f4";
  const SPEEDS = [0.25, 0.5, 1, 2, 4];

  class RodViewer {
    constructor(root, spec) {
      this.root = root;
      this.spec = spec;
      this.k = 0;
      this.playing = false;
      this.loop = true;
      this.speed = 1;
      this.hover = null;
    }

    async init() {
      const d = await J.decodeAll(this.spec.arrays);
      this.d = d;
      this.T = this.spec.frames;
      this.N = this.spec.points;
      this.fps = this.spec.fps || 13;
      this.status = this.spec.status || "valid";
      this.compare = d.compare_x ? { x: d.compare_x, y: d.compare_y, w: d.compare_half_width } : null;
      this.targets = d.target_x ? { x: d.target_x, y: d.target_y, M: this.spec.target_points } : null;
      if (d.density) {
        const f = Array.from(d.density).filter(isFinite);
        this.densityRange = [Math.min(...f), Math.max(...f)];
      }
      this._build();
      this.resetView();
      this.setFrame(0);
      return this;
    }

    // ---- public, for scripting and tests ----
    get frames() {
      return this.T;
    }
    get frame() {
      return this.k;
    }
    get t() {
      return Array.from(this.d.t);
    }
    get s() {
      return Array.from(this.d.s);
    }
    positions(k) {
      const out = [];
      for (let i = 0; i < this.N; i++) out.push([this.d.x[k * this.N + i], this.d.y[k * this.N + i]]);
      return out;
    }
    setFrame(k) {
      k = Math.round(Number(k));
      if (!Number.isFinite(k)) return this.k;
      this.k = Math.min(Math.max(k, 0), this.T - 1);
      this.slider.value = String(this.k);
      this.draw();
      return this.k;
    }
    play() {
      if (this.playing) return;
      if (!this.loop && this.k >= this.T - 1) this.setFrame(0);
      this.playing = true;
      this.playButton.textContent = "❚❚ pause";
      this._last = performance.now();
      this._acc = 0;
      requestAnimationFrame((now) => this._tick(now));
    }
    pause() {
      this.playing = false;
      this.playButton.textContent = "▶ play";
    }
    toggle() {
      this.playing ? this.pause() : this.play();
    }
    // world (scene units) -> CSS pixels relative to the canvas' top-left corner
    worldToPixel(x, y) {
      const r = this.plotRect;
      return [r.left + r.width / 2 + (x - this.cx) * this.scale, r.top + r.height / 2 - (y - this.cy) * this.scale];
    }
    pixelToWorld(px, py) {
      const r = this.plotRect;
      return [this.cx + (px - r.left - r.width / 2) / this.scale, this.cy - (py - r.top - r.height / 2) / this.scale];
    }
    get view() {
      const [x0, y1] = this.pixelToWorld(this.plotRect.left, this.plotRect.top);
      const [x1, y0] = this.pixelToWorld(this.plotRect.left + this.plotRect.width, this.plotRect.top + this.plotRect.height);
      return { x0, x1, y0, y1 };
    }
    resetView() {
      const [xa, xb] = this.spec.xlim;
      const [ya, yb] = this.spec.ylim;
      const r = this.plotRect;
      this.cx = (xa + xb) / 2;
      this.cy = (ya + yb) / 2;
      this.scale = Math.min(r.width / (xb - xa), r.height / (yb - ya));
      this.draw();
    }

    // ---- building the DOM ----
    _build() {
      const root = this.root;
      root.classList.add("jr-viewer-ready");
      const width = Math.min(Math.max(root.clientWidth || 720, 360), 760);
      const cbar = this.d.density ? 64 : 0;
      this.cssW = width;
      this.cssH = Math.round(width - cbar * 0.6);
      this.plotRect = { left: 58, top: 12, width: this.cssW - 58 - 14 - cbar, height: this.cssH - 12 - 40 };
      this.canvas = J.el("canvas", { class: "jr-canvas", tabindex: "0", "aria-label": "rod animation" });
      this.ctx = J.setupCanvas(this.canvas, this.cssW, this.cssH);
      if (this.status === "invalid") this.canvas.classList.add("jr-invalid-canvas");
      this.tip = J.el("div", { class: "jr-hover", hidden: "" });
      const wrap = J.el("div", { class: "jr-canvas-wrap" }, [this.canvas, this.tip]);
      this.playButton = J.el("button", { class: "jr-play", type: "button", text: "▶ play" });
      this.slider = J.el("input", { class: "jr-slider", type: "range", min: "0", max: String(this.T - 1), step: "1", value: "0", "aria-label": "frame" });
      this.label = J.el("span", { class: "jr-frame-label" });
      const speed = J.el("select", { class: "jr-speed", "aria-label": "speed" });
      for (const v of SPEEDS) {
        const o = J.el("option", { value: String(v), text: `${v}× (${J.fmt(v * this.fps, 3)} frames/s)` });
        if (v === 1) o.selected = true;
        speed.appendChild(o);
      }
      const loop = J.el("input", { class: "jr-loop", type: "checkbox" });
      loop.checked = true;
      const reset = J.el("button", { class: "jr-reset", type: "button", text: "reset view" });
      const controls = J.el("div", { class: "jr-controls" }, [
        this.playButton,
        this.slider,
        this.label,
        J.el("label", {}, [document.createTextNode("speed "), speed]),
        J.el("label", {}, [loop, document.createTextNode(" loop")]),
        reset,
      ]);
      root.appendChild(wrap);
      root.appendChild(controls);
      root.appendChild(J.el("div", { class: "jr-help", text: "space: play/pause · ←/→: one frame (shift: 10) · Home/End · wheel: zoom · drag: pan · double-click: reset · hover the rod for s, θ, κ" }));

      this.playButton.addEventListener("click", () => this.toggle());
      this.slider.addEventListener("input", () => {
        this.pause();
        this.setFrame(Number(this.slider.value));
      });
      speed.addEventListener("change", () => (this.speed = Number(speed.value)));
      loop.addEventListener("change", () => (this.loop = loop.checked));
      reset.addEventListener("click", () => this.resetView());
      this._pointer();
    }

    _pointer() {
      const c = this.canvas;
      const local = (e) => {
        // drawing coordinates start inside the canvas' border
        const b = c.getBoundingClientRect();
        return [e.clientX - b.left - c.clientLeft, e.clientY - b.top - c.clientTop];
      };
      c.addEventListener(
        "wheel",
        (e) => {
          e.preventDefault();
          const [px, py] = local(e);
          const [wx, wy] = this.pixelToWorld(px, py);
          const f = Math.exp(-e.deltaY * 0.0015);
          this.scale *= f;
          // keep the point under the cursor where it is
          const [nx, ny] = this.pixelToWorld(px, py);
          this.cx += wx - nx;
          this.cy += wy - ny;
          this.draw();
        },
        { passive: false }
      );
      let drag = null;
      c.addEventListener("mousedown", (e) => {
        drag = local(e);
        J.active = this;
      });
      window.addEventListener("mouseup", () => (drag = null));
      c.addEventListener("mousemove", (e) => {
        const p = local(e);
        if (drag) {
          this.cx -= (p[0] - drag[0]) / this.scale;
          this.cy += (p[1] - drag[1]) / this.scale;
          drag = p;
          this.draw();
        }
        this._hoverAt(p);
      });
      c.addEventListener("mouseleave", () => {
        this.hover = null;
        this.tip.hidden = true;
        this.draw();
      });
      c.addEventListener("dblclick", () => this.resetView());
      c.addEventListener("mouseenter", () => (J.active = this));
    }

    _hoverAt([px, py]) {
      const N = this.N;
      const base = this.k * N;
      let best = -1;
      let bestD = Infinity;
      for (let i = 0; i < N; i++) {
        const x = this.d.x[base + i];
        const y = this.d.y[base + i];
        if (!isFinite(x) || !isFinite(y)) continue;
        const [qx, qy] = this.worldToPixel(x, y);
        const dd = (qx - px) ** 2 + (qy - py) ** 2;
        if (dd < bestD) {
          bestD = dd;
          best = i;
        }
      }
      const reach = best >= 0 ? Math.max(6, this.d.half_width[best] * this.scale + 4) : 0;
      if (best < 0 || Math.sqrt(bestD) > reach) {
        if (this.hover) {
          this.hover = null;
          this.tip.hidden = true;
          this.draw();
        }
        return;
      }
      const i = best;
      const h = { i, s: this.d.s[i], x: this.d.x[base + i], y: this.d.y[base + i] };
      if (this.d.theta) h.theta = this.d.theta[base + i];
      if (this.d.kappa) h.kappa = this.d.kappa[base + i];
      this.hover = h;
      const lines = [`s = ${J.fmt(h.s, 5)}`];
      if ("theta" in h) lines.push(`θ = ${J.fmt(h.theta, 5)} rad`);
      if ("kappa" in h) lines.push(`κ = ${J.fmt(h.kappa, 5)}`);
      lines.push(`(x, y) = (${J.fmt(h.x, 5)}, ${J.fmt(h.y, 5)})`);
      lines.push(`frame ${this.k + 1}, t = ${J.fmt(this.d.t[this.k], 5)}`);
      this.tip.textContent = lines.join("\n");
      this.tip.hidden = false;
      this.tip.style.left = Math.min(px + 14, this.cssW - 170) + "px";
      this.tip.style.top = Math.max(py - 70, 0) + "px";
      this.draw();
    }

    _tick(now) {
      if (!this.playing) return;
      this._acc += ((now - this._last) / 1000) * this.fps * this.speed;
      this._last = now;
      const steps = Math.floor(this._acc);
      if (steps > 0) {
        this._acc -= steps;
        let next = this.k + steps;
        if (next >= this.T) {
          if (this.loop) next %= this.T;
          else {
            this.setFrame(this.T - 1);
            this.pause();
            return;
          }
        }
        this.setFrame(next);
      }
      requestAnimationFrame((t) => this._tick(t));
    }

    // ---- drawing ----
    draw() {
      if (!this.ctx) return;
      const ctx = this.ctx;
      const r = this.plotRect;
      const k = this.k;
      ctx.save();
      ctx.clearRect(0, 0, this.cssW, this.cssH);
      ctx.fillStyle = "#ffffff";
      ctx.fillRect(0, 0, this.cssW, this.cssH);
      ctx.fillStyle = BACKGROUND;
      ctx.fillRect(r.left, r.top, r.width, r.height);
      this._axes();
      ctx.beginPath();
      ctx.rect(r.left, r.top, r.width, r.height);
      ctx.clip();
      if (this.compare) this._rod(this.compare.x, this.compare.y, this.compare.w, k, { fill: GHOST, line: GHOST_LINE, lw: 0.8 });
      this._rod(this.d.x, this.d.y, this.d.half_width, k, { fill: ROD, line: LINE, lw: 1, density: this.d.density });
      this._trace(k);
      this._marks(k);
      this._targets(k);
      if (this.hover) {
        const [hx, hy] = this.worldToPixel(this.hover.x, this.hover.y);
        ctx.fillStyle = "#d62728";
        ctx.beginPath();
        ctx.arc(hx, hy, 3.5, 0, 2 * Math.PI);
        ctx.fill();
      }
      ctx.restore();
      this._labels(k);
      if (this.d.density) this._colourBar();
      if (this.status === "invalid") this._invalidMark();
      this.label.textContent = `frame ${k + 1}/${this.T} · t = ${J.fmt(this.d.t[k], 4)}`;
    }

    _axes() {
      const ctx = this.ctx;
      const r = this.plotRect;
      const v = this.view;
      const approx = Math.max(3, Math.round(r.width / 90));
      ctx.strokeStyle = "#ffffff";
      ctx.lineWidth = 1;
      ctx.fillStyle = "#707070";
      ctx.font = "11px sans-serif";
      ctx.textAlign = "center";
      ctx.textBaseline = "top";
      for (const x of J.ticks(v.x0, v.x1, approx)) {
        const [px] = this.worldToPixel(x, 0);
        ctx.beginPath();
        ctx.moveTo(px, r.top);
        ctx.lineTo(px, r.top + r.height);
        ctx.stroke();
        ctx.fillText(J.fmt(x, 4), px, r.top + r.height + 4);
      }
      ctx.textAlign = "right";
      ctx.textBaseline = "middle";
      for (const y of J.ticks(v.y0, v.y1, Math.max(3, Math.round(r.height / 90)))) {
        const [, py] = this.worldToPixel(0, y);
        ctx.beginPath();
        ctx.moveTo(r.left, py);
        ctx.lineTo(r.left + r.width, py);
        ctx.stroke();
        ctx.fillText(J.fmt(y, 4), r.left - 5, py);
      }
      ctx.strokeStyle = "#bfbfbf";
      ctx.strokeRect(r.left, r.top, r.width, r.height);
      ctx.fillStyle = "#505050";
      ctx.textAlign = "center";
      ctx.textBaseline = "bottom";
      ctx.fillText(`x (scene length units; L = ${J.fmt(this.spec.length, 4)})`, r.left + r.width / 2, this.cssH - 2);
      ctx.save();
      ctx.translate(12, r.top + r.height / 2);
      ctx.rotate(-Math.PI / 2);
      ctx.textBaseline = "middle";
      ctx.fillText("y", 0, 0);
      ctx.restore();
    }

    // the finite runs of frame k as arrays of [px, py] and their half-widths in pixels
    _runs(X, Y, W, k) {
      const N = this.N;
      const runs = [];
      let cur = null;
      for (let i = 0; i < N; i++) {
        const x = X[k * N + i];
        const y = Y[k * N + i];
        if (isFinite(x) && isFinite(y)) {
          if (!cur) runs.push((cur = { p: [], w: [], i0: i }));
          cur.p.push(this.worldToPixel(x, y));
          cur.w.push((W ? W[i] : 0.012 * this.spec.length) * this.scale);
        } else cur = null;
      }
      return runs;
    }

    _rod(X, Y, W, k, style) {
      const ctx = this.ctx;
      for (const run of this._runs(X, Y, W, k)) {
        const p = run.p;
        const n = p.length;
        if (n >= 2) {
          // both edges, offset along the centre-line's normal (central differences), as the GIF
          const left = [];
          const right = [];
          for (let i = 0; i < n; i++) {
            const a = p[Math.max(i - 1, 0)];
            const b = p[Math.min(i + 1, n - 1)];
            let tx = b[0] - a[0];
            let ty = b[1] - a[1];
            const norm = Math.hypot(tx, ty) || 1;
            tx /= norm;
            ty /= norm;
            const w = run.w[i];
            left.push([p[i][0] - ty * w, p[i][1] + tx * w]);
            right.push([p[i][0] + ty * w, p[i][1] - tx * w]);
          }
          if (style.density) {
            const [lo, hi] = this.densityRange;
            for (let i = 0; i + 1 < n; i++) {
              const j = run.i0 + i;
              const rho = 0.5 * (style.density[j] + style.density[j + 1]);
              ctx.fillStyle = J.colour("Reds", hi > lo ? (rho - lo) / (hi - lo) : 0.5);
              ctx.strokeStyle = ctx.fillStyle;
              ctx.lineWidth = 0.3;
              ctx.globalAlpha = 0.75;
              ctx.beginPath();
              ctx.moveTo(...left[i]);
              ctx.lineTo(...left[i + 1]);
              ctx.lineTo(...right[i + 1]);
              ctx.lineTo(...right[i]);
              ctx.closePath();
              ctx.fill();
              ctx.stroke();
            }
            ctx.globalAlpha = 1;
          } else {
            ctx.fillStyle = style.fill;
            ctx.beginPath();
            ctx.moveTo(...left[0]);
            for (let i = 1; i < n; i++) ctx.lineTo(...left[i]);
            for (let i = n - 1; i >= 0; i--) ctx.lineTo(...right[i]);
            ctx.closePath();
            ctx.fill();
          }
        }
        ctx.strokeStyle = style.line;
        ctx.lineWidth = style.lw;
        ctx.lineJoin = "round";
        ctx.lineCap = "round";
        ctx.beginPath();
        ctx.moveTo(...p[0]);
        for (let i = 1; i < n; i++) ctx.lineTo(...p[i]);
        ctx.stroke();
      }
    }

    _trace(k) {
      const ctx = this.ctx;
      const N = this.N;
      ctx.strokeStyle = TRACE;
      ctx.lineWidth = 1.1;
      ctx.beginPath();
      let pen = false;
      for (let j = 0; j <= k; j++) {
        const x = this.d.x[j * N + N - 1];
        const y = this.d.y[j * N + N - 1];
        if (!isFinite(x) || !isFinite(y)) {
          pen = false;
          continue;
        }
        const [px, py] = this.worldToPixel(x, y);
        pen ? ctx.lineTo(px, py) : ctx.moveTo(px, py);
        pen = true;
      }
      ctx.stroke();
    }

    _marks(k) {
      const marks = this.spec.marks || [];
      if (!marks.length) return;
      const ctx = this.ctx;
      const s = this.d.s;
      const N = this.N;
      ctx.fillStyle = "#d62728";
      for (const m of marks) {
        let i = 0;
        while (i < N - 2 && s[i + 1] < m) i++;
        const f = (m - s[i]) / (s[i + 1] - s[i]);
        const x = this.d.x[k * N + i] * (1 - f) + this.d.x[k * N + i + 1] * f;
        const y = this.d.y[k * N + i] * (1 - f) + this.d.y[k * N + i + 1] * f;
        const [px, py] = this.worldToPixel(x, y);
        ctx.beginPath();
        ctx.arc(px, py, 4, 0, 2 * Math.PI);
        ctx.fill();
      }
    }

    _targets(k) {
      if (!this.targets) return;
      const ctx = this.ctx;
      const M = this.targets.M;
      ctx.fillStyle = "rgba(0,0,0,0.75)";
      for (let i = 0; i < M; i++) {
        const x = this.targets.x[k * M + i];
        const y = this.targets.y[k * M + i];
        if (!isFinite(x) || !isFinite(y)) continue;
        const [px, py] = this.worldToPixel(x, y);
        ctx.beginPath();
        ctx.arc(px, py, 2.6, 0, 2 * Math.PI);
        ctx.fill();
      }
    }

    _labels(k) {
      const ctx = this.ctx;
      const r = this.plotRect;
      ctx.fillStyle = "#8a8a8a";
      ctx.font = "18px serif";
      ctx.textAlign = "left";
      ctx.textBaseline = "top";
      ctx.fillText(`t = ${this.d.t[k].toFixed(3)}`, r.left + 10, r.top + 8);
      if (this.d.tip_distance) {
        ctx.fillStyle = "#b45309";
        ctx.font = "12px sans-serif";
        ctx.textAlign = "right";
        ctx.textBaseline = "bottom";
        ctx.fillText(`tip travelled ${J.fmt(this.d.tip_distance[k], 4)}`, r.left + r.width - 8, r.top + r.height - 6);
      }
      const legend = [];
      if (this.compare) legend.push(["comparison rod", GHOST_LINE]);
      if (this.targets) legend.push([this.spec.target_label || "target", "#000000"]);
      ctx.font = "11px sans-serif";
      ctx.textAlign = "right";
      ctx.textBaseline = "top";
      legend.forEach(([text, colour], j) => {
        ctx.fillStyle = colour;
        ctx.fillText(text, r.left + r.width - 8, r.top + 8 + 14 * j);
      });
    }

    _colourBar() {
      const ctx = this.ctx;
      const r = this.plotRect;
      const x = r.left + r.width + 14;
      const h = r.height * 0.8;
      const y0 = r.top + r.height * 0.1;
      const [lo, hi] = this.densityRange;
      for (let j = 0; j < h; j++) {
        ctx.fillStyle = J.colour("Reds", 1 - j / h);
        ctx.fillRect(x, y0 + j, 12, 1.5);
      }
      ctx.strokeStyle = "#999";
      ctx.strokeRect(x, y0, 12, h);
      ctx.fillStyle = "#505050";
      ctx.font = "11px sans-serif";
      ctx.textAlign = "left";
      ctx.textBaseline = "middle";
      ctx.fillText(J.fmt(hi, 3), x + 15, y0);
      ctx.fillText(J.fmt(lo, 3), x + 15, y0 + h);
      ctx.fillText("ρ(s)", x - 2, y0 - 10);
    }

    _invalidMark() {
      const ctx = this.ctx;
      const r = this.plotRect;
      ctx.save();
      ctx.strokeStyle = "#c81e1e";
      ctx.lineWidth = 4;
      ctx.strokeRect(r.left + 2, r.top + 2, r.width - 4, r.height - 4);
      ctx.translate(r.left + r.width / 2, r.top + r.height / 2);
      ctx.rotate(-Math.atan2(r.height, r.width));
      ctx.fillStyle = "rgba(200,30,30,0.22)";
      ctx.font = `bold ${Math.round(r.width / 8)}px sans-serif`;
      ctx.textAlign = "center";
      ctx.textBaseline = "middle";
      ctx.fillText("INVALID RESULT", 0, 0);
      ctx.restore();
    }
  }

  J.RodViewer = RodViewer;
})();
