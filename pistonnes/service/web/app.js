// The pistonnes service's web page: plain JavaScript, no build step.
// Every request carries the pasted token (kept in this browser's localStorage) as
// "Authorization: Bearer ..."; images and downloads are fetched with it and shown
// through object URLs, since <img src> and <a href> cannot send that header.
"use strict";

const state = { token: localStorage.getItem("pistonnesToken") || "", selected: null, shown: null, jobs: [] };
const $ = (id) => document.getElementById(id);
const FINAL = new Set(["succeeded", "failed", "cancelled"]);

async function api(path, options = {}) {
  const headers = Object.assign({ Authorization: "Bearer " + state.token }, options.headers || {});
  const response = await fetch(path, Object.assign({}, options, { headers }));
  if (!response.ok) {
    let detail = response.status + " " + response.statusText;
    try { detail = (await response.json()).detail || detail; } catch (e) { /* not JSON */ }
    throw new Error(detail);
  }
  return response;
}

function text(tag, value, cls) {
  const el = document.createElement(tag);
  el.textContent = value === null || value === undefined ? "" : String(value);
  if (cls) el.className = cls;
  return el;
}

function seconds(s) {
  if (s === null || s === undefined) return "";
  return s < 60 ? s.toFixed(0) + " s" : Math.floor(s / 60) + " min " + Math.round(s % 60) + " s";
}

function renderJobs() {
  const body = $("jobs").querySelector("tbody");
  body.replaceChildren();
  for (const job of state.jobs.slice().reverse()) {
    const tr = document.createElement("tr");
    tr.dataset.id = job.id;
    tr.dataset.state = job.state;
    if (job.id === state.selected) tr.className = "selected";
    const name = text("td", job.name);
    if (job.state === "failed" && job.error) name.append(text("div", job.error, "error"));
    tr.append(text("td", job.id), name);
    tr.append(text("td", job.state, "state state-" + job.state));
    const cell = document.createElement("td");
    cell.className = "progress";
    const bar = document.createElement("div");
    bar.className = "bar";
    const fill = document.createElement("div");
    fill.style.width = (100 * job.fraction).toFixed(1) + "%";
    bar.append(fill);
    cell.append(bar, text("span", " " + (100 * job.fraction).toFixed(1) + " %", "percent"));
    tr.append(cell);
    tr.append(text("td", job.designs_done.toLocaleString("en") + " / " + job.designs_total.toLocaleString("en"), "num"));
    tr.append(text("td", job.state === "running" ? seconds(job.eta_s) : "", "num"));
    const actions = document.createElement("td");
    const show = text("button", "show");
    show.onclick = () => { state.selected = job.id; state.shown = null; renderJobs(); showDetail(); };
    actions.append(show);
    if (!FINAL.has(job.state)) {
      const cancel = text("button", "cancel");
      cancel.onclick = () => api("/api/sweeps/" + job.id + "/cancel", { method: "POST" }).then(refresh, showJobsError);
      actions.append(cancel);
    } else {
      const del = text("button", "delete");
      del.onclick = () => api("/api/sweeps/" + job.id, { method: "DELETE" }).then(refresh, showJobsError);
      actions.append(del);
    }
    tr.append(actions);
    body.append(tr);
  }
}

function showJobsError(err) { $("jobs-error").textContent = err.message; }

async function refresh() {
  if (!state.token) { $("jobs-error").textContent = "Paste a token to see your jobs."; return; }
  try {
    state.jobs = (await (await api("/api/sweeps")).json()).sweeps;
    $("jobs-error").textContent = "";
  } catch (err) { showJobsError(err); return; }
  if (!state.selected && state.jobs.length) state.selected = state.jobs[state.jobs.length - 1].id;
  renderJobs();
  showDetail();
}

// an executor's faults in words (cli/sweep_text.faults_text), "" where there were none
function faultsText(f) {
  if (!f || !(f.reruns || f.actors_lost || f.nodes_lost)) return "";
  const n = (k, one) => (f[k] || 0) + " " + one + ((f[k] || 0) === 1 ? "" : "s");
  const which = (list) => (list && list.length ? " (" + list.join(", ") + ")" : "");
  return "faults: " + n("reruns", "chunk") + " rerun after a worker failure, " +
    n("actors_lost", "actor") + " lost" + which(f.lost_actors) + ", " +
    n("nodes_lost", "node") + " lost" + which(f.lost_nodes) + "; the dataset is as without them";
}

async function showDetail() {
  const job = state.jobs.find((j) => j.id === state.selected);
  $("detail").hidden = !job;
  if (!job) return;
  $("detail-id").textContent = job.id;
  $("detail-name").textContent = job.name;
  $("detail-error").textContent = job.state === "failed" ? job.error : "";
  const counts = Object.entries(job.status_counts).map(([k, v]) => v.toLocaleString("en") + " " + k).join(", ");
  const t = job.timings;
  const times = [["compile", t.compile_s], ["kernels", t.kernels_s], ["writing", t.writing_s], ["maps", t.maps_s]]
    .filter(([, v]) => v !== null && v !== undefined).map(([k, v]) => k + " " + v.toFixed(2) + " s").join(", ");
  $("detail-summary").textContent = job.state + ": " + job.designs_done.toLocaleString("en") + " of " +
    job.designs_total.toLocaleString("en") + " designs" + (counts ? " (" + counts + ")" : "") +
    (t.wall_s !== null && t.wall_s !== undefined ? " in " + t.wall_s.toFixed(1) + " s" : "") + (times ? "; " + times : "");
  $("detail-faults").textContent = faultsText(job.faults);
  const key = job.id + ":" + job.state;
  if (state.shown === key) return;
  state.shown = key;
  $("maps").replaceChildren();
  $("best").querySelector("thead").replaceChildren();
  $("best").querySelector("tbody").replaceChildren();
  $("best-note").textContent = "";
  $("detail-links").replaceChildren();
  if (job.state !== "succeeded") return;
  const link = text("a", "designs.parquet (the whole dataset)");
  link.href = "#";
  link.id = "parquet-link";
  link.onclick = (event) => { event.preventDefault(); download(job.id, "designs.parquet"); };
  const base = text("a", "baselines.parquet");
  base.href = "#";
  base.onclick = (event) => { event.preventDefault(); download(job.id, "baselines.parquet"); };
  $("detail-links").append("Download: ", link, " · ", base);
  loadBest(job);
  loadMaps(job);
}

async function download(id, file) {
  try {
    const blob = await (await api("/api/sweeps/" + id + "/" + file)).blob();
    const a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = id + "-" + file;
    document.body.append(a);
    a.click();
    a.remove();
  } catch (err) { $("detail-error").textContent = err.message; }
}

async function loadBest(job) {
  try {
    const best = await (await api("/api/sweeps/" + job.id + "/best?metric=dV_severity_top&n=3")).json();
    const columns = [...best.points, ...best.design, "dV", "se"];
    const head = document.createElement("tr");
    for (const c of columns) head.append(text("th", c + (best.units[c] ? " [" + best.units[c] + "]" : "")));
    $("best").querySelector("thead").replaceChildren(head);
    const body = $("best").querySelector("tbody");
    for (const row of best.rows.slice(0, 10)) {
      const tr = document.createElement("tr");
      for (const c of columns) {
        const v = row[c];
        tr.append(text("td", v === null ? "n/a" : Number(v).toPrecision(4), "num"));
      }
      body.append(tr);
    }
    $("best-note").textContent = best.rows.length
      ? "ok designs significantly better than the 2-DOF baseline (ΔV beyond Student's t at 2σ for its replicates), best first; ΔV of severity_top in %"
      : "no design is significantly better than the 2-DOF baseline";
  } catch (err) { $("best-note").textContent = err.message; }
}

async function loadMaps(job) {
  try {
    const plots = (await (await api("/api/sweeps/" + job.id + "/plots")).json()).plots;
    for (const plot of plots) {
      const blob = await (await api(plot.url)).blob();
      const img = document.createElement("img");
      img.alt = plot.name;
      img.title = plot.name;
      img.src = URL.createObjectURL(blob);
      $("maps").append(img);
    }
    if (!plots.length) $("maps").textContent = "no maps for this sweep";
  } catch (err) { $("maps").textContent = err.message; }
}

$("token-form").onsubmit = (event) => {
  event.preventDefault();
  state.token = $("token").value.trim();
  localStorage.setItem("pistonnesToken", state.token);
  state.selected = null;
  state.shown = null;
  refresh();
};

$("config-file").onchange = async () => {
  const file = $("config-file").files[0];
  if (!file) return;
  $("config-text").value = await file.text();
  $("config-name").value = file.name;
};

$("submit-form").onsubmit = async (event) => {
  event.preventDefault();
  $("submit-error").textContent = "";
  $("submit-ok").textContent = "";
  const name = $("config-name").value.trim() || "config.toml";
  try {
    const response = await api("/api/sweeps?name=" + encodeURIComponent(name), {
      method: "POST",
      headers: { "Content-Type": "application/toml" },
      body: $("config-text").value,
    });
    const job = await response.json();
    $("submit-ok").textContent = "queued job " + job.id + " (" + job.designs_total.toLocaleString("en") + " designs)";
    state.selected = job.id;
    state.shown = null;
    refresh();
  } catch (err) { $("submit-error").textContent = err.message; }
};

$("token").value = state.token;
refresh();
setInterval(refresh, 1000);
