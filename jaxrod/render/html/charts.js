"use strict";
// jaxrod viewer: line plots (loss history, radius profile with its band) and sweep heat maps whose
// cells show their tip path and validity when clicked.
(function () {
  const J = (window.jaxrod = window.jaxrod || {});
  const PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"];

  class LinePlot {
    constructor(root, spec) {
      this.root = root;
      this.spec = spec;
    }

    async init() {
      this.series = await Promise.all(this.spec.series.map((s) => J.decodeAll(s)));
      const W = Math.min(Math.max(this.root.clientWidth || 640, 320), 720);
      this.W = W;
      this.H = this.spec.height || 300;
      this.canvas = J.el("canvas", { class: "jr-plot-canvas" });
      this.ctx = J.setupCanvas(this.canvas, W, this.H);
      this.root.appendChild(this.canvas);
      this.draw();
      return this;
    }

    draw() {
      const ctx = this.ctx;
      const logy = !!this.spec.logy;
      const r = { left: 64, top: 26, width: this.W - 64 - 16, height: this.H - 26 - 44 };
      const ty = (v) => (logy ? Math.log10(v) : v);
      let xs = [];
      let ys = [];
      for (const s of this.series) {
        for (let i = 0; i < s.x.length; i++) {
          for (const v of [s.y[i], s.lo ? s.lo[i] : NaN, s.hi ? s.hi[i] : NaN]) {
            const t = ty(v);
            if (isFinite(t) && isFinite(s.x[i])) {
              xs.push(s.x[i]);
              ys.push(t);
            }
          }
        }
      }
      const x0 = Math.min(...xs);
      const x1 = Math.max(...xs);
      let y0 = Math.min(...ys);
      let y1 = Math.max(...ys);
      if (this.spec.yzero && !logy) y0 = Math.min(y0, 0);
      const pad = (y1 - y0) * 0.06 || 1;
      y0 -= pad;
      y1 += pad;
      const X = (x) => r.left + ((x - x0) / (x1 - x0 || 1)) * r.width;
      const Y = (y) => r.top + r.height - ((ty(y) - y0) / (y1 - y0 || 1)) * r.height;
      ctx.fillStyle = "#fff";
      ctx.fillRect(0, 0, this.W, this.H);
      ctx.fillStyle = "#f6f6f6";
      ctx.fillRect(r.left, r.top, r.width, r.height);
      ctx.font = "11px sans-serif";
      ctx.fillStyle = "#707070";
      ctx.strokeStyle = "#ffffff";
      ctx.textAlign = "center";
      ctx.textBaseline = "top";
      for (const x of J.ticks(x0, x1, 6)) {
        ctx.beginPath();
        ctx.moveTo(X(x), r.top);
        ctx.lineTo(X(x), r.top + r.height);
        ctx.stroke();
        ctx.fillText(J.fmt(x, 4), X(x), r.top + r.height + 4);
      }
      ctx.textAlign = "right";
      ctx.textBaseline = "middle";
      let yt = J.ticks(y0, y1, 5);
      if (logy) {
        // 1, 2, 5 times the powers of ten inside the range (only the powers when it is wide)
        const mult = y1 - y0 > 3 ? [1] : [1, 2, 5];
        yt = [];
        for (let p = Math.floor(y0); p <= Math.ceil(y1); p++) {
          for (const m of mult) {
            const v = p + Math.log10(m);
            if (v >= y0 && v <= y1) yt.push(v);
          }
        }
      }
      for (const v of yt) {
        const py = r.top + r.height - ((v - y0) / (y1 - y0)) * r.height;
        ctx.beginPath();
        ctx.moveTo(r.left, py);
        ctx.lineTo(r.left + r.width, py);
        ctx.stroke();
        ctx.fillText(logy ? J.fmt(Math.pow(10, v), 2) : J.fmt(v, 4), r.left - 5, py);
      }
      ctx.save();
      ctx.beginPath();
      ctx.rect(r.left, r.top, r.width, r.height);
      ctx.clip();
      this.series.forEach((s, j) => {
        const colour = s.colour || PALETTE[j % PALETTE.length];
        if (s.lo && s.hi) {
          ctx.fillStyle = colour;
          ctx.globalAlpha = 0.2;
          ctx.beginPath();
          let started = false;
          for (let i = 0; i < s.x.length; i++) {
            if (!isFinite(ty(s.hi[i]))) continue;
            started ? ctx.lineTo(X(s.x[i]), Y(s.hi[i])) : ctx.moveTo(X(s.x[i]), Y(s.hi[i]));
            started = true;
          }
          for (let i = s.x.length - 1; i >= 0; i--) {
            if (!isFinite(ty(s.lo[i]))) continue;
            ctx.lineTo(X(s.x[i]), Y(s.lo[i]));
          }
          ctx.closePath();
          ctx.fill();
          ctx.globalAlpha = 1;
        }
        ctx.strokeStyle = colour;
        ctx.fillStyle = colour;
        ctx.lineWidth = s.width || 1.5;
        ctx.setLineDash(s.dash ? [5, 4] : []);
        if (s.line !== false) {
          ctx.beginPath();
          let pen = false;
          for (let i = 0; i < s.x.length; i++) {
            if (!isFinite(ty(s.y[i]))) {
              pen = false;
              continue;
            }
            pen ? ctx.lineTo(X(s.x[i]), Y(s.y[i])) : ctx.moveTo(X(s.x[i]), Y(s.y[i]));
            pen = true;
          }
          ctx.stroke();
        }
        ctx.setLineDash([]);
        if (s.markers) {
          for (let i = 0; i < s.x.length; i++) {
            if (!isFinite(ty(s.y[i]))) continue;
            ctx.beginPath();
            ctx.arc(X(s.x[i]), Y(s.y[i]), 3, 0, 2 * Math.PI);
            ctx.fill();
          }
        }
      });
      ctx.restore();
      ctx.strokeStyle = "#bfbfbf";
      ctx.strokeRect(r.left, r.top, r.width, r.height);
      ctx.fillStyle = "#404040";
      ctx.font = "12px sans-serif";
      ctx.textAlign = "center";
      ctx.textBaseline = "bottom";
      ctx.fillText(this.spec.xlabel || "", r.left + r.width / 2, this.H - 4);
      ctx.textBaseline = "top";
      ctx.fillText(this.spec.title || "", r.left + r.width / 2, 4);
      ctx.save();
      ctx.translate(12, r.top + r.height / 2);
      ctx.rotate(-Math.PI / 2);
      ctx.textBaseline = "middle";
      ctx.fillText(this.spec.ylabel || "", 0, 0);
      ctx.restore();
      ctx.textAlign = "left";
      ctx.textBaseline = "top";
      ctx.font = "11px sans-serif";
      this.series.forEach((s, j) => {
        if (!s.label) return;
        ctx.fillStyle = s.colour || PALETTE[j % PALETTE.length];
        ctx.fillText(s.label, r.left + 8, r.top + 6 + 14 * j);
      });
    }
  }

  // A 2-D sweep: one heat map per variable (a selector), invalid cells crossed out; clicking a
  // cell shows its parameters, values, validity and tip path.
  class SweepView {
    constructor(root, spec) {
      this.root = root;
      this.spec = spec;
      this.selected = null;
    }

    async init() {
      const sp = this.spec;
      this.vars = {};
      for (const [name, a] of Object.entries(sp.variables)) this.vars[name] = await J.decode(a);
      this.valid = sp.valid;
      this.reasons = sp.reasons;
      this.tips = sp.tips ? await J.decode(sp.tips) : null;
      this.n0 = sp.axes[0].values.length;
      this.n1 = sp.axes[1].values.length;
      this.name = Object.keys(this.vars)[0];
      const select = J.el("select", { class: "jr-sweep-var", "aria-label": "variable" });
      for (const name of Object.keys(this.vars)) select.appendChild(J.el("option", { value: name, text: name }));
      select.addEventListener("change", () => {
        this.name = select.value;
        this.draw();
      });
      this.W = Math.min(Math.max(this.root.clientWidth * 0.6 || 520, 320), 560);
      this.H = Math.round(this.W * 0.85);
      this.rect = { left: 70, top: 12, width: this.W - 70 - 70, height: this.H - 12 - 48 };
      this.canvas = J.el("canvas", { class: "jr-sweep-canvas" });
      this.ctx = J.setupCanvas(this.canvas, this.W, this.H);
      this.panel = J.el("div", { class: "jr-sweep-panel" }, [J.el("p", { text: "Click a cell to see its tip path and validity." })]);
      this.root.appendChild(J.el("div", { class: "jr-sweep-head" }, [J.el("label", {}, [document.createTextNode("variable "), select])]));
      this.root.appendChild(J.el("div", { class: "jr-sweep-body" }, [this.canvas, this.panel]));
      this.canvas.addEventListener("click", (e) => {
        const b = this.canvas.getBoundingClientRect();
        const c = this.canvas;
        const cell = this.cellAt(e.clientX - b.left - c.clientLeft, e.clientY - b.top - c.clientTop);
        if (cell) this.select(cell[0], cell[1]);
      });
      this.draw();
      return this;
    }

    // cell (i along axis 0 = rows, drawn upwards; j along axis 1 = columns) -> CSS pixel centre
    cellCentre(i, j) {
      const r = this.rect;
      return [r.left + ((j + 0.5) / this.n1) * r.width, r.top + r.height - ((i + 0.5) / this.n0) * r.height];
    }
    cellAt(px, py) {
      const r = this.rect;
      const j = Math.floor(((px - r.left) / r.width) * this.n1);
      const i = Math.floor(((r.top + r.height - py) / r.height) * this.n0);
      return i >= 0 && i < this.n0 && j >= 0 && j < this.n1 ? [i, j] : null;
    }

    draw() {
      const ctx = this.ctx;
      const r = this.rect;
      const v = this.vars[this.name];
      const finite = [];
      for (let c = 0; c < v.length; c++) if (this.valid[c] && isFinite(v[c])) finite.push(v[c]);
      const lo = finite.length ? Math.min(...finite) : 0;
      const hi = finite.length ? Math.max(...finite) : 1;
      ctx.fillStyle = "#fff";
      ctx.fillRect(0, 0, this.W, this.H);
      const cw = r.width / this.n1;
      const ch = r.height / this.n0;
      for (let i = 0; i < this.n0; i++) {
        for (let j = 0; j < this.n1; j++) {
          const c = i * this.n1 + j;
          const x = r.left + j * cw;
          const y = r.top + r.height - (i + 1) * ch;
          if (this.valid[c] && isFinite(v[c])) {
            ctx.fillStyle = J.colour("viridis", hi > lo ? (v[c] - lo) / (hi - lo) : 0.5);
            ctx.fillRect(x, y, cw + 0.5, ch + 0.5);
          } else {
            ctx.fillStyle = "#e8e8e8";
            ctx.fillRect(x, y, cw + 0.5, ch + 0.5);
            ctx.strokeStyle = "#c81e1e";
            ctx.lineWidth = 1.2;
            ctx.beginPath();
            ctx.moveTo(x + 3, y + 3);
            ctx.lineTo(x + cw - 3, y + ch - 3);
            ctx.moveTo(x + cw - 3, y + 3);
            ctx.lineTo(x + 3, y + ch - 3);
            ctx.stroke();
          }
        }
      }
      if (this.selected) {
        const [i, j] = this.selected;
        ctx.strokeStyle = "#000";
        ctx.lineWidth = 2;
        ctx.strokeRect(r.left + j * cw + 1, r.top + r.height - (i + 1) * ch + 1, cw - 2, ch - 2);
      }
      ctx.strokeStyle = "#999";
      ctx.lineWidth = 1;
      ctx.strokeRect(r.left, r.top, r.width, r.height);
      const [a0, a1] = this.spec.axes;
      ctx.fillStyle = "#505050";
      ctx.font = "11px sans-serif";
      ctx.textAlign = "center";
      ctx.textBaseline = "top";
      const every1 = Math.ceil(this.n1 / 8);
      for (let j = 0; j < this.n1; j += every1) ctx.fillText(J.fmt(a1.values[j], 3), r.left + (j + 0.5) * cw, r.top + r.height + 4);
      ctx.fillText(a1.name, r.left + r.width / 2, r.top + r.height + 22);
      ctx.textAlign = "right";
      ctx.textBaseline = "middle";
      const every0 = Math.ceil(this.n0 / 10);
      for (let i = 0; i < this.n0; i += every0) ctx.fillText(J.fmt(a0.values[i], 3), r.left - 4, r.top + r.height - (i + 0.5) * ch);
      ctx.save();
      ctx.translate(12, r.top + r.height / 2);
      ctx.rotate(-Math.PI / 2);
      ctx.textAlign = "center";
      ctx.fillText(a0.name, 0, 0);
      ctx.restore();
      const bx = r.left + r.width + 14;
      for (let y = 0; y < r.height; y++) {
        ctx.fillStyle = J.colour("viridis", 1 - y / r.height);
        ctx.fillRect(bx, r.top + y, 12, 1.5);
      }
      ctx.fillStyle = "#505050";
      ctx.textAlign = "left";
      ctx.textBaseline = "top";
      ctx.fillText(J.fmt(hi, 3), bx + 15, r.top);
      ctx.textBaseline = "bottom";
      ctx.fillText(J.fmt(lo, 3), bx + 15, r.top + r.height);
    }

    select(i, j) {
      this.selected = [i, j];
      const c = i * this.n1 + j;
      const [a0, a1] = this.spec.axes;
      const ok = !!this.valid[c];
      const rows = [
        [a0.name, J.fmt(a0.values[i], 6)],
        [a1.name, J.fmt(a1.values[j], 6)],
      ];
      for (const [name, v] of Object.entries(this.vars)) rows.push([name, J.fmt(v[c], 6)]);
      const table = J.el(
        "table",
        { class: "jr-table" },
        rows.map(([k, v]) => J.el("tr", {}, [J.el("th", { text: k }), J.el("td", { text: v })]))
      );
      const status = J.el("div", {
        class: "jr-cell-validity " + (ok ? "jr-valid" : "jr-invalid"),
        text: ok ? "VALID" + (this.reasons[c] ? ": " + this.reasons[c] : "") : "INVALID: " + (this.reasons[c] || "no reason given"),
      });
      const children = [J.el("h4", { text: `cell (${i}, ${j})` }), status, table];
      if (this.tips) {
        const canvas = J.el("canvas", { class: "jr-tip-canvas" });
        children.push(canvas);
        this._tipPath(canvas, i, j);
      }
      this.panel.replaceChildren(...children);
      this.draw();
      return { i, j, valid: ok, reason: this.reasons[c] };
    }

    _tipPath(canvas, i, j) {
      const T = this.spec.tip_frames;
      const base = (i * this.n1 + j) * T * 2;
      const size = 220;
      const ctx = J.setupCanvas(canvas, size, size);
      const xs = [];
      const ys = [];
      for (let k = 0; k < T; k++) {
        const x = this.tips[base + 2 * k];
        const y = this.tips[base + 2 * k + 1];
        if (isFinite(x) && isFinite(y)) {
          xs.push(x);
          ys.push(y);
        }
      }
      ctx.fillStyle = "#f4f4f4";
      ctx.fillRect(0, 0, size, size);
      if (!xs.length) {
        ctx.fillStyle = "#c81e1e";
        ctx.fillText("no finite tip positions", 10, size / 2);
        return;
      }
      const cx = (Math.min(...xs) + Math.max(...xs)) / 2;
      const cy = (Math.min(...ys) + Math.max(...ys)) / 2;
      const span = Math.max(Math.max(...xs) - Math.min(...xs), Math.max(...ys) - Math.min(...ys), 1e-12);
      const sc = (size * 0.85) / span; // equal aspect
      ctx.strokeStyle = "rgba(217,119,6,0.9)";
      ctx.lineWidth = 1.2;
      ctx.beginPath();
      xs.forEach((x, k) => {
        const px = size / 2 + (x - cx) * sc;
        const py = size / 2 - (ys[k] - cy) * sc;
        k ? ctx.lineTo(px, py) : ctx.moveTo(px, py);
      });
      ctx.stroke();
      ctx.fillStyle = "#505050";
      ctx.font = "10px sans-serif";
      ctx.fillText(`tip path (equal aspect; width ${J.fmt(span, 3)})`, 6, size - 6);
    }
  }

  J.LinePlot = LinePlot;
  J.SweepView = SweepView;
})();
