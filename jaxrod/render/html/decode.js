"use strict";
// jaxrod viewer: decoding the arrays embedded in the page (written by jaxrod/render/_html.py).
//
// An array is {shape, enc, z, b64[, lo, step]}: base64 of (zlib-compressed when z) bytes, either
// little-endian float32 ("f32") or uint16 codes ("q16") of x = lo + step * q, stored as second
// differences along the last axis modulo 2^16 (exact), with the code 65535 for NaN/inf.
(function () {
  const J = (window.jaxrod = window.jaxrod || {});

  function base64Bytes(text) {
    const bin = atob(text);
    const out = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out;
  }

  async function inflate(bytes) {
    if (typeof DecompressionStream === "undefined") {
      throw new Error("this browser has no DecompressionStream (needs Chrome 80, Firefox 113, Safari 16.4 or newer)");
    }
    const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("deflate"));
    return new Uint8Array(await new Response(stream).arrayBuffer());
  }

  // -> Float64Array (row-major, spec.shape)
  J.decode = async function decode(spec) {
    if (spec === null || spec === undefined) return null;
    let bytes = base64Bytes(spec.b64);
    if (spec.z) bytes = await inflate(bytes);
    const n = spec.shape.reduce((a, b) => a * b, 1);
    if (spec.enc === "f32") {
      const f = new Float32Array(bytes.buffer, bytes.byteOffset, n);
      return Float64Array.from(f);
    }
    if (spec.enc === "q16") {
      const u = new Uint16Array(bytes.buffer, bytes.byteOffset, n);
      const row = spec.shape.length ? spec.shape[spec.shape.length - 1] : 1;
      const out = new Float64Array(n);
      for (let base = 0; base < n; base += row) {
        let d = 0;
        let q = 0;
        for (let i = 0; i < row; i++) {
          d = (d + u[base + i]) & 0xffff;
          q = (q + d) & 0xffff;
          out[base + i] = q === 0xffff ? NaN : spec.lo + spec.step * q;
        }
      }
      return out;
    }
    throw new Error("unknown array encoding " + spec.enc);
  };

  // decode every array-like value of an object (one level), keeping the others
  J.decodeAll = async function decodeAll(obj) {
    const out = {};
    const keys = Object.keys(obj);
    await Promise.all(
      keys.map(async (k) => {
        const v = obj[k];
        out[k] = v && typeof v === "object" && "b64" in v ? await J.decode(v) : v;
      })
    );
    return out;
  };

  // ---- shared drawing helpers ----

  // "nice" tick positions covering [lo, hi], about `count` of them
  J.ticks = function ticks(lo, hi, count) {
    const span = hi - lo;
    if (!(span > 0) || !isFinite(span)) return [lo];
    const raw = span / Math.max(count, 1);
    const mag = Math.pow(10, Math.floor(Math.log10(raw)));
    const step = [1, 2, 2.5, 5, 10].map((m) => m * mag).find((s) => s >= raw) || 10 * mag;
    const out = [];
    for (let v = Math.ceil(lo / step) * step; v <= hi + 1e-9 * step; v += step) {
      out.push(Math.abs(v) < 1e-12 * step ? 0 : v);
    }
    return out;
  };

  J.fmt = function fmt(v, digits) {
    if (v === null || v === undefined || Number.isNaN(v)) return "NaN";
    if (!isFinite(v)) return v > 0 ? "inf" : "-inf";
    const a = Math.abs(v);
    if (a !== 0 && (a >= 1e5 || a < 1e-3)) {
      return v.toExponential(Math.max((digits || 4) - 1, 1)).replace(/\.?0+e/, "e");
    }
    return Number(v.toPrecision(digits || 4)).toString();
  };

  // ColorBrewer/matplotlib "Reds" and "viridis", sampled
  const MAPS = {
    Reds: ["#fff5f0", "#fee0d2", "#fcbba1", "#fc9272", "#fb6a4a", "#ef3b2c", "#cb181d", "#a50f15", "#67000d"],
    viridis: ["#440154", "#482878", "#3e4989", "#31688e", "#26828e", "#1f9e89", "#35b779", "#6ece58", "#b5de2b", "#fde725"],
  };
  function hexRgb(h) {
    return [1, 3, 5].map((i) => parseInt(h.slice(i, i + 2), 16));
  }
  J.colour = function colour(map, u) {
    const stops = MAPS[map].map(hexRgb);
    if (!isFinite(u)) return "#bbbbbb";
    const x = Math.min(Math.max(u, 0), 1) * (stops.length - 1);
    const i = Math.min(Math.floor(x), stops.length - 2);
    const f = x - i;
    const c = stops[i].map((a, j) => Math.round(a + f * (stops[i + 1][j] - a)));
    return `rgb(${c[0]},${c[1]},${c[2]})`;
  };

  J.setupCanvas = function setupCanvas(canvas, cssWidth, cssHeight) {
    const dpr = window.devicePixelRatio || 1;
    canvas.style.width = cssWidth + "px";
    canvas.style.height = cssHeight + "px";
    canvas.width = Math.round(cssWidth * dpr);
    canvas.height = Math.round(cssHeight * dpr);
    const ctx = canvas.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    return ctx;
  };

  J.el = function el(tag, attrs, children) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (k === "text") e.textContent = v;
      else if (k === "class") e.className = v;
      else e.setAttribute(k, v);
    }
    for (const c of children || []) e.appendChild(c);
    return e;
  };
})();
