// designrl explorer page: sliders -> /api/select -> height map + ranked designs; the live
// view arrives as server-sent events from /api/live.
//
// While a slider is dragged, previews are requested one at a time (the newest position
// wins); releasing it sends a request at once that also starts the live simulation.
// window.explorerStats records, per release, the milliseconds from the release to the new
// ranking painted on screen: the browser test and `designrl bench explore` read it.
"use strict";

const $ = (id) => document.getElementById(id);
const stats = { releases: [], frames: 0, liveJob: null, lastStep: 0, liveState: null };
window.explorerStats = stats;

let info = null;
let sequence = 0;          // number of the last request sent
let applied = 0;           // number of the newest response shown
let previewBusy = false;
let previewPending = false;
let liveDesign = null;
let releasedEstimate = {}; // design -> estimate on the terrain the live view drives on
let simulated = {};        // design -> {mean, min, max} from "check by simulation"

function showMessage(text) {
  $("message").textContent = text || "";
}

function controls() {
  return {
    height: Number($("height").value),
    density: Number($("density").value),
    seed: Number($("seed").value),
  };
}

function showControlValues() {
  const c = controls();
  $("height-value").textContent = `${(c.height * 100).toFixed(1)} cm`;
  $("density-value").textContent = `${c.density.toFixed(1)} blocks/m²`;
}

async function postJson(url, body) {
  const response = await fetch(url, {
    method: "POST",
    headers: { "Content-Type": "application/json" },
    body: JSON.stringify(body),
  });
  const payload = await response.json().catch(() => ({ error: `HTTP ${response.status}` }));
  if (!response.ok) throw new Error(payload.error || `HTTP ${response.status}`);
  return payload;
}

// -- selection -------------------------------------------------------------------------
async function requestSelection(release, startedAt) {
  const number = ++sequence;
  const body = { ...controls(), release, request: number };
  try {
    const view = await postJson("/api/select", body);
    if (number < applied) return;  // an older answer overtaken by a newer one
    applied = number;
    showMessage("");
    await showView(view, release, release ? startedAt : null);
  } catch (error) {
    if (number >= applied) showMessage(error.message);  // not for a request already replaced
  }
}

async function preview() {
  if (previewBusy) { previewPending = true; return; }
  previewBusy = true;
  do {
    previewPending = false;
    await requestSelection(false, null);
  } while (previewPending);
  previewBusy = false;
}

function release(event) {
  // The clock starts when the browser saw the release (event.timeStamp, on the same clock
  // as performance.now()), so time the page spent busy before handling it is counted.
  const startedAt = event && event.timeStamp ? event.timeStamp : performance.now();
  previewPending = false;
  requestSelection(true, startedAt);
}

function afterPaint() {
  // The second animation frame runs after the first one has been painted.
  return new Promise((resolve) => requestAnimationFrame(() => requestAnimationFrame(resolve)));
}

async function showView(view, released, startedAt) {
  window.explorerLastView = view;
  const image = $("heightmap");
  image.src = view.heightmap;
  drawRanking(view);
  if (released) {
    releasedEstimate = Object.fromEntries(view.designs.map((d) => [d.design, d.estimate]));
    simulated = {};  // a check belongs to the terrain it was run on
    $("check-result").textContent = "";
  }
  describeTerrain(view);
  if (startedAt === null) return;
  await afterPaint();
  const rankingMs = performance.now() - startedAt;
  let heightmapMs = null;
  try { await image.decode(); heightmapMs = performance.now() - startedAt; } catch (e) { /* replaced */ }
  const top = view.designs.length ? view.designs[0].design : null;
  stats.releases.push({
    ms: rankingMs,
    heightmap_ms: heightmapMs,
    server_ms: view.timing_ms.course + view.timing_ms.select + view.timing_ms.image,
    top,
    height: view.terrain.height,
  });
  $("timing").textContent =
    `slider release to this ranking: ${rankingMs.toFixed(0)} ms ` +
    `(course ${view.timing_ms.course.toFixed(1)} ms and selection ` +
    `${view.timing_ms.select.toFixed(1)} ms on the server)`;
}

function describeTerrain(view) {
  const t = view.terrain;
  $("terrain-label").textContent =
    `${t.label}, tallest block ${(t.max_height_m * 100).toFixed(1)} cm, ` +
    `${(view.course_m[0][1] - view.course_m[0][0]).toFixed(0)} x ` +
    `${(view.course_m[1][1] - view.course_m[1][0]).toFixed(0)} m`;
  $("legend-max").textContent = `${(view.height_scale_m * 100).toFixed(0)} cm`;
  if (t.notes) $("terrain-label").textContent += ` (${t.notes})`;
  const outside = t.outside_training || [];
  $("outside").hidden = outside.length === 0;
  $("outside").textContent = outside.length
    ? `Outside what the network was trained on: ${outside.join(", ")}. Its estimates are extrapolations here.`
    : "";
}

function designColour(slots) {
  const legs = slots.filter((s) => s === "leg").length;
  const wheels = slots.filter((s) => s === "wheel").length;
  const share = legs + wheels ? legs / (legs + wheels) : 0.5;
  // Mix the wheel blue (share 0) into the leg orange (share 1).
  const mix = (a, b) => Math.round(a + (b - a) * share);
  return `rgb(${mix(47, 238)}, ${mix(95, 138)}, ${mix(191, 38)})`;
}

function robotSketch(design) {
  // Top view, x forward to the right: the chassis joins the mounts, each mount shows its module.
  const ns = "http://www.w3.org/2000/svg";
  const svg = document.createElementNS(ns, "svg");
  svg.setAttribute("viewBox", "-0.42 -0.3 0.84 0.6");
  svg.setAttribute("width", "48");
  svg.setAttribute("height", "30");
  const mounts = design.mounts.slice().sort(
    (a, b) => Math.atan2(-a.y, a.x) - Math.atan2(-b.y, b.x));
  const body = document.createElementNS(ns, "polygon");
  body.setAttribute("points", mounts.map((m) => `${m.x},${-m.y}`).join(" "));
  body.setAttribute("fill", "#3d5a99");
  svg.appendChild(body);
  for (const m of design.mounts) {
    const length = Math.hypot(m.x, m.y) || 1;
    const ux = m.x / length, uy = -m.y / length;
    if (m.kind === "leg") {
      const line = document.createElementNS(ns, "line");
      line.setAttribute("x1", m.x); line.setAttribute("y1", -m.y);
      line.setAttribute("x2", m.x + ux * 0.16); line.setAttribute("y2", -m.y + uy * 0.16);
      line.setAttribute("stroke", "#ee8a26"); line.setAttribute("stroke-width", "0.05");
      line.setAttribute("stroke-linecap", "round");
      svg.appendChild(line);
    } else if (m.kind === "wheel") {
      const wheel = document.createElementNS(ns, "rect");
      const cx = m.x + ux * 0.07, cy = -m.y + uy * 0.07;
      wheel.setAttribute("x", cx - 0.07); wheel.setAttribute("y", cy - 0.03);
      wheel.setAttribute("width", "0.14"); wheel.setAttribute("height", "0.06");
      wheel.setAttribute("rx", "0.02"); wheel.setAttribute("fill", "#1f2937");
      svg.appendChild(wheel);
    } else {
      const port = document.createElementNS(ns, "circle");
      port.setAttribute("cx", m.x); port.setAttribute("cy", -m.y); port.setAttribute("r", "0.025");
      port.setAttribute("fill", "#c9ced6");
      svg.appendChild(port);
    }
  }
  return svg;
}

function drawRanking(view) {
  const designs = view.designs;
  const best = Math.max(
    0.01, ...designs.map((d) => d.estimate), ...Object.values(simulated).map((r) => r.mean));
  const rows = designs.map((d, index) => {
    const row = document.createElement("div");
    row.className = "bar-row" + (d.design === liveDesign ? " live" : "");
    row.dataset.design = d.design;
    row.title = `drive ${d.design} on this terrain`;
    const rank = document.createElement("span");
    rank.className = "rank"; rank.textContent = `${index + 1}`;
    const sketch = document.createElement("span");
    sketch.appendChild(robotSketch(d));
    const name = document.createElement("span");
    name.className = "name"; name.textContent = d.design;
    const track = document.createElement("span");
    track.className = "track";
    const fill = document.createElement("span");
    fill.className = "fill";
    fill.style.display = "block";
    fill.style.width = `${Math.max(0, (100 * d.estimate) / best).toFixed(1)}%`;
    fill.style.background = designColour(d.slots);
    track.appendChild(fill);
    if (d.std !== null && d.std !== undefined) {
      // The estimate's standard deviation as a whisker around the bar's end.
      const whisker = document.createElement("span");
      whisker.className = "std-whisker";
      const low = Math.max(0, d.estimate - d.std);
      whisker.style.left = `${((100 * low) / best).toFixed(1)}%`;
      whisker.style.width = `${Math.max(0, (100 * (d.estimate + d.std - low)) / best).toFixed(1)}%`;
      whisker.title = `estimate ${d.estimate.toFixed(2)} ± ${d.std.toFixed(2)} m (1 std)`;
      track.appendChild(whisker);
    }
    const check = simulated[d.design];
    if (check) {
      // The simulated mean as a tick, its min-max as a thin band.
      const band = document.createElement("span");
      band.className = "sim-band";
      band.style.left = `${Math.max(0, (100 * check.min) / best).toFixed(1)}%`;
      band.style.width = `${Math.max(0, (100 * (check.max - check.min)) / best).toFixed(1)}%`;
      const tick = document.createElement("span");
      tick.className = "sim-tick";
      tick.style.left = `${Math.max(0, (100 * check.mean) / best).toFixed(1)}%`;
      track.append(band, tick);
      row.title = `simulated ${check.mean.toFixed(2)} m (${check.min.toFixed(2)}-${check.max.toFixed(2)}); ` + row.title;
    }
    const value = document.createElement("span");
    value.className = "value";
    value.textContent = d.std !== null && d.std !== undefined
      ? `${d.estimate.toFixed(2)} ± ${d.std.toFixed(2)} m`
      : `${d.estimate.toFixed(2)} m`;
    const sampled = document.createElement("span");
    sampled.className = "sampled";
    sampled.textContent = `${d.count}/${view.samples} ×`;
    sampled.title = `sampled ${d.count} times in ${view.samples} samples`;
    row.append(rank, sketch, name, track, value, sampled);
    row.addEventListener("click", () => drive(d.design));
    return row;
  });
  $("ranking").replaceChildren(...rows);
  $("ranking-caption").textContent =
    `${designs.length} of the ${view.distinct_designs} designs in ${view.samples} samples, best first` +
    (view.invalid_samples ? `, ${view.invalid_samples} invalid samples dropped` : "");
}

async function drive(design) {
  try {
    await postJson("/api/simulate", { design });
    showMessage("");
  } catch (error) {
    showMessage(error.message);
  }
}

// -- live view -------------------------------------------------------------------------
function connectLive() {
  const source = new EventSource("/api/live");
  const frameTimes = [];
  source.onmessage = (event) => {
    const live = JSON.parse(event.data);
    if (live.image) {
      $("live-frame").src = live.image;
      stats.frames += 1;
      const now = performance.now();
      frameTimes.push(now);
      while (frameTimes.length && now - frameTimes[0] > 1000) frameTimes.shift();
    }
    stats.liveJob = live.job;
    stats.lastStep = live.step;
    stats.liveState = live.state;
    showLive(live, frameTimes.length);
  };
  source.onerror = () => { $("live-state").textContent = "reconnecting to the simulator…"; };
}

function showCheck(live) {
  // Results of "check by simulation" arrive one design at a time: redraw the bars with them.
  if (!live.check || !window.explorerLastView) return;
  simulated = live.simulated;
  drawRanking(window.explorerLastView);
  const [done, total] = live.progress;
  if (live.state === "done" && done === total) {
    const order = Object.keys(simulated).sort((a, b) => simulated[b].mean - simulated[a].mean);
    const top = window.explorerLastView.designs.length ? window.explorerLastView.designs[0].design : null;
    const place = top ? order.indexOf(top) + 1 : 0;
    $("check-result").textContent =
      `Simulation's best: ${order[0]} ${simulated[order[0]].mean.toFixed(2)} m. ` +
      (top ? `The network's top design ${top} is simulation's #${place} of ${order.length}. ` : "") +
      "Ticks: simulated means; grey bands: min-max of the trials.";
  } else {
    $("check-result").textContent = `simulating every design: ${done} of ${total}…`;
  }
}

function showLive(live, fps) {
  if (live.check) { showCheck(live); }
  if (live.design !== liveDesign) {
    liveDesign = live.design;
    for (const row of document.querySelectorAll(".bar-row")) {
      row.classList.toggle("live", row.dataset.design === liveDesign);
    }
  }
  $("live-design").textContent = live.check ? "checking the ranking" : (live.design ? `design ${live.design}` : "");
  $("live-distance").textContent = live.design ? `${live.distance.toFixed(2)} m` : "–";
  $("live-progress").textContent = live.design
    ? `trial ${Math.min(live.trial + 1, info.trials)}/${info.trials} · step ${live.step}/${live.steps} · ${fps} fps`
    : "";
  const words = {
    idle: "idle", starting: "building the robot and the course…", running: "driving",
    done: "done: every trial driven", cancelled: "stopped", error: "simulator error",
  };
  if (live.check) {
    Object.assign(words, {
      starting: "starting the check…", running: "simulating every design (no rendering)",
      done: "checked: every design simulated", cancelled: "check stopped",
    });
  }
  $("live-state").textContent = (words[live.state] || live.state) + (live.message ? ` (${live.message})` : "");
  $("live-trials").replaceChildren(...live.trials.map((t, i) => {
    const item = document.createElement("li");
    item.textContent = `trial ${i + 1}: ${t.distance.toFixed(2)} m` + (t.failure ? ` (${t.failure})` : "");
    return item;
  }));
  const estimate = releasedEstimate[live.design];
  if (live.trials.length && estimate !== undefined) {
    const mean = live.trials.reduce((sum, t) => sum + t.distance, 0) / live.trials.length;
    $("live-compare").textContent =
      `Simulated mean ${mean.toFixed(2)} m over ${live.trials.length} trial(s); the network estimated ${estimate.toFixed(2)} m.`;
  } else {
    $("live-compare").textContent = "";
  }
}

// -- uploads and networks ----------------------------------------------------------------
async function upload(file) {
  if (file.size > info.upload.max_mb * 1024 * 1024) {
    showMessage(`${file.name}: ${(file.size / 1048576).toFixed(1)} MB is over the ${info.upload.max_mb} MB limit`);
    return;
  }
  const params = new URLSearchParams({
    name: file.name,
    cell_size: $("cell-size").value,
    height_scale: $("height-scale").value,
  });
  const number = ++sequence;
  try {
    const response = await fetch(`/api/upload?${params}`, {
      method: "POST", body: file, headers: { "X-Designrl": "1" },
    });
    const payload = await response.json().catch(() => ({ error: `HTTP ${response.status}` }));
    if (!response.ok) throw new Error(payload.error || `HTTP ${response.status}`);
    if (number < applied) return;
    applied = number;
    showMessage("");
    $("route-upload").disabled = false;
    $("route-panel").hidden = true;
    await showView(payload, true, null);
  } catch (error) {
    if (number >= applied) showMessage(error.message);
  }
}

async function uploadRoute(file) {
  try {
    const response = await fetch(`/api/route?${new URLSearchParams({ name: file.name })}`, {
      method: "POST", body: file, headers: { "X-Designrl": "1" },
    });
    const payload = await response.json().catch(() => ({ error: `HTTP ${response.status}` }));
    if (!response.ok) throw new Error(payload.error || `HTTP ${response.status}`);
    showMessage("");
    showRoute(payload);
  } catch (error) {
    showMessage(error.message);
  }
}

function showRoute(answer) {
  $("route-caption").textContent =
    `${answer.route} over ${answer.map_file}: ${answer.length_m.toFixed(1)} m, ${answer.segments.length} segments`;
  $("route-image").src = answer.image;
  $("route-designs").tBodies[0].replaceChildren(...answer.designs.map((d) => {
    const row = document.createElement("tr");
    for (const text of [d.design, d.worst.toFixed(2), d.mean.toFixed(2),
      d.per_segment.map((v) => v.toFixed(1)).join(" · ")]) {
      const cell = document.createElement("td");
      cell.textContent = text;
      row.append(cell);
    }
    return row;
  }));
  $("route-panel").hidden = false;
}

function describeNetwork(network) {
  const trained = network.trained_on
    ? `, trained on blocks up to ${(network.trained_on.height[1] * 100).toFixed(0)} cm`
    : "";
  $("network").textContent =
    `network: ${network.source} (${network.episodes} training episodes${trained})`;
}

async function loadCheckpoint() {
  try {
    const network = await postJson("/api/checkpoint", { checkpoint: $("checkpoint").value });
    describeNetwork(network);
    showMessage("");
    release();
  } catch (error) {
    showMessage(error.message);
  }
}

// -- start -----------------------------------------------------------------------------
async function start() {
  info = await (await fetch("/api/info")).json();
  describeNetwork(info.network);
  for (const name of ["height", "density"]) {
    const slider = $(name), control = info.controls[name];
    slider.min = control.range[0];
    slider.max = control.range[1];
    slider.value = control.value;
    slider.addEventListener("input", () => { showControlValues(); preview(); });
    slider.addEventListener("change", release);
  }
  $("seed").value = info.controls.seed.value;
  $("seed").addEventListener("change", release);
  $("new-seed").addEventListener("click", () => {
    $("seed").value = Math.floor(Math.random() * 100000);
    release();
  });
  $("steps-text").textContent =
    `${info.control_steps} control steps (${(info.control_steps * info.control_dt).toFixed(1)} s)`;
  $("samples-text").textContent = `n/${info.samples}`;
  $("cell-size").value = info.upload.cell_size;
  $("height-scale").value = info.upload.height_scale;
  $("upload-hint").textContent =
    `${info.upload.formats.join(", ")}, up to ${info.upload.max_mb} MB; rows are y, columns x ` +
    "(x = driving direction); .png: height scale = metres at pixel value 255; point clouds " +
    "are gridded at the cell size, GeoTIFFs keep their own.";
  $("upload").accept = info.upload.formats.join(",");
  $("upload").addEventListener("change", (event) => {
    if (event.target.files.length) upload(event.target.files[0]);
  });
  $("route-upload").addEventListener("change", (event) => {
    if (event.target.files.length) uploadRoute(event.target.files[0]);
  });
  $("load-checkpoint").addEventListener("click", loadCheckpoint);
  $("check").addEventListener("click", () => postJson("/api/check", {}).catch((e) => showMessage(e.message)));
  $("stop").addEventListener("click", () => postJson("/api/stop", {}).catch((e) => showMessage(e.message)));
  const stops = info.height_colours.map(([s, c]) => `rgb(${c.join(",")}) ${s * 100}%`);
  $("legend").style.background = `linear-gradient(to right, ${stops.join(", ")})`;
  showControlValues();
  connectLive();
  release();
}

start().catch((error) => showMessage(`could not start: ${error.message}`));
