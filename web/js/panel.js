// The panel and the overlays: messages (toasts), the dialog, the mode badge and banner, the people of this frame
// and the selected track's details, the progress view.

import { refreshTracks } from "./cache.js";
import { select, startSkeleton } from "./edits.js";
import { trackColor } from "./draw.js";
import { goTo, render } from "./view.js";
import { $, rowsHere, selectedRow, state } from "./state.js";

export function toast(message, kind = "") {
  const element = document.createElement("div");
  element.className = `toast ${kind}`;
  element.textContent = message;
  $("toasts").append(element);
  setTimeout(() => element.remove(), kind ? 6000 : 3000);
}

// -- the dialog ------------------------------------------------------------------------------------------------------
let dialogDone = null;

// Shows the dialog with ``html`` as its form; resolves to the FormData on OK, null on Cancel or Esc.
export function ask(title, html) {
  $("dialog-title").textContent = title;
  $("dialog-body").innerHTML = html;
  $("dialog").classList.remove("hidden");
  const first = $("dialog-body").querySelector("input[type=number]") || $("dialog-ok");
  first.focus();
  if (first.select) first.select();
  return new Promise((resolve) => {
    dialogDone = (value) => {
      $("dialog").classList.add("hidden");
      if (document.activeElement) document.activeElement.blur(); // keys go to the tool again
      dialogDone = null;
      resolve(value);
    };
  });
}

// Closes the dialog (if open) with ``value`` (FormData, or null = cancelled).
export function closeDialog(value) {
  if (dialogDone) dialogDone(value);
}

// -- mode and panel --------------------------------------------------------------------------------------------------
export function updateMode() {
  const skeleton = state.mode === "skeleton";
  $("mode-label").textContent = skeleton ? "skeleton" : "edit";
  $("mode-label").classList.toggle("skeleton", skeleton);
  const banner = $("banner");
  banner.classList.toggle("hidden", !skeleton);
  if (skeleton) {
    banner.innerHTML = `Track ${state.selected}: click the <b>${state.jointLabels[state.joint]}</b> `
      + `(${state.joint + 1}/${state.jointLabels.length}) · right click / O occluded · N unlabelled · Backspace back · Esc done`;
  }
  render();
}

function describeRow(row) {
  const labelled = row.joints ? row.joints.filter((j) => j[2] > 0).length : 0;
  const yaw = row.head_yaw_deg === null ? "no yaw" : `yaw ${Math.round(row.head_yaw_deg)}°`;
  return `${yaw} · ${labelled}/${state.jointLabels.length} joints`;
}

export function updatePanel() {
  const people = $("people");
  people.replaceChildren();
  for (const row of [...rowsHere().values()].sort((a, b) => a.track_id - b.track_id)) {
    const item = document.createElement("li");
    item.dataset.track = String(row.track_id);
    item.classList.toggle("selected", row.track_id === state.selected);
    item.innerHTML = `<span class="swatch" style="background:${trackColor(row.track_id)}"></span>`
      + `<span>track ${row.track_id}</span><span class="status">${describeRow(row)}</span>`;
    item.addEventListener("click", () => select(row.track_id));
    people.append(item);
  }
  const row = selectedRow();
  $("track-actions").classList.toggle("hidden", state.selected === null);
  if (state.selected === null) {
    $("track-title").textContent = "No one selected";
    $("track-details").innerHTML = "Drag on the image to draw a box. <kbd>Tab</kbd> selects the next person.";
    return;
  }
  $("track-title").innerHTML = `<span class="swatch" style="background:${trackColor(state.selected)}"></span> Track ${state.selected}`;
  if (!row) {
    $("track-details").innerHTML = "No box in this frame: drag on the image to draw one, or <kbd>C</kbd> to copy the previous frame's.";
    return;
  }
  const box = row.box.map((v) => v.toFixed(1)).join(", ");
  const joints = state.jointLabels.map((name, index) => {
    const joint = row.joints ? row.joints[index] : [0, 0, 0];
    const mark = ["–", "occluded", "visible"][joint[2]];
    const current = state.mode === "skeleton" && index === state.joint ? " current" : "";
    return `<tr class="joint${current}" data-joint="${index}"><td>${name}</td><td>${mark}</td></tr>`;
  }).join("");
  $("track-details").innerHTML = `<table>
    <tr><td>box</td><td>${box}</td></tr>
    <tr><td>head yaw</td><td id="yaw-value">${row.head_yaw_deg === null ? "–" : `${row.head_yaw_deg.toFixed(1)}°`}</td></tr>
    <tr><td>kind</td><td>${row.keyframe ? "keyframe" : "not a keyframe"} · ${row.source}${row.ignore ? " · ignored (not scored)" : ""}</td></tr>
    ${joints}</table>`;
  for (const element of $("track-details").querySelectorAll("tr.joint")) {
    element.addEventListener("click", () => startSkeleton(Number(element.dataset.joint)));
  }
}

// -- overlays --------------------------------------------------------------------------------------------------------
export function renderProgress() {
  const counts = state.tracks.reduce((sum, t) => ({
    rows: sum.rows + t.frames, heads: sum.heads + t.heads, skeletons: sum.skeletons + t.skeletons, complete: sum.complete + t.complete_skeletons,
  }), { rows: 0, heads: 0, skeletons: 0, complete: 0 });
  const all = state.jointLabels.length;
  $("progress-summary").textContent = `${state.tracks.length} tracks · ${counts.rows} boxes · ${counts.heads} head angles · `
    + `${counts.skeletons} skeletons (${counts.complete} with all ${all} joints) · ${state.rec.frames} frames`;
  const body = $("progress-table").querySelector("tbody");
  body.replaceChildren();
  const percent = (n, d) => (d ? `${Math.round((100 * n) / d)}%` : "–");
  for (const track of state.tracks) {
    const line = document.createElement("tr");
    line.dataset.track = String(track.track_id);
    const span = track.last_frame - track.first_frame + 1;
    line.innerHTML = `<td><span class="swatch" style="background:${trackColor(track.track_id)}"></span></td>
      <td>${track.track_id}</td><td>${track.frames}</td><td>${track.keyframes}</td><td>${percent(track.heads, track.frames)}</td>
      <td>${percent(track.skeletons, track.frames)}</td><td>${track.complete_skeletons}</td>
      <td>${track.first_frame}–${track.last_frame} (${percent(track.frames, span)} filled)</td><td><canvas></canvas></td>`;
    line.addEventListener("click", () => {
      $("progress").classList.add("hidden");
      select(track.track_id);
      goTo(track.first_frame);
    });
    body.append(line);
    const bar = line.querySelector("canvas");
    bar.width = 220;
    bar.height = 10;
    const g = bar.getContext("2d");
    const x0 = (track.first_frame / state.rec.frames) * 220;
    const x1 = ((track.last_frame + 1) / state.rec.frames) * 220;
    g.fillStyle = trackColor(track.track_id, 0.25 + 0.75 * (track.frames / span));
    g.fillRect(x0, 0, Math.max(1, x1 - x0), 10);
  }
}

// Opens overlay ``id`` ("help" or "progress") or closes it if it is open; at most one is open.
export function toggleOverlay(id) {
  const element = $(id);
  const opening = element.classList.contains("hidden");
  closeOverlays();
  if (opening) {
    element.classList.remove("hidden");
    if (id === "progress") {
      renderProgress();
      refreshTracks();
    }
  }
}

export function closeOverlays() {
  for (const other of ["help", "progress"]) $(other).classList.add("hidden");
}

export function overlayOpen() {
  return !$("help").classList.contains("hidden") || !$("progress").classList.contains("hidden");
}
