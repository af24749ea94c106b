// The page: upload an archive, watch the job list refresh, open a job's metrics and artifacts.
// Plain browser JavaScript, no build step; everything goes through the public REST API.
"use strict";

const api = "/api/v1";
let selected = null;

// A bearer token, when the server requires one (kept in this browser only).
function authHeaders() {
  const token = localStorage.getItem("scanforge-token");
  return token ? { Authorization: `Bearer ${token}` } : {};
}

async function apiFetch(path) {
  const res = await fetch(path, { headers: authHeaders() });
  document.getElementById("token-form").hidden = res.status !== 401;
  return res;
}

document.getElementById("token-form").addEventListener("submit", (event) => {
  event.preventDefault();
  const token = document.getElementById("token").value.trim();
  localStorage.setItem("scanforge-token", token);
  // For the viewer's websocket and download links, which cannot carry a header (GET only).
  document.cookie = `scanforge_token=${encodeURIComponent(token)}; path=/; SameSite=Strict`;
  refreshJobs();
});

function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  for (const c of children) node.append(c);
  return node;
}

function describeError(body, status) {
  const e = body && body.error;
  if (!e) return `HTTP ${status}`;
  const details = (e.details || []).map((d) => [d.file, d.at, d.message].filter(Boolean).join(": "));
  return details.length > 1 ? `${e.message}\n• ${details.join("\n• ")}` : e.message;
}

async function refreshJobs() {
  try {
    const res = await apiFetch(`${api}/jobs?limit=50`);
    if (!res.ok) return;
    const body = await res.json();
    const rows = document.getElementById("job-rows");
    rows.replaceChildren();
    if (!body.jobs.length) rows.append(el("tr", {}, el("td", { colspan: 6 }, "No jobs yet.")));
    for (const job of body.jobs) {
      const row = el("tr", { class: "job", "data-id": job.id, "data-state": job.state },
        el("td", {}, el("code", {}, job.id.slice(0, 8))),
        el("td", {}, job.input_name || "—"),
        el("td", { class: `state state-${job.state}` }, job.state),
        el("td", {}, job.stage || "—"),
        el("td", {}, el("progress", { max: 1, value: job.progress })),
        el("td", {}, new Date(job.created_at).toLocaleString()));
      row.addEventListener("click", () => showJob(job.id));
      rows.append(row);
    }
    for (const job of body.jobs) follow(job);
    if (selected) showJob(selected, false);
  } catch (err) {
    console.error("refreshing jobs failed", err);
  }
}

// Live state and stage progress of unfinished jobs, from their server-sent events.
const following = new Map();
function follow(job) {
  if (["succeeded", "failed", "cancelled"].includes(job.state) || following.has(job.id)) return;
  const events = new EventSource(`${api}/jobs/${job.id}/events`);
  following.set(job.id, events);
  events.addEventListener("job", (e) => {
    const j = JSON.parse(e.data);
    const row = document.querySelector(`tr.job[data-id="${j.id}"]`);
    if (row) {
      row.dataset.state = j.state;
      row.children[2].textContent = j.state;
      row.children[2].className = `state state-${j.state}`;
      row.children[3].textContent = j.stage || "—";
      row.children[4].firstChild.value = j.progress;
    }
    if (selected === j.id) showJob(j.id, false);
  });
  events.addEventListener("end", () => { events.close(); following.delete(job.id); refreshJobs(); });
  events.onerror = () => { events.close(); following.delete(job.id); };
}

/// A horizontal bar chart as inline SVG: rows of [label, value, text]; labels take `labelWidth`
/// and the longest bar `barWidth` (viewBox units), the text follows each bar.
function barChart(rows, labelWidth = 110, barWidth = 420) {
  const max = Math.max(...rows.map((r) => r[1]), 1e-9);
  const ns = "http://www.w3.org/2000/svg";
  const svg = document.createElementNS(ns, "svg");
  const h = 22 * rows.length + 4;
  svg.setAttribute("class", "chart");
  svg.setAttribute("viewBox", `0 0 ${labelWidth + barWidth + 220} ${h}`);
  svg.setAttribute("width", "100%");
  rows.forEach(([label, value, text], i) => {
    const y = 4 + 22 * i;
    const width = Math.max(1, (value / max) * barWidth);
    const t = document.createElementNS(ns, "text");
    t.setAttribute("x", 0); t.setAttribute("y", y + 14); t.textContent = label;
    const r = document.createElementNS(ns, "rect");
    r.setAttribute("x", labelWidth); r.setAttribute("y", y); r.setAttribute("height", 16);
    r.setAttribute("width", width);
    const v = document.createElementNS(ns, "text");
    v.setAttribute("x", labelWidth + 6 + width); v.setAttribute("y", y + 14); v.textContent = text;
    svg.append(t, r, v);
  });
  return svg;
}

/// A histogram as inline SVG: `h` is {bin_m, counts, above} (a `Histogram` of the metrics), drawn in
/// millimetres (metres when it reaches 1 m); `caption` says what was measured.
function histogramChart(h, caption) {
  const ns = "http://www.w3.org/2000/svg";
  const svg = document.createElementNS(ns, "svg");
  const [width, height, left, bottom] = [640, 180, 48, 36];
  svg.setAttribute("class", "chart histogram");
  svg.setAttribute("viewBox", `0 0 ${width} ${height}`);
  svg.setAttribute("width", "100%");
  const max = Math.max(...h.counts, 1);
  const barWidth = (width - left - 8) / h.counts.length;
  const text = (x, y, content, anchor = "middle") => {
    const t = document.createElementNS(ns, "text");
    t.setAttribute("x", x); t.setAttribute("y", y); t.setAttribute("text-anchor", anchor); t.textContent = content;
    return t;
  };
  h.counts.forEach((count, i) => {
    const r = document.createElementNS(ns, "rect");
    const barHeight = ((height - bottom - 8) * count) / max;
    r.setAttribute("class", "bin");
    r.setAttribute("x", left + i * barWidth); r.setAttribute("width", Math.max(1, barWidth - 1));
    r.setAttribute("y", height - bottom - barHeight); r.setAttribute("height", barHeight);
    r.dataset.count = count;
    svg.append(r);
  });
  const upper = h.bin_m * h.counts.length;
  // Millimetres for small distances, metres from 1 m up (a street scan's).
  const [scale, unit] = upper >= 1 ? [1, "m"] : [1000, "mm"];
  const label = (m) => `${+(m * scale).toPrecision(3)}`;
  svg.append(text(left, height - bottom + 14, "0"), text(left + (width - left - 8) / 2, height - bottom + 14, label(upper / 2)),
    text(width - 8, height - bottom + 14, label(upper), "end"), text(left + (width - left - 8) / 2, height - 4, `${caption} (${unit})`),
    text(left - 4, 14, max.toLocaleString(), "end"), text(left - 4, height - bottom, "0", "end"));
  const total = h.counts.reduce((a, b) => a + b, 0) + h.above;
  const figure = el("figure", { class: "plot" }, svg,
    el("figcaption", {}, `${total.toLocaleString()} points; ${h.above.toLocaleString()} beyond ${label(upper)} ${unit}.`));
  return figure;
}

/// The removal rate of each method of a stage's `comparison` rows (the overlap-redundancy stage's
/// table: the paper's algorithm against uniform and curvature sampling, Li et al. Table 1).
function removalChart(rows) {
  return barChart(rows.map((r) => [r.method, r.removal_rate, `${(r.removal_rate * 100).toFixed(1)} % (${r.removed.toLocaleString()} of ${r.points_before.toLocaleString()}, ${r.seconds.toFixed(2)} s)`]), 290, 240);
}

/// What each method's removal cost: Chamfer and Hausdorff distances to the cloud before, and
/// against the reference (when there is one) the median distance and the completeness.
function comparisonTable(rows) {
  const mm = (v) => (v === undefined ? "—" : `${(v * 1000).toFixed(3)} mm`);
  const pct = (v) => (v === undefined ? "—" : `${(v * 100).toFixed(2)} %`);
  return el("table", { class: "comparison" },
    el("thead", {}, el("tr", {}, ...["Method", "Kept", "Removed", "Seconds", "Chamfer", "Hausdorff", "Accuracy (median)", "Completeness"].map((h) => el("th", {}, h)))),
    el("tbody", {}, ...rows.map((r) => el("tr", {},
      el("td", {}, r.method), el("td", {}, r.points_after.toLocaleString()), el("td", {}, pct(r.removal_rate)), el("td", {}, r.seconds.toFixed(3)),
      el("td", {}, mm(r.chamfer_m)), el("td", {}, mm(r.hausdorff_m)), el("td", {}, mm(r.accuracy_median_m)), el("td", {}, pct(r.completeness))))));
}

/// Each upsampling method's distances to a reference (the real points held out of its input, or
/// the true surface): mean m, σ, and the shares farther than 0.2, 0.4, 0.6 and 0.8 m (the columns
/// of Wang et al.'s Table 1).
function nearestTable(rows) {
  // One unit for the whole table: millimetres when every mean is under 0.1 m, metres otherwise.
  const inMm = rows.every((r) => (r.mean_m ?? 0) < 0.1);
  const m = (v) => (v === undefined ? "—" : inMm ? `${(v * 1000).toFixed(2)} mm` : `${v.toFixed(3)} m`);
  const share = (v) => (v === undefined ? "—" : `${(v * 100).toFixed(2)} %`);
  return el("table", { class: "nearest" },
    el("thead", {}, el("tr", {}, ...["Method", "Points", "m", "σ", "> 0.2 m", "> 0.4 m", "> 0.6 m", "> 0.8 m"].map((h) => el("th", {}, h)))),
    el("tbody", {}, ...rows.map((r) => el("tr", {},
      el("td", {}, r.method), el("td", {}, (r.points ?? 0).toLocaleString()), el("td", {}, m(r.mean_m)), el("td", {}, m(r.sigma_m)),
      ...(r.beyond || [undefined, undefined, undefined, undefined]).map((b) => el("td", {}, share(b)))))));
}

/// Plots that stages add to their reports: a removal comparison and a nearest-neighbour confidence
/// histogram, each under the stage's name.
function stagePlots(stages) {
  const out = [];
  for (const s of stages) {
    if (Array.isArray(s.comparison) && s.comparison.length) {
      out.push(el("h3", {}, `Removal rate against the baselines (${s.name})`), removalChart(s.comparison), comparisonTable(s.comparison));
    } else if (s.comparison_skipped) {
      out.push(el("h3", {}, `Removal rate against the baselines (${s.name})`), el("p", {}, `Not compared: ${s.comparison_skipped}.`));
    }
    if (s.confidence_histogram) {
      const figure = histogramChart(s.confidence_histogram, "distance to the nearest real measurement");
      figure.classList.add("confidence");
      out.push(el("h3", {}, `Confidence (${s.name})`), figure);
    }
    if (Array.isArray(s.held_out) && s.held_out.length) {
      out.push(el("h3", {}, `Against the held-out points (${s.name}, Wang et al. Table 1)`), nearestTable(s.held_out));
    }
    if (Array.isArray(s.held_out_to_dense) && s.held_out_to_dense.length) {
      out.push(el("h3", {}, `From each held-out point in view to the nearest point of each method (${s.name}: what a method leaves empty)`), nearestTable(s.held_out_to_dense));
    }
    if (Array.isArray(s.against_surface) && s.against_surface.length) {
      out.push(el("h3", {}, `Against the reference surface (${s.name})`), nearestTable(s.against_surface));
    }
  }
  return out;
}

async function showJob(id, scroll = true) {
  selected = id;
  const res = await apiFetch(`${api}/jobs/${id}`);
  if (!res.ok) return;
  const job = await res.json();
  const detail = document.getElementById("detail");
  detail.hidden = false;
  detail.dataset.state = job.state;
  document.getElementById("detail-id").textContent = `${job.id} (${job.state})`;
  const error = document.getElementById("detail-error");
  error.hidden = !job.error;
  error.textContent = job.error || "";
  const artifacts = document.getElementById("detail-artifacts");
  artifacts.replaceChildren();
  for (const a of job.artifacts || []) {
    artifacts.append(el("li", {}, el("a", { href: `${api}/jobs/${id}/artifacts/${a.name}`, download: a.name }, a.name), ` (${(a.bytes / 1e6).toFixed(2)} MB)`));
  }
  const stages = document.getElementById("detail-stages");
  const accuracy = document.getElementById("detail-accuracy");
  const viewer = document.getElementById("detail-viewer");
  const link = document.getElementById("detail-viewer-link");
  const src = `/viewer/${id}/`;
  if (viewer.dataset.job !== id) {
    viewer.dataset.job = id;
    viewer.src = src;
  }
  viewer.hidden = false;
  link.href = src;
  link.hidden = false;
  if (job.state === "succeeded") {
    const m = await (await apiFetch(`${api}/jobs/${id}/metrics`)).json();
    document.getElementById("detail-chart").replaceChildren(
      barChart(m.stages.map((s) => [s.name, s.seconds, `${s.seconds.toFixed(3)} s`])));
    stages.replaceChildren(...m.stages.map((s) => el("tr", {},
      el("td", {}, s.name), el("td", {}, s.seconds.toFixed(3)), el("td", {}, s.points_in.toLocaleString()), el("td", {}, s.points_out.toLocaleString()))));
    const g = m.ground_truth;
    if (g) {
      const mm = (v) => `${(v * 1000).toFixed(2)} mm`;
      const pct = (v) => `${(v * 100).toFixed(1)} %`;
      accuracy.replaceChildren(el("table", {}, el("tbody", {},
        el("tr", {}, el("th", {}, "Reference"), el("td", {}, g.reference)),
        el("tr", {}, el("th", {}, "Median distance"), el("td", {}, mm(g.median_distance_m))),
        el("tr", {}, el("th", {}, "95th percentile"), el("td", {}, mm(g.p95_distance_m))),
        el("tr", {}, el("th", {}, "Within 1 / 5 / 10 mm"), el("td", {}, `${pct(g.within_1mm)} / ${pct(g.within_5mm)} / ${pct(g.within_10mm)}`)))),
        histogramChart(g.histogram, `distance to the reference ${g.reference}`));
    } else {
      accuracy.replaceChildren(el("p", {}, "No ground truth in this archive."));
    }
    document.getElementById("detail-plots").replaceChildren(...stagePlots(m.stages));
  } else {
    document.getElementById("detail-chart").replaceChildren();
    document.getElementById("detail-plots").replaceChildren();
    stages.replaceChildren(...job.stages.map((s) => el("tr", {},
      el("td", {}, s.name), el("td", {}, s.state === "pending" ? "—" : s.seconds.toFixed(2)), el("td", { colspan: 2 }, s.state))));
  }
  if (scroll) detail.scrollIntoView({ behavior: "smooth" });
}

const zone = document.getElementById("drop-zone");
const input = document.getElementById("archive");
const showChosen = () => { document.getElementById("chosen").textContent = input.files[0] ? input.files[0].name : ""; };
input.addEventListener("change", showChosen);
zone.addEventListener("dragover", (e) => { e.preventDefault(); zone.classList.add("over"); });
zone.addEventListener("dragleave", () => zone.classList.remove("over"));
zone.addEventListener("drop", (e) => {
  e.preventDefault();
  zone.classList.remove("over");
  if (e.dataTransfer.files.length) { input.files = e.dataTransfer.files; showChosen(); }
});

document.getElementById("upload-form").addEventListener("submit", (event) => {
  event.preventDefault();
  const file = document.getElementById("archive").files[0];
  if (!file) return;
  const form = new FormData();
  const config = document.getElementById("config").value.trim();
  if (config) form.append("config", config);
  form.append("archive", file, file.name);
  const status = document.getElementById("upload-status");
  const bar = document.getElementById("upload-progress");
  bar.hidden = false;
  status.textContent = "Uploading…";
  // XMLHttpRequest, not fetch: only it reports upload progress.
  const xhr = new XMLHttpRequest();
  xhr.open("POST", `${api}/jobs`);
  for (const [k, v] of Object.entries(authHeaders())) xhr.setRequestHeader(k, v);
  xhr.upload.onprogress = (e) => { if (e.lengthComputable) bar.value = e.loaded / e.total; };
  xhr.onload = () => {
    bar.hidden = true;
    let body = null;
    try { body = JSON.parse(xhr.responseText); } catch (_) { /* not JSON */ }
    if (xhr.status === 202) {
      status.textContent = `Queued job ${body.id}.`;
      status.className = "";
      selected = body.id;
      refreshJobs();
    } else {
      status.textContent = describeError(body, xhr.status);
      status.className = "error";
    }
  };
  xhr.onerror = () => { bar.hidden = true; status.textContent = "The upload failed (network)."; status.className = "error"; };
  xhr.send(form);
});

refreshJobs();
// New jobs from other clients; running ones update live through their events.
setInterval(refreshJobs, 5000);
