// clothgrasp annotate: the labelling page (plain JavaScript, no dependencies, works offline).
// The server's API is in clothgrasp_ros/annotate/server.py; the keys in index.html.
"use strict";

(function () {
  const UNDO_MAX = 100;
  const SAVE_DELAY_MS = 400;
  const PICK_PX = 9;  // screen pixels: how close a click must be to grab a vertex or point
  const CLASSES = ["shirt", "tshirt", "pants", "none"];

  const $ = (id) => document.getElementById(id);
  const canvas = $("view");
  const ctx = canvas.getContext("2d");
  const body = document.body;

  let frames = [];
  let index = -1;
  let S = null;          // the current frame's labels: {name, w, h, cls, visible, poly, grasp, mask}
  let prefill = null;    // the detector's answer for the current frame
  let imgs = {};         // {rgb, depth}: HTMLImageElement
  let scale = 1;
  let tool = "keypart";
  let bg = "rgb";
  let layers = { detector: true, mask: true };
  let radius = 6;
  let undo = [];
  let drag = null;       // {kind: "vertex"|"grasp"|"brush", i}
  let tmpPoly = [];      // mask polygon being drawn
  let cursor = null;     // [u, v] under the mouse
  let dirty = false;
  let saveTimer = null;
  let saving = null;     // the save in flight (a Promise)
  let loadToken = 0;
  let maskCanvas = document.createElement("canvas");
  let maskDirty = true;
  let drawQueued = false;

  // ---------------------------------------------------------------- server
  async function api(method, path, data) {
    const opt = { method, headers: {} };
    if (data !== undefined) {
      opt.headers["Content-Type"] = "application/json";
      opt.body = JSON.stringify(data);
    }
    const r = await fetch(path, opt);
    const isJson = (r.headers.get("Content-Type") || "").startsWith("application/json");
    const out = isJson ? await r.json() : null;
    if (!r.ok) {
      const err = new Error((out && out.error) || r.status + " " + r.statusText);
      err.status = r.status;
      throw err;
    }
    return out;
  }
  const framePath = (name, what) => "/api/frame/" + encodeURIComponent(name) + "/" + what;

  function setStatus(kind, text) {
    const el = $("status");
    el.className = "status " + kind;
    el.textContent = text;
    body.dataset.save = kind;
  }

  function showProgress(p) {
    $("progress").textContent = p.labelled + " of " + p.total + " labelled, " +
      p.skipped + " skipped";
  }

  // ---------------------------------------------------------------- masks
  function loadMask(b64, w, h) {
    return new Promise((resolve) => {
      const mask = new Uint8Array(w * h);
      if (!b64) return resolve(mask);
      const im = new Image();
      im.onload = () => {
        const c = document.createElement("canvas");
        c.width = w; c.height = h;
        const g = c.getContext("2d");
        g.drawImage(im, 0, 0);
        const d = g.getImageData(0, 0, w, h).data;
        for (let i = 0; i < w * h; i++) mask[i] = d[4 * i] > 127 ? 1 : 0;
        resolve(mask);
      };
      im.onerror = () => resolve(mask);
      im.src = "data:image/png;base64," + b64;
    });
  }

  function maskToPng() {
    const c = document.createElement("canvas");
    c.width = S.w; c.height = S.h;
    const g = c.getContext("2d");
    const id = g.createImageData(S.w, S.h);
    for (let i = 0; i < S.w * S.h; i++) {
      if (S.mask[i]) { id.data[4 * i] = id.data[4 * i + 1] = id.data[4 * i + 2] = 255; id.data[4 * i + 3] = 255; }
    }
    g.putImageData(id, 0, 0);
    return c.toDataURL("image/png").split(",")[1];
  }

  function paint(u, v, value) {
    const r = radius, r2 = r * r;
    const u0 = Math.round(u), v0 = Math.round(v);
    for (let y = Math.max(0, v0 - r); y <= Math.min(S.h - 1, v0 + r); y++) {
      for (let x = Math.max(0, u0 - r); x <= Math.min(S.w - 1, u0 + r); x++) {
        if ((x - u0) * (x - u0) + (y - v0) * (y - v0) <= r2) S.mask[y * S.w + x] = value;
      }
    }
    maskDirty = true;
  }

  function fillPolygon(poly, value) {
    const c = document.createElement("canvas");
    c.width = S.w; c.height = S.h;
    const g = c.getContext("2d");
    g.beginPath();
    poly.forEach(([u, v], i) => (i ? g.lineTo(u + 0.5, v + 0.5) : g.moveTo(u + 0.5, v + 0.5)));
    g.closePath();
    g.fill();
    const d = g.getImageData(0, 0, S.w, S.h).data;
    for (let i = 0; i < S.w * S.h; i++) if (d[4 * i + 3] > 127) S.mask[i] = value;
    maskDirty = true;
  }

  // ---------------------------------------------------------------- undo, save
  function snapshot() {
    return { cls: S.cls, visible: S.visible, poly: S.poly.map((p) => p.slice()),
      grasp: S.grasp.map((p) => p.slice()), mask: S.mask.slice() };
  }
  function pushUndo() {
    undo.push(snapshot());
    if (undo.length > UNDO_MAX) undo.shift();
  }
  function doUndo() {
    if (!undo.length) { hint("nothing to undo"); return; }
    Object.assign(S, undo.pop());
    maskDirty = true;
    changed();
  }

  function whyNotSavable() {
    if (!S.cls) return "pick a class (1-4)";
    if (S.cls !== "none" && S.visible && S.poly.length < 3)
      return "draw the key part (3 or more vertices) or mark it hidden (h)";
    return null;
  }

  function changed() {
    dirty = true;
    syncControls();
    redraw();
    clearTimeout(saveTimer);
    const why = whyNotSavable();
    if (why) { setStatus("invalid", "not saved: " + why); return; }
    setStatus("pending", "unsaved");
    saveTimer = setTimeout(save, SAVE_DELAY_MS);
  }

  async function save() {
    clearTimeout(saveTimer);
    if (saving) { await saving; }
    if (!S || whyNotSavable()) return false;
    const name = S.name;
    const payload = {
      class: S.cls,
      keypart: { polygon_uv: S.poly, visible: S.visible },
      grasp_points: S.grasp.map((uv) => ({ uv })),
      mask_png: maskToPng(),
    };
    dirty = false;
    setStatus("saving", "saving...");
    saving = api("PUT", framePath(name, "labels"), payload);
    try {
      const out = await saving;
      const f = frames.find((x) => x.name === name);
      if (f) { f.labelled = true; f.skipped = false; }
      showProgress(out.progress);
      renderList();
      if (!dirty) setStatus("saved", "saved " + name);
      return true;
    } catch (e) {
      dirty = true;
      setStatus("error", "save failed: " + e.message);
      return false;
    } finally {
      saving = null;
    }
  }

  async function flush() {
    if (dirty && S && !whyNotSavable()) await save();
    else if (saving) await saving;
  }

  // ---------------------------------------------------------------- frames
  function renderList() {
    const ol = $("frames");
    ol.textContent = "";
    frames.forEach((f, i) => {
      const li = document.createElement("li");
      li.textContent = f.name;
      li.title = f.file + " (" + f.width + "x" + f.height + ")";
      if (f.labelled) li.classList.add("labelled");
      else if (f.skipped) li.classList.add("skipped");
      if (i === index) li.classList.add("current");
      li.addEventListener("click", () => go(i));
      ol.appendChild(li);
    });
  }

  function loadImage(src) {
    return new Promise((resolve, reject) => {
      const im = new Image();
      im.onload = () => resolve(im);
      im.onerror = () => reject(new Error("could not load " + src));
      im.src = src;
    });
  }

  async function go(i) {
    if (i < 0 || i >= frames.length) { hint(i < 0 ? "first frame" : "last frame"); return; }
    await flush();
    const token = ++loadToken;
    index = i;
    const f = frames[i];
    body.dataset.loaded = "";
    $("frame-name").textContent = f.name;
    renderList();
    setStatus("loading", "loading " + f.name + "...");
    const [rgb, depth] = await Promise.all([
      loadImage(framePath(f.name, "rgb.png")), loadImage(framePath(f.name, "depth.png"))]);
    let labels = null;
    try { labels = await api("GET", framePath(f.name, "labels")); } catch (e) { hint("labels: " + e.message); }
    const pre = api("GET", framePath(f.name, "prefill"));
    if (!labels) setStatus("loading", "running the detector on " + f.name + "...");
    let p = null;
    if (!labels) { try { p = await pre; } catch (e) { hint("detector: " + e.message); } }
    if (token !== loadToken) return;
    imgs = { rgb, depth };
    const src = labels || (p && { class: p.class, keypart: { polygon_uv: p.polygon_uv, visible: true },
      grasp_points: p.grasp_points, mask_png: p.mask_png }) ||
      { class: null, keypart: { polygon_uv: [], visible: true }, grasp_points: [], mask_png: null };
    S = { name: f.name, w: f.width, h: f.height, cls: src.class,
      visible: src.keypart.visible, poly: src.keypart.polygon_uv.map((q) => q.slice()),
      grasp: src.grasp_points.map((g) => g.uv.slice()), mask: null };
    S.mask = await loadMask(src.mask_png, f.width, f.height);
    if (token !== loadToken) return;
    prefill = p;
    undo = []; tmpPoly = []; dirty = false; maskDirty = true;
    resize();
    syncControls();
    setStatus(labels ? "saved" : "idle", labels ? "labelled" : (p && p.label
      ? "detector: " + p.label : "detector: " + ((p && p.reason) || "no answer")));
    body.dataset.loaded = f.name;
    body.dataset.frame = f.name;
    if (!p) pre.then((q) => { if (token === loadToken) { prefill = q; redraw(); } }, () => {});
  }

  async function accept() {
    if (whyNotSavable()) { hint("cannot accept: " + whyNotSavable()); return; }
    dirty = true;
    if (await save()) go(index + 1);
  }

  async function skip() {
    if (!S) return;
    clearTimeout(saveTimer);
    dirty = false;
    try {
      const out = await api("PUT", framePath(S.name, "skip"), { skipped: true });
      frames[index].skipped = true;
      showProgress(out.progress);
      go(index + 1);
    } catch (e) { setStatus("error", "skip failed: " + e.message); }
  }

  // ---------------------------------------------------------------- drawing
  function resize() {
    const stage = $("stage");
    const maxW = Math.max(200, stage.clientWidth - 24), maxH = Math.max(200, stage.clientHeight - 60);
    scale = Math.max(0.25, Math.min(maxW / S.w, maxH / S.h, 6));
    canvas.width = Math.round(S.w * scale);
    canvas.height = Math.round(S.h * scale);
    maskCanvas.width = S.w; maskCanvas.height = S.h;
    maskDirty = true;
    redraw();
  }

  function redraw() {
    if (drawQueued) return;
    drawQueued = true;
    requestAnimationFrame(() => { drawQueued = false; draw(); });
  }

  const X = (u) => (u + 0.5) * scale;

  function drawPoly(poly, colour, closed, width) {
    if (!poly.length) return;
    ctx.strokeStyle = colour; ctx.lineWidth = width || 2;
    ctx.beginPath();
    poly.forEach(([u, v], i) => (i ? ctx.lineTo(X(u), X(v)) : ctx.moveTo(X(u), X(v))));
    if (closed) ctx.closePath();
    ctx.stroke();
  }

  function drawPoint([u, v], colour, r, label) {
    ctx.fillStyle = colour; ctx.strokeStyle = "#000"; ctx.lineWidth = 1.5;
    ctx.beginPath(); ctx.arc(X(u), X(v), r, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    if (label) { ctx.fillStyle = "#fff"; ctx.font = "12px sans-serif"; ctx.fillText(label, X(u) + r + 2, X(v) - r); }
  }

  function draw() {
    if (!S) return;
    ctx.imageSmoothingEnabled = false;
    ctx.fillStyle = "#000";
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    const im = imgs[bg];
    if (im) ctx.drawImage(im, 0, 0, canvas.width, canvas.height);
    if (layers.mask) {
      if (maskDirty) {
        const g = maskCanvas.getContext("2d");
        const id = g.createImageData(S.w, S.h);
        for (let i = 0; i < S.w * S.h; i++) {
          if (S.mask[i]) { id.data[4 * i] = 40; id.data[4 * i + 1] = 220; id.data[4 * i + 2] = 90; id.data[4 * i + 3] = 90; }
        }
        g.putImageData(id, 0, 0);
        maskDirty = false;
      }
      ctx.drawImage(maskCanvas, 0, 0, canvas.width, canvas.height);
    }
    if (layers.detector && prefill) {
      ctx.setLineDash([5, 4]);
      drawPoly(prefill.contour_uv || [], "#ffd84d", true, 1.5);
      ctx.setLineDash([]);
      (prefill.grasp_points || []).forEach((g) => drawPoint(g.uv, "rgba(255,216,77,0.6)", 4));
    }
    if (S.cls && S.cls !== "none") {
      if (S.visible) {
        drawPoly(S.poly, "#ff4dd2", true, 2);
        S.poly.forEach((q) => drawPoint(q, tool === "keypart" ? "#ff4dd2" : "#a0337f", 4));
      }
      S.grasp.forEach((q, i) => drawPoint(q, "#4dd2ff", 7, String(i + 1)));
    }
    if (tmpPoly.length) {
      drawPoly(cursor ? tmpPoly.concat([cursor]) : tmpPoly, tool === "poly-add" ? "#4dff88" : "#ff5050", false, 2);
      tmpPoly.forEach((q) => drawPoint(q, "#fff", 3));
    }
    if (cursor && tool.startsWith("brush")) {
      ctx.strokeStyle = tool === "brush-add" ? "#4dff88" : "#ff5050"; ctx.lineWidth = 1;
      ctx.beginPath(); ctx.arc(X(cursor[0]), X(cursor[1]), (radius + 0.5) * scale, 0, 2 * Math.PI); ctx.stroke();
    }
  }

  function syncControls() {
    document.querySelectorAll("#classes button").forEach((b) =>
      b.classList.toggle("active", S && b.dataset.class === S.cls));
    document.querySelectorAll("#tools button").forEach((b) =>
      b.classList.toggle("active", b.dataset.tool === tool));
    $("hidden").checked = S ? !S.visible : false;
    $("radius").value = radius;
    $("radius-value").textContent = radius;
    document.querySelector('input[name="bg"][value="' + bg + '"]').checked = true;
    $("layer-detector").checked = layers.detector;
    $("layer-mask").checked = layers.mask;
    body.dataset.tool = tool;
  }

  function hint(text) { $("hint").textContent = text; }

  // ---------------------------------------------------------------- editing
  function setClass(c) { if (!S || S.cls === c) return; pushUndo(); S.cls = c; changed(); }
  function setTool(t) { tool = t; tmpPoly = []; syncControls(); redraw(); hint(toolHint()); }
  function toolHint() {
    return {
      keypart: "click: add a key-part vertex; drag: move one; shift-click: delete one",
      grasp: "click: place a grasp point (two at most); drag: move; shift-click: delete",
      "brush-add": "drag: paint the garment mask", "brush-remove": "drag: erase the garment mask",
      "poly-add": "click vertices, Enter or click the first vertex: add to the mask",
      "poly-remove": "click vertices, Enter or click the first vertex: remove from the mask",
    }[tool];
  }

  function toImage(ev) {
    const r = canvas.getBoundingClientRect();
    const u = Math.min(S.w - 1, Math.max(0, (ev.clientX - r.left) * (canvas.width / r.width) / scale - 0.5));
    const v = Math.min(S.h - 1, Math.max(0, (ev.clientY - r.top) * (canvas.height / r.height) / scale - 0.5));
    return [Math.round(u * 10) / 10, Math.round(v * 10) / 10];
  }

  function nearest(points, p) {
    let best = -1, bd = PICK_PX / scale;
    points.forEach((q, i) => {
      const d = Math.hypot(q[0] - p[0], q[1] - p[1]);
      if (d <= bd) { bd = d; best = i; }
    });
    return best;
  }

  function insertVertex(p) {
    const P = S.poly;
    if (P.length < 3) { P.push(p); return; }
    let best = 0, bd = Infinity;
    for (let i = 0; i < P.length; i++) {
      const a = P[i], b = P[(i + 1) % P.length];
      const dx = b[0] - a[0], dy = b[1] - a[1];
      const t = Math.max(0, Math.min(1, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / (dx * dx + dy * dy || 1)));
      const d = Math.hypot(a[0] + t * dx - p[0], a[1] + t * dy - p[1]);
      if (d < bd) { bd = d; best = i; }
    }
    P.splice(best + 1, 0, p);
  }

  function closeTmpPoly() {
    if (tmpPoly.length < 3) { hint("a mask polygon needs 3 vertices"); return; }
    pushUndo();
    fillPolygon(tmpPoly, tool === "poly-add" ? 1 : 0);
    tmpPoly = [];
    changed();
  }

  canvas.addEventListener("contextmenu", (ev) => ev.preventDefault());
  canvas.addEventListener("mousedown", (ev) => {
    if (!S) return;
    ev.preventDefault();
    const p = toImage(ev);
    const del = ev.shiftKey || ev.button === 2;
    if (tool === "keypart" || tool === "grasp") {
      if (S.cls === "none") { hint("class none has no key part or grasp points"); return; }
      const list = tool === "keypart" ? S.poly : S.grasp;
      const i = nearest(list, p);
      if (del) { if (i >= 0) { pushUndo(); list.splice(i, 1); changed(); } return; }
      pushUndo();
      if (i >= 0) { drag = { kind: tool, i }; return; }
      if (tool === "keypart") {
        if (!S.visible) S.visible = true;
        insertVertex(p);
      } else if (S.grasp.length < 2) S.grasp.push(p);
      else {
        const j = Math.hypot(S.grasp[0][0] - p[0], S.grasp[0][1] - p[1]) <=
          Math.hypot(S.grasp[1][0] - p[0], S.grasp[1][1] - p[1]) ? 0 : 1;
        S.grasp[j] = p;
      }
      changed();
    } else if (tool.startsWith("brush")) {
      pushUndo();
      drag = { kind: "brush" };
      paint(p[0], p[1], tool === "brush-add" ? 1 : 0);
      redraw();
    } else {
      if (tmpPoly.length >= 3 && nearest([tmpPoly[0]], p) === 0) { closeTmpPoly(); return; }
      tmpPoly.push(p);
      redraw();
    }
  });
  canvas.addEventListener("mousemove", (ev) => {
    if (!S) return;
    const p = toImage(ev);
    cursor = p;
    if (drag && drag.kind === "brush") paint(p[0], p[1], tool === "brush-add" ? 1 : 0);
    else if (drag) (drag.kind === "keypart" ? S.poly : S.grasp)[drag.i] = p;
    redraw();
  });
  window.addEventListener("mouseup", () => {
    if (drag) { drag = null; changed(); }
  });
  canvas.addEventListener("mouseleave", () => { cursor = null; redraw(); });

  // ---------------------------------------------------------------- keys and controls
  const TOOL_KEYS = { k: "keypart", g: "grasp", b: "brush-add", e: "brush-remove", a: "poly-add", r: "poly-remove" };
  document.addEventListener("keydown", (ev) => {
    if (!S || ev.target.tagName === "INPUT" && ev.target.type === "text") return;
    const k = ev.key;
    if ((ev.ctrlKey || ev.metaKey) && k.toLowerCase() === "z") { ev.preventDefault(); doUndo(); return; }
    if (ev.ctrlKey || ev.metaKey || ev.altKey) return;
    let handled = true;
    if (k >= "1" && k <= "4") setClass(CLASSES[Number(k) - 1]);
    else if (k === "n" || k === "ArrowRight") go(index + 1);
    else if (k === "p" || k === "ArrowLeft") go(index - 1);
    else if (k === "Enter") { if (tool.startsWith("poly") && tmpPoly.length) closeTmpPoly(); else accept(); }
    else if (k === "Escape") { tmpPoly = []; redraw(); }
    else if (k === "s") skip();
    else if (TOOL_KEYS[k]) setTool(TOOL_KEYS[k]);
    else if (k === "h") { pushUndo(); S.visible = !S.visible; changed(); }
    else if (k === "[") { radius = Math.max(1, radius - 1); syncControls(); redraw(); }
    else if (k === "]") { radius = Math.min(40, radius + 1); syncControls(); redraw(); }
    else if (k === "x") {
      if (tool === "keypart" && S.poly.length) { pushUndo(); S.poly = []; changed(); }
      else if (tool === "grasp" && S.grasp.length) { pushUndo(); S.grasp = []; changed(); }
    } else if (k === "c" || k === "d") { bg = k === "c" ? "rgb" : "depth"; syncControls(); redraw(); }
    else if (k === "t") { layers.detector = !layers.detector; syncControls(); redraw(); }
    else if (k === "m") { layers.mask = !layers.mask; syncControls(); redraw(); }
    else handled = false;
    if (handled) ev.preventDefault();
  });

  document.querySelectorAll("#classes button").forEach((b) =>
    b.addEventListener("click", () => setClass(b.dataset.class)));
  document.querySelectorAll("#tools button").forEach((b) =>
    b.addEventListener("click", () => setTool(b.dataset.tool)));
  document.querySelectorAll('input[name="bg"]').forEach((r) =>
    r.addEventListener("change", () => { bg = r.value; redraw(); }));
  $("layer-detector").addEventListener("change", (ev) => { layers.detector = ev.target.checked; redraw(); });
  $("layer-mask").addEventListener("change", (ev) => { layers.mask = ev.target.checked; redraw(); });
  $("radius").addEventListener("input", (ev) => { radius = Number(ev.target.value); syncControls(); });
  $("hidden").addEventListener("change", (ev) => {
    if (!S) return; pushUndo(); S.visible = !ev.target.checked; changed();
  });
  $("prev").addEventListener("click", () => go(index - 1));
  $("next").addEventListener("click", () => go(index + 1));
  $("accept").addEventListener("click", accept);
  $("skip").addEventListener("click", skip);
  $("undo").addEventListener("click", doUndo);
  // buttons must not keep the focus: Enter and the keys go to the page
  document.querySelectorAll("button, input").forEach((el) => el.addEventListener("mouseup", () => el.blur()));
  window.addEventListener("resize", () => { if (S) resize(); });
  window.addEventListener("beforeunload", (ev) => { if (dirty) { save(); ev.preventDefault(); } });

  // for tests and scripts: the current labels and the image scale
  window.annotator = {
    state: () => S && { name: S.name, cls: S.cls, visible: S.visible, poly: S.poly, grasp: S.grasp,
      maskCount: S.mask.reduce((a, b) => a + b, 0), undo: undo.length, dirty, scale },
    flush,
  };

  async function start() {
    try {
      const out = await api("GET", "/api/frames");
      frames = out.frames;
      showProgress(out.progress);
      const ul = $("unreadable");
      out.unreadable.forEach((u) => {
        const li = document.createElement("li");
        li.textContent = u.file + ": " + u.reason;
        ul.appendChild(li);
      });
      $("unreadable-title").hidden = !out.unreadable.length;
      renderList();
      setTool("keypart");
      if (!frames.length) { setStatus("error", "no readable frame in " + out.folder); return; }
      const first = frames.findIndex((f) => !f.labelled && !f.skipped);
      go(first >= 0 ? first : 0);
    } catch (e) {
      setStatus("error", "cannot list the frames: " + e.message);
    }
  }
  start();
})();
