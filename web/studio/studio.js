// The studio page: the folder's recordings (polled, so new files appear), the run form, live run progress
// (server-sent events), a run's figures (plots.js) and links into the annotation tool, Rerun and viser.
import { renderRun } from "./plots.js";

const POLL_MS = 2000;
const $ = (selector) => document.querySelector(selector);
let choices = null;
let formRecording = null;
let shownResults = null;
let lastListing = "";
const watched = new Map(); // run id → EventSource
const runs = new Map(); // run id → run JSON

function escape(text) {
  return String(text).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
}

async function api(path, body) {
  const response = await fetch(path, body === undefined ? {} : {
    method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
  });
  const data = await response.json().catch(() => ({}));
  if (!response.ok) throw new Error(typeof data.detail === "string" ? data.detail : JSON.stringify(data.detail || response.status));
  return data;
}

function status(message, isError = false) {
  const element = $("#status");
  element.textContent = message;
  element.classList.toggle("error", isError);
}

function megabytes(bytes) { return `${(bytes / 1e6).toFixed(1)} MB`; }

function channelBadges(channels) {
  const names = { depth: "depth", calibration: "calibration", ground_plane: "ground plane", ground_truth: "ground truth", public_detections: "public detections" };
  return Object.entries(names).map(([key, label]) =>
    `<span class="channel${channels[key] ? " present" : ""}" data-channel="${key}" title="${channels[key] ? "has" : "no"} ${label}">${label}</span>`).join("");
}

function annotationText(annotations) {
  if (!annotations) return "none";
  if (annotations.error) return `<span class="error">${escape(annotations.error)}</span>`;
  return `${annotations.tracks} tracks · ${annotations.frames} frames · ${annotations.keyframes} keyframes · ` +
    `${annotations.heads} heads · ${annotations.skeletons} skeletons`;
}

function renderRecordings(listing) {
  const key = JSON.stringify(listing);
  if (key === lastListing) return;
  lastListing = key;
  $("#folder").textContent = listing.folder;
  const rows = listing.recordings.map((r) => {
    const name = escape(r.name);
    if (r.error) return `<tr data-recording="${name}"><td></td><td>${name}</td><td colspan="7" class="error">${escape(r.error)}</td></tr>`;
    const results = r.results.map((x) => `<a href="#" class="results-link" data-results="${escape(x.name)}">${escape(x.name)}</a>`).join("<br>") || "none";
    return `<tr data-recording="${name}">
      <td><img class="thumbnail" loading="lazy" alt="" src="/api/recordings/${encodeURIComponent(r.name)}/thumbnail?size=${r.size_bytes}"></td>
      <td class="name">${name}<br><small>${r.width}×${r.height}, ${r.fps.toFixed(1)} fps</small></td>
      <td class="frames">${r.frames}</td><td>${r.duration_s.toFixed(1)} s</td><td>${megabytes(r.size_bytes)}</td>
      <td>${channelBadges(r.channels)}</td><td class="annotations">${annotationText(r.annotations)}</td><td class="results">${results}</td>
      <td><button type="button" data-open="annotate">annotate</button><button type="button" data-open="rerun">Rerun</button>
        <button type="button" data-open="view">viser</button><button type="button" class="run-button">Run…</button></td></tr>`;
  });
  $("#recordings tbody").innerHTML = rows.join("");
  $("#empty").hidden = listing.recordings.length > 0;
}

async function refresh() {
  try {
    renderRecordings(await api("/api/recordings"));
  } catch (error) {
    status(`cannot list the recordings: ${error.message}`, true);
  }
}

function fillSelect(select, values, chosen) {
  select.innerHTML = values.map((v) => `<option${v === chosen ? " selected" : ""}>${escape(v)}</option>`).join("");
}

async function showForm(recording) {
  choices = await api("/api/choices");
  formRecording = recording;
  const form = $("#run-form");
  fillSelect(form.detector, choices.detector, choices.default_detector[recording] || "hog");
  fillSelect(form.tracker, choices.tracker, "online");
  fillSelect(form.head, choices.head, "biternion");
  fillSelect(form.skeleton, choices.skeleton, choices.default_skeleton);
  fillSelect(form.filter, choices.filter, "gh");
  $("#run-recording").textContent = recording;
  $("#run-form-view").hidden = false;
}

function runRow(run) {
  const options = Object.entries(run.options).map(([k, v]) => `${k} ${escape(v)}`).join(", ");
  const active = run.state === "queued" || run.state === "running";
  const action = active ? `<button type="button" class="cancel" data-run="${run.id}">Cancel</button>`
    : run.state === "done" ? `<a href="#" class="results-link" data-results="${escape(run.results)}">show results</a>` : "";
  return `<td>${run.id}</td><td>${escape(run.recording)}</td><td><small>${options}</small></td>
    <td><progress max="${run.frames_total || 1}" value="${run.frames_done}"></progress> <span class="count">${run.frames_done}/${run.frames_total || "?"}</span></td>
    <td class="state">${run.state}${run.error ? `: <span class="error">${escape(run.error)}</span>` : ""}</td><td>${action}</td>`;
}

// One row per run, newest first. A row whose state did not change only gets its progress updated, so its Cancel
// button stays the same element (and stays clickable) while the run reports progress.
function renderRuns() {
  const body = $("#runs tbody");
  for (const run of [...runs.values()].sort((a, b) => a.id - b.id)) {
    let row = body.querySelector(`tr[data-run="${run.id}"]`);
    if (!row) {
      row = document.createElement("tr");
      row.dataset.run = run.id;
      body.prepend(row);
    }
    if (row.dataset.state === run.state) {
      const bar = row.querySelector("progress");
      bar.max = run.frames_total || 1;
      bar.value = run.frames_done;
      row.querySelector(".count").textContent = `${run.frames_done}/${run.frames_total || "?"}`;
    } else {
      row.dataset.state = run.state;
      row.innerHTML = runRow(run);
    }
  }
}

function watch(run) {
  runs.set(run.id, run);
  renderRuns();
  if (watched.has(run.id)) return;
  const source = new EventSource(`/api/runs/${run.id}/events`);
  watched.set(run.id, source);
  source.onmessage = (event) => {
    const current = JSON.parse(event.data);
    runs.set(current.id, current);
    renderRuns();
    if (["done", "failed", "cancelled"].includes(current.state)) {
      source.close();
      watched.delete(current.id);
      if (current.state === "done") { refresh(); showResults(current.results); }
    }
  };
}

async function showResults(name) {
  shownResults = name;
  $("#run-view").hidden = false;
  $("#run-name").textContent = name;
  $("#report-link").href = `/results/${encodeURIComponent(name)}/report.html`;
  $("#run-details").innerHTML = "<p>computing the figures…</p>";
  try {
    renderRun($("#run-details"), await api(`/api/results/${encodeURIComponent(name)}/summary`));
  } catch (error) {
    $("#run-details").innerHTML = `<p class="error">${escape(error.message)}</p>`;
  }
  $("#run-view").scrollIntoView();
}

async function openTool(tool, recording, results) {
  const target = window.open("", "_blank"); // opened now, inside the click, so no pop-up blocker stops it
  status(`starting ${tool}…`);
  try {
    const opened = await api("/api/open", { tool, recording, results });
    status("");
    if (target) target.location = opened.url; else window.location = opened.url;
  } catch (error) {
    if (target) target.close();
    status(`${tool}: ${error.message}`, true);
  }
}

document.addEventListener("click", (event) => {
  const element = event.target;
  const row = element.closest("tr[data-recording]");
  if (element.matches("button[data-open]")) {
    if (row) openTool(element.dataset.open, row.dataset.recording, null);
    else if (shownResults) openTool(element.dataset.open, null, shownResults);
  } else if (element.matches(".run-button")) {
    showForm(row.dataset.recording).catch((error) => status(error.message, true));
  } else if (element.matches(".results-link")) {
    event.preventDefault();
    showResults(element.dataset.results);
  } else if (element.matches("button.cancel")) {
    api(`/api/runs/${element.dataset.run}/cancel`, {}).then(watch).catch((error) => status(error.message, true));
  }
});

$("#run-form").addEventListener("submit", async (event) => {
  event.preventDefault();
  const form = event.target;
  const options = {
    detector: form.detector.value, tracker: form.tracker.value, head: form.head.value, skeleton: form.skeleton.value,
    filter: form.filter.value, stride: Number(form.stride.value), max_frames: Number(form.max_frames.value),
  };
  try {
    watch(await api("/api/runs", { recording: formRecording, options }));
    status("");
  } catch (error) {
    status(`run: ${error.message}`, true);
  }
});
$("#close-form").addEventListener("click", () => { $("#run-form-view").hidden = true; });

async function start() {
  await refresh();
  for (const run of (await api("/api/runs")).runs) watch(run);
  setInterval(refresh, POLL_MS);
}
start();
