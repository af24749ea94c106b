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
  localStorage.setItem("scanforge-token", document.getElementById("token").value.trim());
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
    if (selected) showJob(selected, false);
  } catch (err) {
    console.error("refreshing jobs failed", err);
  }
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
  if (job.state === "succeeded") {
    const m = await (await apiFetch(`${api}/jobs/${id}/metrics`)).json();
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
        el("tr", {}, el("th", {}, "Within 1 / 5 / 10 mm"), el("td", {}, `${pct(g.within_1mm)} / ${pct(g.within_5mm)} / ${pct(g.within_10mm)}`)))));
    }
  } else {
    stages.replaceChildren(...job.stages.map((s) => el("tr", {},
      el("td", {}, s.name), el("td", {}, s.state === "pending" ? "—" : s.seconds.toFixed(2)), el("td", { colspan: 2 }, s.state))));
  }
  if (scroll) detail.scrollIntoView({ behavior: "smooth" });
}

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
setInterval(refreshJobs, 2000);
