"use strict";
// jaxrod viewer: start every component of the page from the embedded data.
(function () {
  const J = (window.jaxrod = window.jaxrod || {});
  const KINDS = { rod: "RodViewer", plot: "LinePlot", sweep: "SweepView" };

  function showError(err) {
    console.error(err);
    const box = document.createElement("div");
    box.className = "jr-error";
    box.textContent = "The viewer could not start: " + (err && err.message ? err.message : err);
    document.body.prepend(box);
  }

  async function start() {
    const data = JSON.parse(document.getElementById("jaxrod-data").textContent);
    const made = [];
    for (const el of document.querySelectorAll("[data-jr-block]")) {
      const spec = data.blocks[el.getAttribute("data-jr-block")];
      made.push(new J[KINDS[spec.kind]](el, spec).init());
    }
    const parts = await Promise.all(made);
    window.jaxrodViewers = parts.filter((p) => p instanceof J.RodViewer);
    window.jaxrodPlots = parts.filter((p) => p instanceof J.LinePlot);
    window.jaxrodSweeps = parts.filter((p) => p instanceof J.SweepView);
    window.jaxrodViewer = window.jaxrodViewers[0] || null;
    window.jaxrodSweep = window.jaxrodSweeps[0] || null;
    J.active = window.jaxrodViewer;
    document.addEventListener("keydown", (e) => {
      const v = J.active;
      // a focused control handles its own keys (the slider its arrows, a button its space)
      if (!v || e.target.closest("input, select, textarea, button")) return;
      if (e.key === " " || e.code === "Space") {
        e.preventDefault();
        v.toggle();
      } else if (e.key === "ArrowRight" || e.key === "ArrowLeft") {
        e.preventDefault();
        v.pause();
        const step = (e.shiftKey ? 10 : 1) * (e.key === "ArrowRight" ? 1 : -1);
        v.setFrame(v.loop ? (v.frame + step + v.frames) % v.frames : v.frame + step);
      } else if (e.key === "Home") {
        v.setFrame(0);
      } else if (e.key === "End") {
        v.setFrame(v.frames - 1);
      }
    });
    window.jaxrodReady = true;
    document.dispatchEvent(new Event("jaxrod-ready"));
  }

  window.addEventListener("DOMContentLoaded", () => start().catch(showError));
})();
